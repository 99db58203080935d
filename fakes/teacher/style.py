"""The kind of person the teacher plays: its :class:`Style`, drawn per run."""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from khepera.errors import ConfigError


if TYPE_CHECKING:
    pass
from fakes.teacher.actions import STYLES


# --- the person --------------------------------------------------------------------


@dataclass(frozen=True)
class Style:
    """One person's habits for one run (drawn by :meth:`draw`).

    lookahead_mm: how far ahead on the centre line the person aims.
    arc_threshold_deg / spin_threshold_deg: heading errors above which an
    arc key, then a spin key, is pressed instead of forward.
    lag_probability: chance per stage that the previous key is held one
    stage too long (reaction time).
    overshoot_probability: chance that a turn is held 1-3 stages too long
    and then corrected.
    creep_probability: share of stages with forward pressed while creeping
    up to the cylinder or the corner (tapping the key).
    pause_s: (low, high) pause between phases, s.
    handover_mm: how far before and after a region boundary both skills are
    marked (the overlap of the template).
    name: the kind of person (:data:`STYLES`); the fields below are the
    ``casual`` person's (the ``steady`` one's are their defaults):
    after_hands_s: (low, high) wait after the hands have acted, s.
    forward_share: share of the stages on which forward is pressed where it
    is meant while driving (1: the cruising speed; below 1, tapping it: a
    slower speed level, the robot covering that share of the distance).
    correction_probability: chance per driving stage of a short wrong move
    (an arc or spin key held 2-4 stages) undone at once (the reverse key as
    long).
    exit_either_way: the unload's last turn, towards the room's exit, is
    made either way round (drawn per run), not always right.
    """

    lookahead_mm: float
    arc_threshold_deg: float
    spin_threshold_deg: float
    lag_probability: float
    overshoot_probability: float
    creep_probability: float
    pause_s: tuple[float, float]
    handover_mm: float
    name: str = "steady"
    after_hands_s: tuple[float, float] = (0.5, 2.0)
    forward_share: float = 1.0
    correction_probability: float = 0.0
    exit_either_way: bool = False

    @classmethod
    def draw(cls, rng: random.Random, name: str = "steady") -> Style:
        """One run's habits of the person ``name`` (:data:`STYLES`). The
        ``steady`` person's draws are the first of the ``casual`` one's, so
        a seed gives both the same base habits."""
        if name not in STYLES:
            raise ConfigError(f"teacher: unknown style {name!r}; known: {', '.join(STYLES)}.")
        base: dict[str, Any] = dict(
            lookahead_mm=rng.uniform(70.0, 110.0),
            arc_threshold_deg=rng.uniform(4.0, 8.0),
            spin_threshold_deg=rng.uniform(30.0, 45.0),
            lag_probability=rng.uniform(0.0, 0.12),
            overshoot_probability=rng.uniform(0.15, 0.4),
            creep_probability=rng.uniform(0.5, 0.8),
            pause_s=(rng.uniform(0.2, 0.5), rng.uniform(0.8, 1.5)),
            handover_mm=rng.uniform(15.0, 45.0),
        )
        if name == "steady":
            return cls(**base)
        # Waits of any length (up to 4 s), a slow speed level in half the
        # runs, corrections now and then, the exit turn either way.
        base["pause_s"] = (rng.uniform(0.1, 0.5), rng.uniform(1.5, 4.0))
        return cls(
            **base,
            name=name,
            after_hands_s=(0.3, rng.uniform(2.0, 4.0)),
            forward_share=1.0 if rng.random() < 0.5 else rng.uniform(0.55, 0.75),
            correction_probability=rng.uniform(0.003, 0.01),
            exit_either_way=True,
        )
