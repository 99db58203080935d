"""The live view of a live run (recognize, drive, the demo, stages from a
CAN bus): an annotator that runs the recognizers on each stage, writes the
optional JSON-lines log of every method's lambda, keeps the error against
the stages' marks and hands the stage on with its lambdas; a display sink
that turns the annotated stage into a HUD snapshot; and the summary every
such run prints. The HUD itself is :mod:`khepera.app.hud`.

:meth:`LiveView.attach` wires both into a loop (or a
:class:`~khepera.stream.StageFanout` for a replay): the log is a record, so
the view is critical (a log that cannot be written stops the robot); the
display is not (a display that fails is dropped and the run goes on)."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import replace
from typing import TYPE_CHECKING, Protocol

import numpy as np

from khepera.app.recognition import LiveRecognition
from khepera.events import Discretizer
from khepera.stage import Stage

if TYPE_CHECKING:
    from khepera.app.hud import HudSnapshot
    from khepera.stream import SensorMotorLoop, StageFanout


class SerialCounts(Protocol):
    """The serial line's counts the HUD shows."""

    @property
    def retries(self) -> int: ...
    @property
    def timeouts(self) -> int: ...


class Origin(Protocol):
    """Where the stages come from, as the HUD names it: a robot
    (:class:`~khepera.robot.Khepera`) or a bus (its name, no serial counts)."""

    @property
    def url(self) -> str: ...
    @property
    def stats(self) -> SerialCounts: ...


class Display(Protocol):
    """What shows the HUD's snapshots (:class:`~khepera.app.hud.LiveHud`)."""

    def show(self, snapshot: HudSnapshot) -> None: ...


class WorldView(Protocol):
    """What the HUD shows of a simulated world."""

    def text_map(self, cols: int = ..., rows: int = ...) -> str: ...
    @property
    def carrying(self) -> bool: ...


class LiveView:
    """The recognizers on every stage, an optional JSON-lines log of every
    method's lambda, optional pacing, and the error against the stages'
    marks when there are any (the teacher marks what it does); its
    :attr:`display_sink` shows HUD snapshots on ``display``."""

    name = "the live view"

    def __init__(
        self,
        robot: Origin,
        live: LiveRecognition,
        *,
        display: Display | None = None,
        log_path: str | os.PathLike[str] | None = None,
        speed: float = 0.0,
        world: WorldView | Callable[[], WorldView] | None = None,
        driver_name: str = "",
        app_name: str = "recognize",
    ):
        self.robot = robot
        self.live = live
        self.display = display
        self.world = world
        self.speed = speed
        self.driver_name = driver_name
        self.app_name = app_name
        self.discretizer: Discretizer = live.model.discretizer
        # Line-buffered: every stage's line reaches the file before the next
        # stage, so a write that fails stops the run at that stage.
        self._log = open(log_path, "x", encoding="utf-8", buffering=1) if log_path else None
        self._wall0: float | None = None
        self._errors: list[float] = []
        self._wall_times: list[float] = []
        self.last: Stage | None = None
        self.display_sink = _DisplaySink(self)
        if log_path:
            self.name = f"the live view's log {log_path}"

    def attach(self, loop: SensorMotorLoop | StageFanout) -> None:
        """Wire the view into ``loop`` (a SensorMotorLoop or a StageFanout):
        itself as an annotator (critical: it writes the log), the display
        as a non-critical sink."""
        loop.annotate(self)
        loop.subscribe(self.display_sink, critical=False)

    def annotate(self, stage: Stage) -> Stage:
        """Run the recognizers on ``stage``, log it, pace; the stage with
        the primary method's lambdas."""
        self.live.on_stage(stage)
        stage = replace(stage, lambdas=self.live.lambdas())
        self.last = stage
        self._wall_times = (self._wall_times + [time.monotonic()])[-20:]
        everything = self.live.all_lambdas()
        skills = self.live.model.skills
        if stage.marks:
            marked = [1.0 / len(stage.marks) if s in stage.marks else 0.0 for s in skills]
            primary = everything[self.live.primary]
            self._errors.append(
                float(np.mean([abs(primary[s] - m) for s, m in zip(skills, marked)]))
            )
        if self._log is not None:
            self._log.write(
                json.dumps(
                    {
                        "k": stage.k,
                        "t": round(stage.t, 4),
                        "action": list(stage.action),
                        "marks": sorted(stage.marks),
                        "lambda": everything,
                    }
                )
                + "\n"
            )
        if self.speed > 0:
            if self._wall0 is None:
                self._wall0 = time.monotonic() - stage.t / self.speed
            delay = self._wall0 + stage.t / self.speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return stage

    def on_stage(self, stage: Stage) -> None:
        """As a plain subscriber (no display): :meth:`annotate`."""
        self.annotate(stage)

    def rate_hz(self) -> float:
        """Stages per wall second over the last 20 stages."""
        times = self._wall_times
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    @property
    def mean_error(self) -> float | None:
        """Mean |lambda - lambda'| of the primary method over marked stages."""
        return float(np.mean(self._errors)) if self._errors else None

    def snapshot(self) -> HudSnapshot:
        from khepera.app.hud import HudSnapshot

        stage = self.last
        world = self.world() if callable(self.world) else self.world
        return HudSnapshot(
            port=self.robot.url,
            app=self.app_name,
            k=stage.k if stage else None,
            t=stage.t if stage else 0.0,
            proximity=stage.proximity if stage else None,
            levels=tuple(self.discretizer.level(v) for v in stage.proximity) if stage else None,
            action=stage.action if stage else (0, 0),
            action_symbol=self.discretizer.action(stage.action) if stage else "u:0,0",
            rate_hz=self.rate_hz(),
            retries=self.robot.stats.retries,
            timeouts=self.robot.stats.timeouts,
            strict_note=getattr(self.robot, "strict_note", None),
            skills=self.live.model.skills,
            marks=stage.marks if stage else frozenset(),
            lambdas=(
                dict(stage.lambdas)
                if stage is not None and stage.lambdas is not None
                else self.live.lambdas()
            ),
            model_note=f"{self.live.primary} lambda; driven by {self.driver_name}",
            world_map=world.text_map(60, 16) if world is not None else None,
            carrying=world.carrying if world is not None else None,
        )

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None


class _DisplaySink:
    """The view's display as a sink of the annotated stages."""

    def __init__(self, view: LiveView):
        self.view = view
        self.name = "the live display"

    def on_stage(self, stage: Stage) -> None:
        if self.view.display is not None:
            self.view.display.show(self.view.snapshot())

    def close(self) -> None:
        pass


def print_final_lambdas(head: str, view: LiveView, marks_of: str) -> None:
    """What a live run ends with: ``head``, every method's final lambda, and
    the primary method's mean error against ``marks_of`` (when the stages
    were marked)."""
    live = view.live
    print(f"{head}; final lambda:")
    for method, values in live.all_lambdas().items():
        cells = "  ".join(f"{skill} {value:.2f}" for skill, value in values.items())
        print(f"  {method:<6} {cells}")
    if view.mean_error is not None:
        print(f"mean error of {live.primary} against {marks_of}: {view.mean_error:.3f}")


def print_dropped(command: str, dropped: Iterable[str]) -> None:
    """The summary's line per sink that failed and was dropped (stderr)."""
    for sentence in dropped:
        print(f"khepera {command}: {sentence}", file=sys.stderr)
