"""One hypothesis of a library: a read-only view of its row. Pure: no I/O."""

from __future__ import annotations

from collections.abc import Hashable

from psl.trie import (
    _Rows,
)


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

    def __init__(self, model: _Rows, id: int):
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
