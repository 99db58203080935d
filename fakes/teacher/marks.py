"""What the teacher's scripts mark: a :class:`PhaseRecord` per phase, and the
rule that gives each stage's skills.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass
class PhaseRecord:
    """One phase of a demonstration: stages ``first``..``last`` (inclusive;
    ``last`` < ``first`` for a phase that took no stage)."""

    name: str
    first: int
    last: int = -1
    timed_out: bool = False


MarkRule = Callable[[object], frozenset]


def _fixed(*skills: str) -> MarkRule:
    marks = frozenset(skills)
    return lambda world: marks
