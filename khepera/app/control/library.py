"""What the controllers read of a frozen PSL library (:class:`ControlLibrary`),
in a module of its own: the driver and the training both name it, and
neither may import the other for it."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from psl import Hypothesis, Tracker


class ControlLibrary(Protocol):
    """What the controllers read of a frozen library (a :class:`psl.PSL`):
    trackers of their own, and its hypotheses."""

    def tracker(self) -> Tracker: ...
    def __iter__(self) -> Iterator[Hypothesis]: ...
