"""Predictive Sequence Learning: the paper's Algorithms 1 and 2 over a context trie.

The library lives in a trie of contexts keyed by the latest event first:
``root[e_t][e_{t-1}]...``. The node reached by the keys ``e_t, ..., e_{t-L+1}``
holds every hypothesis whose body is ``(e_{t-L+1}, ..., e_t)``, one per head,
and keeps the best of them by (confidence, updated). So ``M_t`` is the set of
nodes on the path the history spells, ``h_max`` is the best hypothesis of the
deepest of them, and one learning step costs O(longest match), never O(|H|).

Hypotheses are rows of columns (head, node, hits, misses, updated, indexed
by id), not objects: a node's head table maps events to ids, so it holds no
object the cyclic garbage collector must visit, and on a big library the
collector's passes were a third of the learning time. :class:`Hypothesis`
is a view of one row.

A miss finds the new best of one node: a scan of its heads, or for a node
with many heads (after an action, hundreds of observations can follow) a
heap of candidates. The ``"support"`` policy counts every matching
hypothesis, so it costs O(|M_t|) by definition.

Pure: no I/O here (files are in :mod:`psl.modelfile`, which does not import this
module: the learner gives its :meth:`PSL.state` and takes one back).
"""

from __future__ import annotations

import heapq
import os
from array import array
from collections.abc import Callable, Hashable, Iterable, Iterator
from typing import Any, TypeVar

from psl import modelfile
from psl.errors import ModelFormatError

COUNTING_POLICIES = ("paper", "reference", "support")

_T = TypeVar("_T")

#: The shared head table of a node that only carries deeper contexts (only a
#: loaded library can have one). Never mutated either.
_NO_HEADS: dict[Hashable, int] = {}


class Hypothesis:
    """One hypothesis ``body => head`` of a library: a read-only live view.

    Two views are equal when they show the same hypothesis of the same library.

    Attributes
    ----------
    id : int
        Creation order in the library, from 0; stable, also across save/load.
    body : tuple
        The events ``X = (x_1, ..., x_L)``, oldest first; ``L >= 1``.
    length : int
        ``L = |h|``, events.
    head : event
        The predicted next event ``I``.
    hits, misses : int
        Counts of the times it was counted right and wrong (a new hypothesis
        starts at 1 hit, 0 misses).
    confidence : float
        ``hits / (hits + misses)``, in (0, 1].
    updated : int
        The library-wide stamp of the last time it was created or counted;
        the last tie-breaker of selection.
    """

    __slots__ = ("_model", "_id")

    def __init__(self, model: PSL, id: int):
        self._model = model
        self._id = id

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Hypothesis) and other._model is self._model and other._id == self._id
        )

    def __hash__(self) -> int:
        return hash((id(self._model), self._id))

    @property
    def id(self) -> int:
        return self._id

    @property
    def body(self) -> tuple[Hashable, ...]:
        # Walking up from the node yields the keys oldest first: the deepest
        # key is the oldest event of the body.
        keys = []
        node = self._model._node[self._id]
        while node.depth:
            keys.append(node.key)
            node = node.parent
        return tuple(keys)

    @property
    def length(self) -> int:
        return self._model._node[self._id].depth

    @property
    def head(self) -> Hashable:
        return self._model._head[self._id]

    @property
    def hits(self) -> int:
        return self._model._hits[self._id]

    @property
    def misses(self) -> int:
        return self._model._misses[self._id]

    @property
    def confidence(self) -> float:
        hits = self._model._hits[self._id]
        return hits / (hits + self._model._misses[self._id])

    @property
    def updated(self) -> int:
        return self._model._updated[self._id]

    def __repr__(self) -> str:
        return (
            f"Hypothesis(id={self._id}, body={self.body!r}, head={self.head!r}, "
            f"hits={self.hits}, misses={self.misses}, updated={self.updated})"
        )


class _Node(dict[Hashable, "_Node"]):
    """A context: ``depth`` events, reached from the root by the keys e_t, e_{t-1}, ...

    The node is its own child table (event -> child node): one object per
    context instead of two for the cyclic garbage collector to visit (its
    full passes grow with the library), and one pointer less to follow per
    level of a walk. An empty dict allocates no table, so a leaf costs
    nothing more. Nodes are compared by identity only (``is``).
    """

    __slots__ = (
        "key",
        "parent",
        "depth",
        "top",
        "heads",
        "best",
        "best_head",
        "goto",
        "goto2",
        "heap",
    )

    def __init__(self, key: Hashable, parent: _Node | None, depth: int) -> None:
        self.key = key
        # The context one event shorter. Only the root's (depth 0) is None,
        # and no walk reads it: every walk up stops at depth 0.
        self.parent: _Node = parent  # type: ignore[assignment]
        self.depth = depth
        # The newest event of the context (its depth-1 ancestor's key).
        self.top: Hashable = key if depth == 1 else parent.top if parent is not None else None
        self.heads = _NO_HEADS  # head event -> hypothesis id
        self.best: int | None = None  # id of the best by (confidence, updated)
        # The head of ``best`` (meaningful while ``best`` is not None), kept
        # here because every step compares it with the next event: on a big
        # library, a read of the head column is one more cache miss per step.
        self.best_head: Hashable = None
        # A memo: the node the walk reached (at most one deeper than this
        # one) the last time this context was followed by the event
        # ``goto.top``. Its context is a suffix of this context + that event,
        # so it lies on the path whenever this node did and that event
        # follows: the next walk may start there. Each slot is checked by
        # the target's own immutable ``top``, so a slot is one reference and
        # no tuple per node for the garbage collector to visit.
        self.goto: _Node | None = None
        # The memo before ``goto`` (followed by another event): a context is
        # often followed by two or three events in turn, and each miss of a
        # one-slot memo is a walk from the root. Any node ever stored in
        # either slot stays valid (nodes and contexts never change), so a
        # reader racing a swap only loses a shortcut.
        self.goto2: _Node | None = None
        # Candidates for ``best`` once the node has many heads (see _demote).
        self.heap: list[tuple[float, int, int]] | None = None


def _better(m: PSL, a: int, b: int) -> bool:
    """True when hypothesis ``a`` beats ``b`` by (confidence, updated).

    Confidences are compared exactly, as fractions, so no rounding can tie or
    untie two hypotheses.
    """
    hits, misses = m._hits, m._misses
    left = hits[a] * (hits[b] + misses[b])
    right = hits[b] * (hits[a] + misses[a])
    return left > right or (left == right and m._updated[a] > m._updated[b])


def _rescan(m: PSL, node: _Node) -> None:
    hits, misses, updated = m._hits, m._misses, m._updated
    top: int | None = None
    top_hits = 0
    top_total = 1
    top_updated = 0
    for candidate in node.heads.values():
        h = hits[candidate]
        total = h + misses[candidate]
        left = h * top_total
        right = top_hits * total
        if left > right or (left == right and updated[candidate] > top_updated):
            top = candidate
            top_hits = h
            top_total = total
            top_updated = updated[candidate]
    node.best = top
    node.best_head = m._head[top] if top is not None else None
    node.heap = None


#: A node with more heads than this keeps a heap of candidates instead of
#: rescanning its heads when its best misses: after an action, hundreds of
#: observations can follow, and a rescan per miss would dominate learning.
_HEAP_FROM = 16
#: Below this many counts, hits / (hits + misses) as a float orders two
#: hypotheses exactly as the fractions do (distinct fractions with
#: denominators under 2**26 differ by more than two float steps). A node
#: holding a hypothesis counted more often goes back to exact rescans.
_EXACT_BELOW = 1 << 26


def _push(m: PSL, node: _Node, candidate: int) -> None:
    """Record the current state of a candidate that is not its node's best.

    Heap entries are ``(-confidence, -updated, id)``: the smallest is the
    best. An entry is current while its stamp is the hypothesis's
    ``updated`` (stamps are unique); stale ones are dropped when they
    surface, or in a rebuild.
    """
    heap = node.heap
    if heap is None:
        return
    hits = m._hits[candidate]
    total = hits + m._misses[candidate]
    if total >= _EXACT_BELOW:
        node.heap = None
        return
    heapq.heappush(heap, (-hits / total, -m._updated[candidate], candidate))
    if len(heap) > 2 * len(node.heads) + 32:
        node.heap = None
        _build(m, node)


def _build(m: PSL, node: _Node) -> bool:
    """Give the node a heap of all its hypotheses (best included); False if it must stay exact."""
    hits, misses, updated = m._hits, m._misses, m._updated
    heap: list[tuple[float, int, int]] = []
    for candidate in node.heads.values():
        total = hits[candidate] + misses[candidate]
        if total >= _EXACT_BELOW:
            return False
        heap.append((-hits[candidate] / total, -updated[candidate], candidate))
    heapq.heapify(heap)
    node.heap = heap
    return True


def _demote(m: PSL, node: _Node) -> None:
    """The node's best just missed: find who leads now by (confidence, updated).

    Invariant of a node with a heap: every hypothesis but ``best`` has a
    current entry in it (``best`` may have one too).
    """
    heap = node.heap
    if heap is None:
        if len(node.heads) <= _HEAP_FROM or not _build(m, node):
            _rescan(m, node)
            return
        heap = node.heap
        assert heap is not None  # _build gave the node its heap
    else:
        _push(m, node, node.best)  # type: ignore[arg-type]  # set: it just missed
        heap = node.heap
        if heap is None:  # counts too large for floats: exact from now on
            _rescan(m, node)
            return
    updated = m._updated
    while True:
        entry = heap[0]
        if updated[entry[2]] == -entry[1]:
            break
        heapq.heappop(heap)
    heapq.heappop(heap)
    node.best = entry[2]
    node.best_head = m._head[entry[2]]


def _promote(m: PSL, node: _Node, candidate: int) -> None:
    """``candidate`` now leads its node (newly created, or counted past the best)."""
    previous = node.best
    if node.heap is not None and previous is not None and previous != candidate:
        _push(m, node, previous)
    node.best = candidate
    node.best_head = m._head[candidate]


def _reach(root: _Node, prev: _Node | None, history: list[Hashable]) -> _Node | None:
    """The deepest node on the history's path (holding a hypothesis or not).

    ``prev`` is a node on the path of ``history[:-1]`` (or None): its memo
    (or, failing that, the memo of one of its ancestors) lets the walk start
    near the end instead of at the root. That matters because on a big
    library every level of the walk is a cache miss.
    """
    last = history[-1]
    memo = prev.goto if prev is not None else None
    if memo is not None and memo.top != last:
        # A memo came from prev, so prev is not None here.
        other = prev.goto2  # type: ignore[union-attr]
        if other is not None and other.top == last:
            # The most recent first: swap the slots.
            prev.goto2 = memo  # type: ignore[union-attr]
            prev.goto = memo = other  # type: ignore[union-attr]
        else:
            memo = None
    own = memo is not None
    if not own and prev is not None:
        # A shorter context on the path (an ancestor of ``prev``) is visited
        # more often, so it likely has a memo for ``last``: its target is on
        # the new path too, and the walk goes on from there, a level or two
        # instead of all the way down from the root.
        ancestor = prev.parent
        while ancestor.depth:
            memo = ancestor.goto
            if memo is not None and memo.top == last:
                break
            memo = ancestor.goto2
            if memo is not None and memo.top == last:
                break
            memo = None
            ancestor = ancestor.parent
    if memo is not None:
        start = reached = memo
        kids = reached
        i = len(history) - reached.depth - 1
        while i >= 0:
            node = kids.get(history[i])
            if node is None:
                break
            reached = node
            kids = node
            i -= 1
        if own and (reached is start or start.depth > prev.depth):  # type: ignore[union-attr]
            return reached
    else:
        reached = None
        kids = root
        for past in reversed(history):
            node = kids.get(past)
            if node is None:
                break
            reached = node
            kids = node
        if prev is None or reached is None:
            return reached
    # Remember the node of the path one deeper than ``prev``, or the end.
    # (A memo, or the walk's early return, says both are set.)
    assert prev is not None and reached is not None
    target = reached
    limit = prev.depth + 1
    while target.depth > limit:
        target = target.parent
    current = prev.goto
    if current is not None and current is not target and current.top != target.top:
        prev.goto2 = current
    prev.goto = target
    return reached


def _deepest(root: _Node, history: list[Hashable]) -> _Node | None:
    """The deepest node on the history's path that holds a hypothesis: h_max's."""
    kids = root
    deepest = None
    for event in reversed(history):
        node = kids.get(event)
        if node is None:
            break
        if node.best is not None:
            deepest = node
        kids = node
    return deepest


def _levels(m: PSL, node: _Node | None) -> list[list[tuple[Hashable, float]]]:
    """``(head, confidence)`` of each context from ``node`` up, deepest first."""
    hits, misses = m._hits, m._misses
    levels: list[list[tuple[Hashable, float]]] = []
    while node is not None and node.depth:
        if node.heads:
            levels.append(
                [(head, hits[i] / (hits[i] + misses[i])) for head, i in node.heads.items()]
            )
        node = node.parent
    return levels


def backoff_proba(levels: Iterable[Iterable[tuple[Hashable, float]]]) -> dict[Hashable, float]:
    """The predictive distribution built from the matching levels.

    ``levels`` gives, deepest (longest body) first, each level's
    ``(head, confidence)`` pairs in creation order. Each confidence is read as
    the probability of its head in that context. A level gives its heads not
    already placed by a longer level the share ``min(1, s)`` of the remaining
    mass, split in proportion to their confidences (``s`` is the sum of those
    confidences); what it leaves, ``1 - s`` when ``s < 1``, backs off to the
    next shorter level. Mass left after the shortest level is spread by
    normalizing, so the result sums to 1; it is empty when nothing matches.
    """
    proba: dict[Hashable, float] = {}
    mass = 1.0
    for level in levels:
        fresh = [(head, confidence) for head, confidence in level if head not in proba]
        total = sum(confidence for _, confidence in fresh)
        if not fresh or total <= 0.0:
            continue
        share = min(1.0, total)
        for head, confidence in fresh:
            proba[head] = mass * share * confidence / total
        mass *= 1.0 - share
        if mass <= 0.0:
            break
    if proba:
        norm = sum(proba.values())
        for head in proba:
            proba[head] /= norm
    return proba


def _keep(depth: int) -> int:
    """How many recent events a history keeps: enough for any match and body."""
    return 2 * (depth + 1) + 64


class PSL:
    """Predictive Sequence Learning (Billing et al., Algorithm 1), online.

    Parameters
    ----------
    counting : {"paper", "reference", "support"}
        Which hypotheses a learning step counts. ``"paper"`` (Algorithm 1 line
        20): h_max, and h_c with a hit when h_max was wrong. ``"reference"``:
        only h_max (the authors' Java library). ``"support"``: every matching
        hypothesis, hit when its head came next, so that confidence is
        s(X, I) / s(X) over the transactions since its creation.
    max_length : int or None
        The longest body a hypothesis may have (events); a hypothesis that
        would be longer is not created. None: no cap.

    Events are any hashable values; to save a library they must be int, str
    or (nested) tuples of them.

    Examples
    --------
    >>> model = PSL().fit(["ABCCABCC"])
    >>> sorted(f"{''.join(h.body)}=>{h.head}" for h in model)
    ['A=>B', 'B=>C', 'BC=>C', 'C=>A', 'C=>C']
    >>> for event in "ABC":
    ...     model.learn_one(event)
    >>> model.predict_one()
    'C'
    """

    __slots__ = (
        "_counting",
        "_max_length",
        "_root",
        "_clock",
        "_history",
        "_depth",
        "_trim_at",
        "_fast_hits",
        "_reached",
        "_head",
        "_node",
        "_hits",
        "_misses",
        "_updated",
    )

    def __init__(self, counting: str = "paper", max_length: int | None = None):
        if counting not in COUNTING_POLICIES:
            raise ValueError(
                f"counting must be one of {', '.join(map(repr, COUNTING_POLICIES))}, "
                f"got {counting!r}"
            )
        if max_length is not None and (type(max_length) is not int or max_length < 1):
            raise ValueError(
                f"max_length must be None or an integer >= 1 (events), got {max_length!r}"
            )
        self._counting = counting
        self._max_length = max_length
        self._root = _Node(None, None, 0)
        # The hypotheses, one row per id (creation order).
        self._head: list[Hashable] = []
        self._node: list[_Node] = []
        # Counts and stamps as machine integers: no int object per value to
        # allocate, free and miss in the cache on a big library.
        self._hits = array("q")
        self._misses = array("q")
        self._updated = array("q")
        self._clock = 0
        self._history: list[Hashable] = []
        self._reached: _Node | None = None  # the walk's end for the history so far
        self._depth = 0
        self._trim_at = 4 * _keep(0)
        # Under "paper" and "reference" a correct h_max is the only one counted.
        self._fast_hits = counting != "support"

    # -- parameters and inspection ------------------------------------------

    @property
    def counting(self) -> str:
        return self._counting

    @property
    def max_length(self) -> int | None:
        return self._max_length

    @property
    def clock(self) -> int:
        """The library-wide stamp counter: the last ``updated`` handed out."""
        return self._clock

    def __len__(self) -> int:
        return len(self._head)

    def __iter__(self) -> Iterator[Hypothesis]:
        return (Hypothesis(self, i) for i in range(len(self._head)))

    def __repr__(self) -> str:
        return (
            f"PSL(counting={self._counting!r}, max_length={self._max_length!r}) "
            f"with {len(self._head)} hypotheses"
        )

    def hypothesis(self, id: int) -> Hypothesis:
        """The hypothesis with this id (creation order, from 0)."""
        if type(id) is not int or not 0 <= id < len(self._head):
            raise KeyError(
                f"no hypothesis with id {id!r}: this library has ids 0 to {len(self._head) - 1}"
            )
        return Hypothesis(self, id)

    def counts_by_length(self) -> dict[int, int]:
        """Number of hypotheses per body length (events), shortest first."""
        counts: dict[int, int] = {}
        for node in self._node:
            counts[node.depth] = counts.get(node.depth, 0) + 1
        return dict(sorted(counts.items()))

    # -- learning -------------------------------------------------------------

    def learn_one(self, event: Hashable) -> None:
        """Observe the next event of the current sequence and learn from it.

        With a history ``e_1..e_t`` this is Algorithm 1's step at t with
        ``e_{t+1} = event``; then ``event`` joins the history.
        """
        history = self._history
        if history:
            # Every node a learner makes holds a hypothesis (a body's parent
            # context is h_c's body), so the deepest node reached is h_max's;
            # only a loaded library can break that, and it pays a second walk.
            # _reach(self._root, self._reached, history), inlined for its
            # common case (the memo matches and the walk stops within a
            # level): a function call is a tenth of a step.
            prev = self._reached
            memo = prev.goto if prev is not None else None
            if memo is not None and memo.top == history[-1]:
                start = memo
                i = len(history) - start.depth - 1
                node = start.get(history[i]) if i >= 0 else None
                deepest = start if node is None else _reach(self._root, prev, history)
            else:
                deepest = _reach(self._root, prev, history)
            self._reached = deepest
            if deepest is not None and deepest.best is None:
                deepest = _deepest(self._root, history)
            if deepest is None:
                self._add(1, event)
            else:
                best: int = deepest.best  # type: ignore[assignment]  # set: h_max's node
                if deepest.best_head == event and self._fast_hits:
                    # Its confidence did not fall and its stamp is now the
                    # newest: it stays the best of its node.
                    clock = self._clock + 1
                    self._clock = clock
                    self._hits[best] += 1
                    self._updated[best] = clock
                elif self._fast_hits:
                    self._miss(deepest, event)
                else:
                    self._count_all(deepest, event)
        history.append(event)
        if len(history) > self._trim_at:
            self._trim()

    def _miss(self, deepest: _Node, event: Hashable) -> None:
        """h_max was wrong ("paper" and "reference"). Written out flat: misses are a third of the steps."""
        history = self._history
        # h_c, before anything is counted: the deepest node with head
        # ``event``. Every node above h_max's is on the path, and h_c is
        # usually close to it, so look upwards from there.
        correct = None
        node = deepest
        while node.depth:
            correct = node.heads.get(event)
            if correct is not None:
                break
            node = node.parent
        correct_node = node
        clock = self._clock + 1
        best: int = deepest.best  # type: ignore[assignment]  # set: h_max's node
        self._misses[best] += 1
        updated = self._updated
        updated[best] = clock
        # Its confidence fell: the node's best is whoever now leads by
        # (confidence, updated), compared exactly as fractions. This is
        # _rescan inlined: the miss step is the learner's hot path.
        if deepest.heap is None and len(deepest.heads) <= _HEAP_FROM:
            hits, misses = self._hits, self._misses
            top = None
            top_hits = 0
            top_total = 1
            top_updated = 0
            for candidate in deepest.heads.values():
                h = hits[candidate]
                total = h + misses[candidate]
                left = h * top_total
                right = top_hits * total
                if left > right or (left == right and updated[candidate] > top_updated):
                    top = candidate
                    top_hits = h
                    top_total = total
                    top_updated = updated[candidate]
            deepest.best = top
            deepest.best_head = self._head[top]  # type: ignore[index]  # the node has heads
        else:
            _demote(self, deepest)
        # h_new, one event longer than h_c, when the history and the cap allow.
        if correct is None:
            length = 1
            parent = self._root
        else:
            parent = correct_node
            length = parent.depth + 1
        if length <= len(history) and (self._max_length is None or length <= self._max_length):
            key = history[-length]
            child = parent.get(key)
            if child is None:
                child = parent[key] = _Node(key, parent, length)
            node = child
            clock += 1
            new = len(self._head)
            self._head.append(event)
            self._node.append(node)
            self._hits.append(1)
            self._misses.append(0)
            updated.append(clock)
            heads = node.heads
            if heads is _NO_HEADS:
                heads = node.heads = {}
            heads[event] = new
            # Confidence 1 and the newest stamp: nothing in its node beats it.
            if node.heap is None:
                node.best = new
                node.best_head = event
            else:
                _promote(self, node, new)
            if length > self._depth:
                self._depth = length
        if correct is not None and self._counting == "paper":
            clock += 1
            self._hits[correct] += 1
            updated[correct] = clock
            # Newest stamp: it takes over its node unless strictly less confident.
            if correct_node.best != correct:
                if not _better(self, correct_node.best, correct):  # type: ignore[arg-type]
                    _promote(self, correct_node, correct)
                else:
                    _push(self, correct_node, correct)
        self._clock = clock

    def _path(self) -> list[_Node]:
        """The matching nodes, shortest context first (path[d-1] has depth d)."""
        kids = self._root
        path: list[_Node] = []
        for past in reversed(self._history):
            node = kids.get(past)
            if node is None:
                break
            path.append(node)
            kids = node
        return path

    def _count_all(self, deepest: _Node, event: Hashable) -> None:
        """The "support" policy: count every matching hypothesis, longest first."""
        path = self._path()
        right = self._head[deepest.best] == event  # type: ignore[index]  # h_max's node
        correct_node = None
        for node in reversed(path):
            if event in node.heads:
                correct_node = node
                break
        hits, misses, updated = self._hits, self._misses, self._updated
        clock = self._clock
        for node in reversed(path):
            heads = node.heads
            if not heads:
                continue
            right_one = heads.get(event)
            # Every other hypothesis of the node misses: with unique stamps in
            # creation order (head tables keep insertion order), the new best
            # is the most confident, the later one on a tie; found in the
            # same pass as the counting.
            top = None
            top_hits = 0
            top_total = 1
            for i in heads.values():
                clock += 1
                h = hits[i]
                if i == right_one:
                    h += 1
                    hits[i] = h
                    total = h + misses[i]
                else:
                    total = h + misses[i] + 1
                    misses[i] = total - h
                updated[i] = clock
                if h * top_total >= top_hits * total:
                    top = i
                    top_hits = h
                    top_total = total
            node.best = top
            node.best_head = self._head[top]  # type: ignore[index]  # the node has heads
            node.heap = None
        self._clock = clock
        if not right:
            self._add(correct_node.depth + 1 if correct_node is not None else 1, event, path)

    def _add(self, length: int, event: Hashable, path: list[_Node] | None = None) -> None:
        """Create ``(e_{t-length+1}, ..., e_t) => event``, if history and cap allow."""
        history = self._history
        if length > len(history) or (self._max_length is not None and length > self._max_length):
            return
        node: _Node | None
        if path is not None and length <= len(path):
            node = path[length - 1]
        else:
            # The parent context is on the path (it holds h_c) or is the root;
            # a call without a path creates a body of one event.
            parent = path[length - 2] if length > 1 else self._root  # type: ignore[index]
            key = history[-length]
            node = parent.get(key)
            if node is None:
                node = parent[key] = _Node(key, parent, length)
        clock = self._clock + 1
        self._clock = clock
        self._append(node, event, 1, 0, clock)
        # Confidence 1 and the newest stamp: nothing in its node beats it.
        _promote(self, node, len(self._head) - 1)

    def _append(self, node: _Node, event: Hashable, hits: int, misses: int, updated: int) -> int:
        new = len(self._head)
        self._head.append(event)
        self._node.append(node)
        self._hits.append(hits)
        self._misses.append(misses)
        self._updated.append(updated)
        if node.heads is _NO_HEADS:
            node.heads = {}
        node.heads[event] = new
        if node.depth > self._depth:
            self._depth = node.depth
        return new

    def _trim(self) -> None:
        # The depth grows by at most one per step, as does the history, so
        # the kept events always cover the longest match and the next body.
        keep = _keep(self._depth)
        del self._history[:-keep]
        self._trim_at = 4 * keep

    def reset(self) -> None:
        """Start a new sequence: forget the history, keep the library."""
        self._history = []
        self._reached = None

    def fit(self, sequences: Iterable[Iterable[Hashable]]) -> PSL:
        """Learn each sequence in turn, the history reset before each and after the last."""
        if isinstance(sequences, (str, bytes)):
            raise TypeError(
                "fit takes an iterable of sequences, got a single "
                f"{type(sequences).__name__}: wrap it in a list"
            )
        learn_one = self.learn_one
        for sequence in sequences:
            self.reset()
            for event in sequence:
                learn_one(event)
        self.reset()
        return self

    # -- prediction -----------------------------------------------------------

    def predict_one(self) -> Hashable:
        """Algorithm 2: the head of h_max for the next event; None when nothing matches."""
        node = _deepest(self._root, self._history)
        return None if node is None else self._head[node.best]  # type: ignore[index]

    def predict_proba_one(self) -> dict[Hashable, float]:
        """A distribution over the next event (see :func:`backoff_proba`); empty when nothing matches."""
        if not self._history:
            return {}
        node = _reach(self._root, None, self._history)
        return backoff_proba(_levels(self, node))

    def best_match(self) -> Hypothesis | None:
        """h_max given the current history, or None."""
        node = _deepest(self._root, self._history)
        return None if node is None else Hypothesis(self, node.best)  # type: ignore[arg-type]

    def tracker(self) -> Tracker:
        """A read-only view of this library with its own history (recognition, control)."""
        return Tracker(self)

    # -- state and files (the file format is in psl.modelfile) ---------------

    def state(self) -> dict[str, Any]:
        """Everything the library is, as plain data: ``{"counting",
        "max_length", "clock", "hypotheses"}``, the hypotheses as ``(body,
        head, hits, misses, updated)`` tuples in creation order (the index
        is the id). The history is not part of it: :meth:`from_state` gives
        a library that starts a new sequence."""
        return {
            "counting": self._counting,
            "max_length": self._max_length,
            "clock": self._clock,
            "hypotheses": [
                (h.body, h.head, self._hits[h.id], self._misses[h.id], self._updated[h.id])
                for h in self
            ],
        }

    @classmethod
    def from_state(cls, state: dict[str, Any], source: str = "the PSL library state") -> PSL:
        """The library :meth:`state` described. ModelFormatError naming
        ``source`` when the state breaks a library's invariants: a body
        longer than ``max_length``, a body and head given twice, a stamp
        given twice or after the clock."""
        try:
            model = cls(counting=state["counting"], max_length=state["max_length"])
        except ValueError as error:
            raise ModelFormatError(source, str(error)) from None
        clock = state["clock"]
        stamps: set[int] = set()
        for index, (body, head, hits, misses, updated) in enumerate(state["hypotheses"]):
            where = f"hypothesis {index}"
            body = tuple(body)
            if not body:
                raise ModelFormatError(source, f"{where}: body is empty")
            if model._max_length is not None and len(body) > model._max_length:
                raise ModelFormatError(
                    source,
                    f"{where}: body of {len(body)} events is longer "
                    f"than max_length {model._max_length}",
                )
            if hits < 1 or misses < 0:
                raise ModelFormatError(
                    source,
                    f"{where}: {hits} hits and {misses} misses; a hypothesis has at least 1 hit",
                )
            if updated < 1:
                raise ModelFormatError(source, f"{where} has stamp {updated}; stamps start at 1")
            if updated > clock:
                raise ModelFormatError(
                    source, f"{where} was updated at {updated}, after the library's clock {clock}"
                )
            if updated in stamps:
                raise ModelFormatError(
                    source,
                    f"{where} shares the stamp updated={updated} "
                    "with another hypothesis; stamps are unique",
                )
            stamps.add(updated)
            if not model._insert(body, head, hits, misses, updated):
                raise ModelFormatError(
                    source, f"{where} repeats the body and head of an earlier hypothesis"
                )
        model._clock = clock
        return model

    def to_dict(self) -> dict[str, Any]:
        """The library as a JSON-able, versioned dict (the history is not kept)."""
        return modelfile.library_to_dict(self.state())

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "the PSL library dict") -> PSL:
        """Rebuild a library from :meth:`to_dict`'s output; ModelFormatError names ``source``."""
        return cls.from_state(modelfile.library_from_dict(data, source), source)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the library as JSON, gzip-compressed when the name ends in ``.gz``."""
        modelfile.save(self.state(), path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PSL:
        """Read a library written by :meth:`save`; ModelFormatError when it is not one."""
        return cls.from_state(modelfile.load(path), os.fspath(path))

    def _insert(
        self, body: tuple[Hashable, ...], head: Hashable, hits: int, misses: int, updated: int
    ) -> bool:
        """Add a hypothesis (from a state); False when (body, head) exists already."""
        node = self._root
        for depth, key in enumerate(reversed(body), start=1):
            child = node.get(key)
            if child is None:
                child = node[key] = _Node(key, node, depth)
            node = child
        if head in node.heads:
            return False
        new = self._append(node, head, hits, misses, updated)
        if node.best is None or _better(self, new, node.best):
            node.best = new
            node.best_head = head
        return True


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

    def __init__(self, model: PSL):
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
        self._end = _reach(model._root, self._end, history)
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
            end = _reach(root, end, history)
            if len(history) > self._trim_at:
                self._trim()
        self._end = end
        self._size = len(self._model._head)
        return answers

    def predictions(self, sequence: Iterable[Hashable]) -> list[Hashable]:
        """:meth:`predict` before each event of ``sequence``, then the event
        pushed, for every event (see :meth:`_follow`)."""
        return self._follow(sequence, self._prediction_at)

    def best_correct_ids(self, sequence: Iterable[Hashable]) -> list[int | None]:
        """:meth:`best_correct_id` of each event of ``sequence`` before it is
        pushed, for every event (see :meth:`_follow`)."""
        return self._follow(sequence, _best_correct_at)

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


def _best_correct_at(node: _Node | None, event: Hashable) -> int | None:
    """The id of the deepest hypothesis with head ``event`` on the path that
    ends at ``node`` (Algorithm 3's b(i)), or None."""
    while node is not None and node.depth:
        found = node.heads.get(event)
        if found is not None:
            return found
        node = node.parent
    return None
