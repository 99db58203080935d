"""The context trie of a PSL library: its nodes, and how a node keeps the
best of its hypotheses by (confidence, updated) (the module docstring of
:mod:`psl.learner` has the design). Pure: no I/O."""

from __future__ import annotations

import heapq
from array import array
from collections.abc import Hashable, Iterable
from typing import Protocol


#: The shared head table of a node that only carries deeper contexts (only a
#: loaded library can have one). Never mutated either.
_NO_HEADS: dict[Hashable, int] = {}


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


class _Rows(Protocol):
    """What the trie's functions, :class:`~psl.hypothesis.Hypothesis` and
    :class:`~psl.tracker.Tracker` read of a library (:class:`~psl.learner.PSL`):
    its root and depth, and the hypotheses' columns, indexed by id."""

    _root: _Node
    _depth: int
    _head: list[Hashable]
    _node: list[_Node]
    _hits: array[int]
    _misses: array[int]
    _updated: array[int]


def _better(m: _Rows, a: int, b: int) -> bool:
    """True when hypothesis ``a`` beats ``b`` by (confidence, updated).

    Confidences are compared exactly, as fractions, so no rounding can tie or
    untie two hypotheses.
    """
    hits, misses = m._hits, m._misses
    left = hits[a] * (hits[b] + misses[b])
    right = hits[b] * (hits[a] + misses[a])
    return left > right or (left == right and m._updated[a] > m._updated[b])


def _rescan(m: _Rows, node: _Node) -> None:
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


def _push(m: _Rows, node: _Node, candidate: int) -> None:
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


def _build(m: _Rows, node: _Node) -> bool:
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


def _demote(m: _Rows, node: _Node) -> None:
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


def _promote(m: _Rows, node: _Node, candidate: int) -> None:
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


def _levels(m: _Rows, node: _Node | None) -> list[list[tuple[Hashable, float]]]:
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


def _best_correct_at(node: _Node | None, event: Hashable) -> int | None:
    """The id of the deepest hypothesis with head ``event`` on the path that
    ends at ``node`` (Algorithm 3's b(i)), or None."""
    while node is not None and node.depth:
        found = node.heads.get(event)
        if found is not None:
            return found
        node = node.parent
    return None
