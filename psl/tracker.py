"""A read-only view of a library with its own history (recognition,
control). Pure: no I/O."""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable
from typing import TypeVar

from psl.trie import (
    _Node,
    _Rows,
    _reach,
    _deepest,
    _levels,
    backoff_proba,
    _keep,
    _best_correct_at,
)
from psl.hypothesis import (
    Hypothesis,
)


_T = TypeVar("_T")


def _step(root: _Node, end: _Node | None, history: list[Hashable], event: Hashable) -> _Node | None:
    """``_reach(root, end, history)``, ``event`` the history's last: its
    common case first, as :meth:`psl.learner.PSL.learn_one` takes it (the
    end's own memo is for ``event`` and the path goes no deeper than the
    memo's node: ``_reach`` returns that node and changes nothing)."""
    memo = end.goto if end is not None else None
    if memo is not None and memo.top == event:
        i = len(history) - memo.depth - 1
        if i < 0 or memo.get(history[i]) is None:
            return memo
    return _reach(root, end, history)


class Tracker:
    """A read-only view of a library, with its own history.

    Recognizers and controllers push the events they observe and ask what the
    library predicts; nothing is ever learned or counted through a tracker.
    ``push`` finds the end of the history's path in the trie (starting from
    the walk memo, so usually a step or two); every query then costs
    O(longest match) at most, independent of |H|, and ``predict`` O(1).
    It reads the library live: if the library grew since the last push, the
    path is extended before answering. It keeps the recent events only,
    enough for any match of the library as deep as it was when it trimmed.
    """

    __slots__ = ("_model", "_history", "_trim_at", "_end", "_size")

    def __init__(self, model: _Rows):
        self._model = model
        self._history: list[Hashable] = []
        self._trim_at = 4 * max(4096, _keep(model._depth))
        self._end: _Node | None = None  # the deepest node on the history's path
        self._size = len(model._head)  # the library size _end was found at

    def push(self, event: Hashable) -> None:
        """Append an observed event to this tracker's history."""
        history = self._history
        history.append(event)
        model = self._model
        self._end = _step(model._root, self._end, history, event)
        self._size = len(model._head)
        if len(history) > self._trim_at:
            self._trim()

    def _trim(self) -> None:
        keep = max(4096, _keep(self._model._depth))
        del self._history[:-keep]
        self._trim_at = 4 * keep

    def _follow(
        self, sequence: Iterable[Hashable], ask: Callable[[_Node | None, Hashable], _T]
    ) -> list[_T]:
        """``ask(end, event)`` before each event of ``sequence``, ``end`` the
        deepest node on the path of the history so far, then the event
        pushed: the answers of the one-event queries asked in turn, in one
        loop (scoring a whole run, the calls of query and push per event
        cost more than the walks). The library cannot grow during the loop,
        so the end each push finds is current for the next query."""
        root = self._model._root
        history = self._history
        end = self._path_end()
        answers: list[_T] = []
        for event in sequence:
            answers.append(ask(end, event))
            history.append(event)
            end = _step(root, end, history, event)
            if len(history) > self._trim_at:
                self._trim()
        self._end = end
        self._size = len(self._model._head)
        return answers

    def predictions(self, sequence: Iterable[Hashable]) -> list[Hashable]:
        """:meth:`predict` before each event of ``sequence``, then the event
        pushed, for every event: :meth:`_follow` with
        :meth:`_prediction_at`, written out (PSLE's validation asks this of
        every run at every setting tried: two calls per event were a third
        of its cost), the same answers and the same end."""
        model = self._model
        root, heads = model._root, model._head
        history = self._history
        end = self._path_end()
        answers: list[Hashable] = []
        append = answers.append
        for event in sequence:
            # _prediction_at(end): the head of h_max, whose node is the end
            # (only a loaded library has an end without a hypothesis).
            if end is None:
                append(None)
            else:
                best = end.best
                if best is None:
                    node = _deepest(root, history)
                    best = None if node is None else node.best
                append(None if best is None else heads[best])
            history.append(event)
            end = _step(root, end, history, event)
            if len(history) > self._trim_at:
                self._trim()
        self._end = end
        self._size = len(heads)
        return answers

    def best_correct_ids(self, sequence: Iterable[Hashable]) -> list[int | None]:
        """:meth:`best_correct_id` of each event of ``sequence`` before it is
        pushed, for every event: :meth:`_follow` with
        :func:`~psl.trie._best_correct_at`, written out as
        :meth:`predictions` is."""
        root = self._model._root
        history = self._history
        end = self._path_end()
        answers: list[int | None] = []
        append = answers.append
        for event in sequence:
            # _best_correct_at(end, event)
            found = None
            node = end
            while node is not None and node.depth:
                found = node.heads.get(event)
                if found is not None:
                    break
                node = node.parent
            append(found)
            history.append(event)
            end = _step(root, end, history, event)
            if len(history) > self._trim_at:
                self._trim()
        self._end = end
        self._size = len(self._model._head)
        return answers

    def probabilities(self, sequence: Iterable[Hashable]) -> list[float]:
        """What :meth:`predict_proba` gave each event of ``sequence`` before
        it was pushed (0.0 for an event it did not predict), for every
        event (see :meth:`_follow`)."""
        model = self._model
        # The distribution depends on the path's end only, and the library
        # cannot change during the loop: one per node reached (by identity;
        # the library keeps its nodes alive).
        by_node: dict[int, dict[Hashable, float]] = {}

        def probability(end: _Node | None, event: Hashable) -> float:
            proba = by_node.get(id(end))
            if proba is None:
                proba = by_node[id(end)] = backoff_proba(_levels(model, end))
            return proba.get(event, 0.0)

        return self._follow(sequence, probability)

    def reset(self) -> None:
        """Start a new sequence: forget the history."""
        self._history = []
        self._end = None

    def _path_end(self) -> _Node | None:
        node = self._end
        if self._size != len(self._model._head) and self._history:
            # Nodes are never removed, so new ones on the path lie below the old end.
            history = self._history
            kids = self._model._root if node is None else node
            i = len(history) - (0 if node is None else node.depth) - 1
            while i >= 0:
                child = kids.get(history[i])
                if child is None:
                    break
                node = child
                kids = child
                i -= 1
            self._end = node
            self._size = len(self._model._head)
        return node

    def _h_max(self, node: _Node | None) -> int | None:
        """h_max's id, ``node`` the path's end; None when nothing matches."""
        if node is None:
            return None
        if node.best is None:  # only a loaded library has empty contexts
            node = _deepest(self._model._root, self._history)
            return None if node is None else node.best
        return node.best

    def _prediction_at(self, node: _Node | None, event: Hashable = None) -> Hashable:
        """The head of h_max, ``node`` the path's end (``event`` unused)."""
        best = self._h_max(node)
        return None if best is None else self._model._head[best]

    def predict(self) -> Hashable:
        """Algorithm 2: the head of h_max for the next event, or None."""
        return self._prediction_at(self._path_end())

    def best_match(self) -> Hypothesis | None:
        """h_max given this tracker's history, or None."""
        best = self._h_max(self._path_end())
        return None if best is None else Hypothesis(self._model, best)

    def predict_proba(self) -> dict[Hashable, float]:
        """The distribution of :func:`backoff_proba` for the next event; empty when nothing matches."""
        return backoff_proba(_levels(self._model, self._path_end()))

    def best_correct_id(self, event: Hashable) -> int | None:
        """The id of :meth:`best_correct`'s hypothesis, or None (no view is made)."""
        return _best_correct_at(self._path_end(), event)

    def best_correct(self, event: Hashable) -> Hypothesis | None:
        """Algorithm 3's b(i) for the next event being ``event``, or None.

        Among the hypotheses matching the history whose head is ``event``: the
        longest, then most confident, then most recently updated (one
        hypothesis per body and head, so the longest is already unique).
        """
        found = self.best_correct_id(event)
        return None if found is None else Hypothesis(self._model, found)
