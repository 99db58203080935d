"""The sensor-motor loop: a robot turned into a stream of stages.

At every stage k the loop sends the current action u_k (``D,l,r``) and reads
the observation y_k (``N``, optionally ``O``, ``H``, ``E``) in one pipelined
batch, so a stage costs one round of line time, then hands a
:class:`~khepera.stage.Stage` to every subscriber (recorder, recognizers,
HUD, CAN publisher). Stages are paced on a fixed grid of ``1 / rate_hz``
seconds on the robot's clock: wall time on a robot, virtual time on a
``sim://?realtime=0`` port, so the same loop simulates ten minutes of
demonstrations in seconds.

A stage that takes longer than its period is an *overrun*: it is counted,
given to ``on_overrun`` and the missed grid ticks are skipped (the loop never
bursts to catch up and never drifts silently). On a driver failure the loop
stops the motors (best effort), closes every subscriber and raises one
:class:`StreamError` that says what failed and after how many stages.

Where a stage goes (:class:`StageFanout`, shared by the loop and
:func:`replay`): first through the *annotators*, in the order added (the
live recognizers, which set :attr:`Stage.lambdas`), then to every *sink*
(``on_stage``), which all get the same annotated stage, so no sink depends
on the order of subscription. A sink is *critical* or not:

- ``subscribe(recorder)`` (critical, the default): a sink whose loss would
  lose data. When it fails the loop stops the robot (``D,0,0``) and raises
  one :class:`StreamError` naming the sink, the stage and the cause; what the
  sink had taken before is kept (a recorder flushes every line).
- ``subscribe(display, critical=False)``: a display or telemetry sink (HUD,
  CAN publisher). When it fails it is counted, reported once (a warning on
  the ``khepera.stream`` log, one line on stderr when logging is not set
  up, and in :attr:`StreamStats.dropped` for the run's summary), closed and
  dropped; the robot goes on driving and the other sinks get every stage.

Annotators are critical (a stage whose lambdas could not be computed must
not reach the sinks unannotated). A :class:`StreamError` (the teleop
watchdog's stall) or a KeyboardInterrupt inside a sink is never taken for a
sink failure.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from dataclasses import replace as _replace
from typing import Any, Protocol
from collections.abc import Callable, Iterable, Mapping, Sequence

import serial

from khepera import protocol as p
from khepera.clock import Clock
from khepera.errors import ConfigError, KheperaError
from khepera.stage import Stage, StageAnnotator, StageSubscriber

log = logging.getLogger(__name__)

DEFAULT_RATE_HZ = 10.0
#: Observations the loop can read besides the proximity sensors, by letter.
OPTIONAL_READINGS = ("O", "H", "E")

#: Errors that mean the robot or its port failed (not a programming error).
DRIVER_FAILURES = (KheperaError, serial.SerialException, OSError)


class StreamError(KheperaError):
    """The loop ended because the robot, its port or a subscriber failed."""


class StageRobot(Protocol):
    """What the loop needs of a robot (:class:`khepera.robot.Khepera`): its
    clock, and a pipelined exchange of a stage's commands. It may also have
    ``plan_stage(commands, period_s)``, told the batch and its period once."""

    @property
    def clock(self) -> Clock: ...

    def pipeline(self, commands: Iterable[p.Command]) -> list[p.Reply]: ...


class LiveRecognizer(Protocol):
    """A recognizer fed every stage (``RecognizerLive``'s interface): its
    ``lambdas()`` are each skill's share for the stage it was last fed."""

    def on_stage(self, stage: Stage) -> None: ...

    def lambdas(self) -> Mapping[str, float]: ...

    def close(self) -> None: ...


class Controller(Protocol):
    """Chooses the action of each stage.

    ``next_action(last)`` gets the previous stage (None before the first)
    and returns the (left, right) speed for this stage, pulses per 10 ms.
    A controller may also have ``marks() -> frozenset[str]``: the skill marks
    active at this stage (a teacher marks what it demonstrates; teleop marks
    what the person toggled). Returning None from ``next_action`` ends the
    stream after the current stage count (a finished demonstration).
    """

    def next_action(self, last: Stage | None) -> tuple[int, int] | None: ...


class ConstantController:
    """Always the same action: for tests, benchmarks and ``sensors``."""

    def __init__(self, action: tuple[int, int] = (0, 0)):
        self.action = (int(action[0]), int(action[1]))

    def next_action(self, last: Stage | None) -> tuple[int, int]:
        return self.action


class ScriptedController:
    """Plays a fixed action sequence (replay of a recording), with its marks,
    then ends the stream."""

    def __init__(
        self, actions: Sequence[tuple[int, int]], marks: Sequence[frozenset[str]] | None = None
    ):
        self.actions = [(int(a[0]), int(a[1])) for a in actions]
        self._marks = list(marks) if marks is not None else None
        self._index = -1

    def next_action(self, last: Stage | None) -> tuple[int, int] | None:
        self._index += 1
        if self._index >= len(self.actions):
            return None
        return self.actions[self._index]

    def marks(self) -> frozenset[str]:
        if self._marks is None or not 0 <= self._index < len(self._marks):
            return frozenset()
        return self._marks[self._index]


@dataclass
class StreamStats:
    """What a run of the loop did.

    ``stages``: stages emitted; ``overruns``: stages that took longer than
    the period; ``skipped_ticks``: grid ticks lost to overruns; ``elapsed``:
    seconds on the loop's clock from the first stage to the end;
    ``worst_stage``: the longest stage, seconds; ``dropped``: what failed
    among the non-critical sinks (one sentence each).
    """

    stages: int = 0
    overruns: int = 0
    skipped_ticks: int = 0
    elapsed: float = 0.0
    worst_stage: float = 0.0
    stop_reason: str = ""
    #: One sentence per non-critical sink that failed and was dropped.
    dropped: list[str] = field(default_factory=list)

    @property
    def rate_hz(self) -> float:
        """Stages per second of the loop's clock."""
        return self.stages / self.elapsed if self.elapsed > 0 else 0.0


def _reason(part: object, error: BaseException) -> str:
    """The error's sentence without a trailing period or a repeat of the
    part's own name (a CAN publisher's errors start with it)."""
    text = str(error).strip().rstrip(".") or type(error).__name__
    prefix = f"{sink_name(part)}: "
    return text[len(prefix) :] if text.startswith(prefix) else text


def sink_name(sink: object) -> str:
    """A few words naming a sink in messages: its ``name``, the recording it
    writes (``path``), or its class."""
    name = getattr(sink, "name", None)
    if isinstance(name, str) and name:
        return name
    path = getattr(sink, "path", None)
    if path is not None:
        return f"the recording {path}"
    return type(sink).__name__


class StageFanout:
    """Annotators, then sinks, critical or not: where every stage goes.

    ``dropped`` (a list, shared with the loop's :class:`StreamStats`) gets
    one sentence per non-critical sink that failed.
    """

    def __init__(
        self, dropped: list[str] | None = None, *, outcome: str = "the stream stopped"
    ) -> None:
        #: What a critical sink's failure leads to, for its sentence.
        self.outcome = outcome
        self.annotators: list[StageAnnotator] = []
        self.sinks: list[tuple[StageSubscriber, bool]] = []
        self.dropped = dropped if dropped is not None else []
        self._gone: list[StageSubscriber] = []

    def annotate(self, annotator: StageAnnotator) -> None:
        """Run ``annotator`` on every stage, after those added before it and
        before every sink."""
        self.annotators.append(annotator)

    def subscribe(self, sink: StageSubscriber, *, critical: bool = True) -> None:
        """Give every stage to ``sink``; ``critical=False`` for a display or
        telemetry sink whose failure must not stop the robot."""
        self.sinks.append((sink, critical))

    def is_dropped(self, sink: StageSubscriber) -> bool:
        """Whether ``sink`` failed and was dropped."""
        return any(gone is sink for gone in self._gone)

    def feed(self, stage: Stage) -> Stage:
        """One stage through the annotators and to every sink; returns the
        annotated stage. A critical sink's failure raises (see the module)."""
        for annotator in self.annotators:
            try:
                stage = annotator.annotate(stage)
            except StreamError:
                raise
            except DRIVER_FAILURES as error:
                raise self._failed(annotator, stage, error) from error
        # No copy per stage: drop() rebinds self.sinks, this loop keeps the old list.
        for sink, critical in self.sinks:
            try:
                sink.on_stage(stage)
            except StreamError:
                raise
            except Exception as error:
                if not critical:
                    self.drop(sink, error, stage.k)
                elif isinstance(error, DRIVER_FAILURES):
                    raise self._failed(sink, stage, error) from error
                else:
                    raise  # a programming error: its traceback says more than a sentence
        return stage

    def _failed(self, part: object, stage: Stage, error: BaseException) -> StreamError:
        return StreamError(
            f"{sink_name(part)} failed at stage {stage.k}, so {self.outcome}: "
            f"{_reason(part, error)}."
        )

    def drop(self, sink: StageSubscriber, error: BaseException, k: int | None = None) -> None:
        """Take a failed non-critical sink out: counted, said once, closed.
        Public for a sink's owner that calls it outside a stage (the teleop
        app shows the HUD on a key press, too)."""
        if self.is_dropped(sink):
            return
        self.sinks = [(s, c) for s, c in self.sinks if s is not sink]
        self._gone.append(sink)
        where = f" at stage {k}" if k is not None else ""
        reason = _reason(sink, error)
        sentence = (
            f"{sink_name(sink)} failed{where} and was dropped ({reason}); the robot "
            f"goes on and the other sinks get every stage."
        )
        self.dropped.append(sentence)
        log.warning("%s", sentence)
        try:
            sink.close()
        except Exception as close_error:  # it failed already; the run goes on
            log.debug("closing the dropped %s failed: %s", sink_name(sink), close_error)

    def close(self, failure: BaseException | None) -> None:
        """Close every annotator and sink (all of them, even if one fails);
        a critical one's failure to close raises a StreamError unless the
        stream already failed."""
        first_error: BaseException | None = None
        parts = [(a, True) for a in self.annotators] + list(self.sinks)
        for part, critical in parts:
            try:
                part.close()
            except Exception as error:  # every part gets closed
                if not critical:  # the stages all reached it; say so, do not raise
                    sentence = f"closing {sink_name(part)} failed ({_reason(part, error)})."
                    self.dropped.append(sentence)
                    log.warning("%s", sentence)
                    continue
                log.error("closing %s failed: %s", sink_name(part), error)
                first_error = first_error or error
        if first_error is not None and failure is None:
            raise StreamError(
                f"the stream ended but a subscriber failed to close: {first_error}"
            ) from first_error


@dataclass
class SensorMotorLoop:
    """A fixed-rate sensor-motor loop over a :class:`khepera.robot.Khepera`.

    ``rate_hz``: stages per second (10 by default, as a person teleoperates).
    ``readings``: optional readings besides ``N``, a subset of ``"OHE"``.
    ``clock``: the clock that paces the loop; by default the robot's
    (virtual time on a virtual-time simulated port). ``pace=False`` runs the
    stages back to back (benchmarks of the line rate). ``subscribers``
    are critical sinks; :meth:`subscribe` and :meth:`annotate` add more
    (see the module for what happens when one fails).
    """

    robot: StageRobot
    controller: Controller = field(default_factory=ConstantController)
    rate_hz: float = DEFAULT_RATE_HZ
    readings: Sequence[str] = ()
    clock: Clock | None = None
    subscribers: list[StageSubscriber] = field(default_factory=list)
    on_overrun: Callable[[int, float], None] | None = None
    pace: bool = True

    def __post_init__(self) -> None:
        if not (
            isinstance(self.rate_hz, (int, float))
            and math.isfinite(self.rate_hz)
            and self.rate_hz > 0
        ):
            raise ConfigError(
                f"the stage rate must be a positive number of Hz, not {self.rate_hz!r}."
            )
        readings = tuple(str(r).upper() for r in self.readings)
        unknown = [r for r in readings if r not in OPTIONAL_READINGS]
        if unknown:
            raise ConfigError(
                f"unknown reading {unknown[0]!r}: the loop reads N and "
                f"optionally {', '.join(OPTIONAL_READINGS)}."
            )
        self.readings = readings
        if self.clock is None:
            self.clock = self.robot.clock
        # Tell the driver the stage it will exchange every period: with its
        # strict mode left to the rate (strict=None), it decides here.
        plan_stage = getattr(self.robot, "plan_stage", None)
        if plan_stage is not None:
            plan_stage(self.stage_commands((-p.SPEED_MAX, -p.SPEED_MAX)), self.period)
        self.stats = StreamStats()
        self.fanout = StageFanout(self.stats.dropped, outcome="the loop stopped the robot")
        for subscriber in self.subscribers:
            self.fanout.subscribe(subscriber)
        self._stop_requested = False
        self._motors_moved = False

    @property
    def period(self) -> float:
        """Seconds between stages."""
        return 1.0 / self.rate_hz

    def subscribe(self, subscriber: StageSubscriber, *, critical: bool = True) -> None:
        """Give every stage to ``subscriber``. Critical (the default: a
        recorder) stops the robot when it fails; ``critical=False`` (a
        display, a CAN publisher) is dropped and reported instead."""
        self.subscribers.append(subscriber)
        self.fanout.subscribe(subscriber, critical=critical)

    def annotate(self, annotator: StageAnnotator) -> None:
        """Run ``annotator`` (e.g. the live recognizers) on every stage
        before any subscriber gets it."""
        self.fanout.annotate(annotator)

    def stop(self) -> None:
        """Ask the loop to end after the current stage (thread- and
        signal-handler-safe: it only sets a flag)."""
        self._stop_requested = True

    def stage_commands(self, action: tuple[int, int]) -> list[p.Command]:
        """The pipelined batch of one stage: ``D``, ``N`` and the readings."""
        # Commands are immutable: the readings' are built once, and the
        # last stage's D is reused while the action stays the same.
        reads = self.__dict__.get("_read_commands")
        if reads is None or reads[0] != self.readings:
            reads = (self.readings, [p.build("N"), *(p.build(letter) for letter in self.readings)])
            self._read_commands = reads
        last = self.__dict__.get("_last_speed")
        if not (
            last is not None
            and type(action) is tuple
            and last[0] == action
            and type(action[0]) is int
            and type(action[1]) is int
        ):
            # (Only plain ints are reused: 5.0 or True must reach build's check.)
            last = (action, p.build("D", action[0], action[1]))
            self._last_speed = last
        return [last[1], *reads[1]]

    def stage_bytes(self) -> tuple[int, int]:
        """(bytes sent, bytes received at most) for one stage, the quantity
        the line rate bounds. Uses the widest action and readings."""
        commands = self.stage_commands((-p.SPEED_MAX, -p.SPEED_MAX))
        sent = sum(len(c.encode()) for c in commands)
        received = sum(p.max_reply_length(c) for c in commands)
        return sent, received

    def run(self, stages: int | None = None) -> StreamStats:
        """Run until ``stages`` stages were emitted, the controller ends, or
        :meth:`stop` is called. Closes every subscriber at the end, and
        stops the motors when the loop ends by an error."""
        clock = self.clock
        assert clock is not None  # __post_init__ set it
        period = self.period
        stats = self.stats
        start = clock.now()
        next_tick = start
        last: Stage | None = None
        k = 0
        failure: BaseException | None = None
        try:
            while not self._stop_requested and (stages is None or k < stages):
                if self.pace:
                    delay = next_tick - clock.now()
                    if delay > 0:
                        clock.sleep(delay)
                began = clock.now()
                action = self.controller.next_action(last)
                if action is None:
                    stats.stop_reason = "the controller finished"
                    break
                marks_of = getattr(self.controller, "marks", None)
                marks = frozenset(marks_of()) if marks_of is not None else frozenset()
                stage = self.fanout.feed(self._exchange(k, began - start, action, marks, start))
                last = stage
                k += 1
                stats.stages = k
                ended = clock.now()
                took = ended - began
                stats.worst_stage = max(stats.worst_stage, took)
                next_tick += period
                if self.pace and ended > next_tick:
                    missed = math.floor((ended - next_tick) / period) + 1
                    stats.overruns += 1
                    stats.skipped_ticks += missed - 1
                    next_tick += (missed - 1) * period
                    if self.on_overrun is not None:
                        self.on_overrun(stage.k, took)
                    log.debug("stage %d took %.4f s, over its %.4f s period", stage.k, took, period)
            else:
                stats.stop_reason = "stop requested" if self._stop_requested else f"{k} stages done"
        except BaseException as error:
            failure = error
            self._emergency_stop()
            wrapped = self._wrap(error, k)
            if wrapped is error:
                raise
            raise wrapped from error
        finally:
            stats.elapsed = clock.now() - start
            self.fanout.close(failure)
        return stats

    def _exchange(
        self, k: int, t: float, action: tuple[int, int], marks: frozenset[str], start: float
    ) -> Stage:
        # Typed by position, not by the union: Ack, Proximity, then the readings'.
        replies: list[Any] = self.robot.pipeline(self.stage_commands(action))
        self._motors_moved = self._motors_moved or action != (0, 0)
        t_observed = self.clock.now() - start  # type: ignore[union-attr]  # set in __post_init__
        # The replies come in stage_commands' order: D, N, then the readings.
        values = dict(zip(self.readings, replies[2:])) if self.readings else {}
        position = values.get("H")
        speed = values.get("E")
        ambient = values.get("O")
        return Stage(
            k=k,
            t=t_observed,
            action=(int(action[0]), int(action[1])),
            proximity=tuple(replies[1].values),
            ambient=tuple(ambient.values) if ambient is not None else None,
            position=(position.left, position.right) if position is not None else None,
            speed=(speed.left, speed.right) if speed is not None else None,
            marks=marks,
        )

    def _emergency_stop(self) -> None:
        if not self._motors_moved:
            return
        try:
            self.robot.pipeline([p.build("D", 0, 0)])
        except DRIVER_FAILURES as error:
            log.warning("could not stop the motors after the loop failed: %s", error)

    def _wrap(self, error: BaseException, k: int) -> BaseException:
        if isinstance(error, (KeyboardInterrupt, SystemExit, StreamError)):
            return error
        if isinstance(error, DRIVER_FAILURES):
            return StreamError(f"the sensor-motor loop stopped at stage {k}: {error}")
        return error


class StageLog:
    """A subscriber that keeps every stage in memory (tests, small runs)."""

    def __init__(self) -> None:
        self.stages: list[Stage] = []
        self.closed = False

    def on_stage(self, stage: Stage) -> None:
        self.stages.append(stage)

    def close(self) -> None:
        self.closed = True


def replay(stages: Iterable[Stage], subscribers: Iterable[StageSubscriber] | StageFanout) -> int:
    """Feed recorded stages through subscribers exactly as a live stream
    would (annotators, then ``on_stage`` per sink, ``close`` once, even on
    error); returns the number of stages fed. ``subscribers``: critical
    sinks, or a :class:`StageFanout` with annotators and sinks of both kinds."""
    if isinstance(subscribers, StageFanout):
        fanout = subscribers
    else:
        fanout = StageFanout()
        for subscriber in subscribers:
            fanout.subscribe(subscriber)
    count = 0
    failure: BaseException | None = None
    try:
        for stage in stages:
            fanout.feed(stage)
            count += 1
    except BaseException as error:
        failure = error
        raise
    finally:
        fanout.close(failure)
    return count


class LambdaAnnotator:
    """Makes a live recognizer (anything with ``on_stage``, ``lambdas()`` and
    ``close``, e.g. ``RecognitionModel.live()``) an annotator: it is fed
    every stage, and the stage the sinks get carries its lambdas."""

    def __init__(self, recognizer: LiveRecognizer) -> None:
        self.recognizer = recognizer

    def annotate(self, stage: Stage) -> Stage:
        self.recognizer.on_stage(stage)
        return _replace(stage, lambdas=dict(self.recognizer.lambdas()))

    def close(self) -> None:
        self.recognizer.close()
