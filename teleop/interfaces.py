"""What the teleop app needs of the application's parts it does not import:
a live recognizer, a live learner, a display and an autopilot (protocols;
the application passes its own)."""

from __future__ import annotations

from collections.abc import Sequence, Sized
from pathlib import Path
from typing import Any, Protocol

from khepera.events import Discretizer
from khepera.stage import Stage


class Recognizer(Protocol):
    """What the HUD needs from a live recognizer: fed every stage, asked for
    the responsibility lambda of every skill (0..1, summing to 1)."""

    def on_stage(self, stage: Stage) -> None: ...

    def close(self) -> None: ...

    def lambdas(self) -> dict[str, float]: ...


class LiveLearner(Protocol):
    """What the app uses of a live learner (``khepera.app.live.LiveLearner``:
    the application's, which teleop does not import)."""

    @property
    def skills(self) -> Sequence[str]: ...
    @property
    def discretizer(self) -> Discretizer: ...
    @property
    def settings(self) -> Any: ...
    @property
    def library(self) -> Sized: ...

    def new_demonstration(self) -> None: ...

    def stage(self, stage: Stage, autonomous: bool = False) -> None: ...

    def lambdas(self) -> dict[str, float]: ...

    def describe(self) -> str: ...

    def save(self, path: str | Path) -> Any: ...


class Display(Protocol):
    """Where snapshots go (the application's HUD,
    :class:`khepera.app.hud.LiveHud`, or a test's list)."""

    def show(self, snapshot: Any, force: bool = False) -> None: ...


class Autopilot(Protocol):
    """What ``p`` hands the wheels to (:class:`khepera.app.live.Autopilot`,
    made over the live learner): it follows the stream every stage, whoever
    drives, and predicts the next action (pulses per 10 ms)."""

    stopped_why: str | None

    def step(self, last: Stage | None) -> tuple[int, int]: ...

    def take_over(self) -> tuple[int, int]: ...

    def skill(self) -> str | None: ...
