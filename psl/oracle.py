"""A literal Predictive Sequence Learning: scan all of H at every step.

This is Algorithm 1, 2 and 3 of the paper read line by line, with the
project's named choices (design note, "PSL, precisely"), and nothing clever:
M is found by comparing every hypothesis's body with the end of the history,
selection is a ``max`` by (length, confidence as an exact fraction, updated).
It is the test oracle of :class:`psl.PSL` and the benchmark baseline, so it
is written to be obviously right, not fast: a step costs O(|H|).

The module functions read any library whose items have ``id``, ``body``,
``head``, ``hits``, ``misses`` and ``updated`` (this module's records or
:class:`psl.Hypothesis`).
"""

from __future__ import annotations

from fractions import Fraction
from collections.abc import Hashable, Iterable, Iterator, Sequence
from typing import Protocol, TypeVar

from psl.learner import COUNTING_POLICIES


class HypothesisLike(Protocol):
    """What the oracle reads of a hypothesis: its own :class:`Record` or a
    :class:`psl.Hypothesis` view."""

    @property
    def id(self) -> int: ...
    @property
    def body(self) -> tuple[Hashable, ...]: ...
    @property
    def head(self) -> Hashable: ...
    @property
    def hits(self) -> int: ...
    @property
    def misses(self) -> int: ...
    @property
    def updated(self) -> int: ...


_H = TypeVar("_H", bound=HypothesisLike)


class Record:
    """A hypothesis of the oracle: plain mutable fields."""

    __slots__ = ("id", "body", "head", "hits", "misses", "updated")

    def __init__(
        self,
        id: int,
        body: tuple[Hashable, ...],
        head: Hashable,
        hits: int,
        misses: int,
        updated: int,
    ) -> None:
        self.id = id
        self.body = body
        self.head = head
        self.hits = hits
        self.misses = misses
        self.updated = updated

    @property
    def confidence(self) -> float:
        return self.hits / (self.hits + self.misses)

    def __repr__(self) -> str:
        return (
            f"Record(id={self.id}, body={self.body!r}, head={self.head!r}, "
            f"hits={self.hits}, misses={self.misses}, updated={self.updated})"
        )


def _selection_key(h: HypothesisLike) -> tuple[int, Fraction, int]:
    return (len(h.body), Fraction(h.hits, h.hits + h.misses), h.updated)


def matching(library: Iterable[_H], history: Sequence[Hashable]) -> list[_H]:
    """M: every hypothesis whose body equals the last |h| events of ``history``."""
    n = len(history)
    suffixes: dict[int, tuple[Hashable, ...]] = {}  # the end of the history, by length, made once
    found: list[_H] = []
    for h in library:
        body = tuple(h.body)
        length = len(body)
        if length > n:
            continue
        suffix = suffixes.get(length)
        if suffix is None:
            suffix = suffixes[length] = tuple(history[n - length :])
        if suffix == body:
            found.append(h)
    return found


def best_match(library: Iterable[_H], history: Sequence[Hashable]) -> _H | None:
    """Algorithm 2's h_max: M's maximum by (length, confidence, updated), or None."""
    found = matching(library, history)
    return max(found, key=_selection_key) if found else None


def predict(library: Iterable[HypothesisLike], history: Sequence[Hashable]) -> Hashable:
    """Algorithm 2: the head of h_max, or None."""
    h = best_match(library, history)
    return None if h is None else h.head


def best_correct(library: Iterable[_H], history: Sequence[Hashable], event: Hashable) -> _H | None:
    """Algorithm 3 lines 3-6: h_max of M' = {h in M | head is ``event``}, or None."""
    found = [h for h in matching(library, history) if h.head == event]
    return max(found, key=_selection_key) if found else None


def predict_proba(
    library: Iterable[HypothesisLike], history: Sequence[Hashable]
) -> dict[Hashable, float]:
    """The back-off distribution (docs/psl.md, "Prediction"), from its
    definition, in exact fractions, with M found by scanning; written apart
    from :func:`psl.backoff_proba` so that one checks the other.

    Contexts are taken longest first. The heads of a context that no longer
    context placed, with confidences c_1..c_n summing to s, get the share
    min(1, s) of the mass still unplaced, in proportion to their c; the
    rest, (1 - s) of it when s < 1, goes on to the next shorter context.
    Once no mass is left, shorter contexts get nothing (every probability is
    > 0). Whatever is left after the shortest is spread by normalizing.
    """
    found = matching(library, history)
    placed: dict[Hashable, Fraction] = {}
    unplaced = Fraction(1)
    for length in sorted({len(h.body) for h in found}, reverse=True):
        if unplaced == 0:
            break
        # One context per length (the last `length` events); in creation order.
        fresh = sorted(
            (h for h in found if len(h.body) == length and h.head not in placed), key=lambda h: h.id
        )
        confidence = {h.head: Fraction(h.hits, h.hits + h.misses) for h in fresh}
        s = sum(confidence.values(), Fraction(0))
        if s == 0:
            continue
        given = unplaced * min(Fraction(1), s)
        for head, c in confidence.items():
            placed[head] = given * c / s
        unplaced -= given
    total = sum(placed.values(), Fraction(0))
    return {head: float(p / total) for head, p in placed.items()}


def activation(library: Sequence[HypothesisLike], sequence: Sequence[Hashable]) -> list[int | None]:
    """b(i)'s id at every position (None where none), the history being ``sequence[:i]``."""
    ids: list[int | None] = []
    for i, event in enumerate(sequence):
        h = best_correct(library, sequence[:i], event)
        ids.append(None if h is None else h.id)
    return ids


def hact(
    library: Sequence[HypothesisLike],
    sequence: Sequence[Hashable],
    hypothesis_id: int,
    start: int,
    stop: int,
) -> float:
    """Algorithm 3 for one hypothesis, over positions ``start..stop-1``, step by step."""
    a_h = 0.0
    for t in range(start, stop):
        h_max = best_correct(library, sequence[:t], sequence[t])
        if h_max is not None and h_max.id == hypothesis_id:
            a_h += 1 / (stop - start)
    return a_h


class PSL:
    """Algorithm 1, literally. Same parameters and learning API as :class:`psl.PSL`."""

    def __init__(self, counting: str = "paper", max_length: int | None = None) -> None:
        if counting not in COUNTING_POLICIES:
            raise ValueError(f"counting must be one of {COUNTING_POLICIES}, got {counting!r}")
        self.counting = counting
        self.max_length = max_length
        self.library: list[Record] = []
        self.history: list[Hashable] = []
        self.clock = 0

    def __len__(self) -> int:
        return len(self.library)

    def __iter__(self) -> Iterator[Record]:
        return iter(self.library)

    def _stamp(self) -> int:
        self.clock += 1
        return self.clock

    def _count(self, h: Record, right: bool) -> None:
        if right:
            h.hits += 1
        else:
            h.misses += 1
        h.updated = self._stamp()

    def _create(self, length: int, event: Hashable) -> None:
        if length > len(self.history):
            return  # the history is too short for that body
        if self.max_length is not None and length > self.max_length:
            return
        body = tuple(self.history[len(self.history) - length :])
        self.library.append(Record(len(self.library), body, event, 1, 0, self._stamp()))

    def learn_one(self, event: Hashable) -> None:
        if self.history:
            m = matching(self.library, self.history)
            if not m:
                self._create(1, event)
            else:
                h_max = max(m, key=_selection_key)
                correct = [h for h in m if h.head == event]
                h_c = max(correct, key=_selection_key) if correct else None
                new_length = 1 if h_c is None else len(h_c.body) + 1
                if self.counting == "support":
                    # Longest first; among equal lengths, creation order.
                    for h in sorted(m, key=lambda h: (-len(h.body), h.id)):
                        self._count(h, h.head == event)
                    if h_max.head != event:
                        self._create(new_length, event)
                elif h_max.head == event:
                    self._count(h_max, True)
                else:
                    self._count(h_max, False)
                    self._create(new_length, event)
                    if self.counting == "paper" and h_c is not None:
                        self._count(h_c, True)
        self.history.append(event)

    def reset(self) -> None:
        self.history = []

    def fit(self, sequences: Iterable[Iterable[Hashable]]) -> PSL:
        for sequence in sequences:
            self.reset()
            for event in sequence:
                self.learn_one(event)
        self.reset()
        return self

    def predict_one(self) -> Hashable:
        return predict(self.library, self.history)

    def predict_proba_one(self) -> dict[Hashable, float]:
        return predict_proba(self.library, self.history)
