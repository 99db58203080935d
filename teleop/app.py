"""The teleoperation app: keys drive the robot, the HUD shows it, demonstrations
are recorded and marked.

:class:`TeleopApp` is the sensor-motor loop's controller and one of its
subscribers. Each stage it polls the key source once (without waiting),
applies the keys (:class:`teleop.control.KeyboardControl`), sends the latched
action; after the stage it feeds the recording, the recognizer and the HUD.
One thread: the loop paces itself, and a key waits at most one period.

With a live learner (``khepera teleop --learn``, :mod:`khepera.app.live`)
every stage the person drove is learned as it arrives; ``p`` hands the
wheels to PSL (the robot drives with what it has learned so far) and any
movement key takes them back; stages PSL drove are recorded as autonomous
and not learned; ``w`` writes the model (and every way out writes it too,
from the command).

teleop imports nothing of the application (``khepera.app``;
tests/test_layers.py checks it): what it needs from there is given to
:class:`TeleopApp` by the command (``khepera/app/commands/teleop.py``): the
HUD as ``display`` and the type of its snapshots as ``snapshot_type``
(``khepera.app.hud``), the live learner and the factory of its autopilot
(``khepera.app.live``).

Safety, in layers:

- a quit key ends the loop, then the app stops the motors (``D,0,0``,
  acknowledged) and the driver's ``close`` sends ``D,0,0`` once more;
- an error in the loop stops the motors (the loop's emergency stop) and the
  driver's ``close`` stops them again;
- :class:`SignalGuard`: SIGTERM, SIGHUP (and SIGINT, which raw mode turns
  into the key Ctrl-C) write ``D,0,0`` at once and unwind everything, so the
  terminal is restored too; further signals during that clean-up are ignored;
- :class:`StallWatchdog`: when no stage has completed within the stall limit
  (a few periods, and at least two driver timeouts, so one resent command is
  not a stall), SIGALRM writes ``D,0,0`` and ends the session with
  :class:`LoopStalled`.

The signal guard, the watchdog and the immediate stop are in
:mod:`teleop.safety` (importable from here too).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, Literal

from khepera.errors import KheperaError, ModelError, RecordingError
from khepera.events import Discretizer
from khepera.recording import SUFFIX, Recorder
from khepera.stage import Stage
from khepera.stream import LambdaAnnotator, SensorMotorLoop, StreamError

if TYPE_CHECKING:
    from khepera.robot import Khepera

from teleop.interfaces import (
    Autopilot as Autopilot,
    Display as Display,
    LiveLearner as LiveLearner,
    Recognizer as Recognizer,
)
from teleop.control import LEARN_KEYS, Effect, KeyboardControl
from teleop.keymap import KeyMap
from teleop.keys import KeySource
from teleop.safety import LoopStalled, SignalGuard, StallWatchdog, write_stop

#: The watchdog's limit in stage periods (and at least 2 driver timeouts).
STALL_PERIODS = 5
#: Stages over which the HUD's stage rate is measured.
RATE_WINDOW = 20
#: Text map size on the HUD, characters.
MAP_COLS, MAP_ROWS = 40, 18


@dataclass(frozen=True)
class RecordingState:
    """A recording in progress, as the HUD shows it: ``path``, ``stages``
    written, ``duration`` (seconds of stage time since it started),
    ``skill`` of the file."""

    path: str
    stages: int
    duration: float
    skill: str | None = None


@dataclass
class TeleopResult:
    """How a session ended: ``stages`` run, ``recordings`` saved (paths, in
    order), ``stop_reason``."""

    stages: int = 0
    recordings: list[Path] = field(default_factory=list)
    stop_reason: str = ""


class _ActiveRecording:
    def __init__(self, recorder: Recorder, skill: str | None):
        self.recorder = recorder
        self.skill = skill
        self.first: Stage | None = None
        self.last_t = 0.0

    def on_stage(self, stage: Stage, autonomous: bool = False) -> None:
        # Each demonstration is its own sequence: stage 0 at t = 0.
        if self.first is None:
            self.first = stage
        renumbered = replace(stage, k=stage.k - self.first.k, t=stage.t - self.first.t)
        if autonomous:
            self.recorder.on_stage(renumbered, autonomous=True)
        else:
            self.recorder.on_stage(renumbered)
        self.last_t = renumbered.t


class _HudSink:
    """The app's display as a non-critical sink of the loop (after each
    stage), and :meth:`show` for the app's own updates (a key press): a
    display that raises is dropped, said once, and the robot goes on."""

    name = "the display"

    def __init__(self, app: TeleopApp):
        self.app = app

    def on_stage(self, stage: Stage) -> None:
        if self.app.display is not None:
            # The stage it was given, not the app's last: whatever the order
            # the two were subscribed in, the HUD shows this stage.
            self.app.display.show(self.app.snapshot(stage))

    def show(self, force: bool = False) -> None:
        if self.app.display is None or self.app.loop.fanout.is_dropped(self):
            return
        try:
            self.app.display.show(self.app.snapshot(), force=force)
        except StreamError:
            raise
        except Exception as error:
            self.app.loop.fanout.drop(self, error)

    def close(self) -> None:
        pass


class _LearnAnnotator:
    """The live learner as the loop's annotator: each stage is recognized,
    then learned unless PSL drove it (``app._stage_autonomous``, set when
    the stage's action was chosen); the stage goes on with the live lambdas."""

    def __init__(self, app: TeleopApp):
        self.app = app

    def annotate(self, stage: Stage) -> Stage:
        app = self.app
        learner = app.learner
        assert learner is not None  # subscribed only with a learner (TeleopApp.__init__)
        if app._new_demonstration:
            app._new_demonstration = False
            learner.new_demonstration()
        learner.stage(stage, autonomous=app._stage_autonomous)
        return replace(stage, lambdas=dict(learner.lambdas())) if learner.skills else stage

    def close(self) -> None:
        pass


def _discretizer(
    keymap: KeyMap, recognizer: Recognizer | None, learner: LiveLearner | None = None
) -> Discretizer:
    """The key map's actions, with the model's proximity thresholds when a
    recognizer built from a model (or a live learner) says which (so the
    HUD's levels and the recordings discretize as the model does). A key map
    that can command an action the model cannot name is refused before
    anything moves."""
    actions = keymap.action_set()
    model = getattr(getattr(recognizer, "model", None), "discretizer", None)
    if learner is not None:
        model = learner.discretizer
    if not isinstance(model, Discretizer):
        return Discretizer(actions=actions)
    unknown = [list(pair) for pair in actions if pair not in model.actions]
    if unknown:
        raise ModelError(
            f"the model was trained on other actions than this key map commands: "
            f"{unknown} are not in its action set "
            f"{[list(p) for p in model.actions]}; use the key map it was trained "
            f"with."
        )
    return Discretizer(model.thresholds, actions)


class TeleopApp:
    """Keyboard teleoperation of ``robot`` (a :class:`khepera.robot.Khepera`).

    Args:
        robot: the driver, open.
        keys: a :class:`teleop.keys.KeySource`.
        keymap: the key map (default: :meth:`KeyMap.default`).
        rate_hz: stages per second.
        record_dir: where ``r`` saves recordings (None: recording is off).
        skill: the skill of the recording files (None: a full-task run);
            ``s`` changes it in the app.
        skills: the skills ``1``..``9`` toggle marks for.
        recognizer: a :class:`Recognizer` whose lambdas the HUD shows.
        model_note: a line for the HUD where the lambdas would be.
        deadman: seconds without a key after which the robot stops.
        display: where HUD snapshots go after each stage (None: nowhere).
        snapshot_type: what a snapshot is built with (called with the
            fields of :meth:`snapshot` as keywords): the application passes
            its HUD's ``khepera.app.hud.HudSnapshot``; by default a
            ``SimpleNamespace`` of the same fields.
        stall_limit: the watchdog's seconds; "auto" (default): 5 periods, at
            least two driver timeouts; None: no watchdog.
        readings: optional readings besides ``N`` (``"OHE"``).
        metadata: extra header metadata for the recordings.
        learner: a :class:`khepera.app.live.LiveLearner`: learn live, ``p``
            hands over to PSL, ``w`` saves to ``model_path``; with
            ``record_dir`` the recording runs from the first stage to the
            end (``r`` starts the next file: a new demonstration).
        autopilot_factory: with a learner, makes the :class:`Autopilot` that
            ``p`` hands over to, called with the learner (the application
            passes ``khepera.app.live.Autopilot``).
        model_path: where the learner's model is written.
    """

    #: How the loop names the app (a critical sink: it writes the recording).
    name = "the teleop app"

    def __init__(
        self,
        robot: Khepera,
        keys: KeySource,
        keymap: KeyMap | None = None,
        *,
        rate_hz: float = 10.0,
        record_dir: str | Path | None = None,
        skill: str | None = None,
        skills: Sequence[str] = (),
        recognizer: Recognizer | None = None,
        model_note: str | None = None,
        deadman: float | None = None,
        display: Display | None = None,
        stall_limit: float | Literal["auto"] | None = "auto",
        readings: Sequence[str] = (),
        metadata: dict | None = None,
        learner: LiveLearner | None = None,
        autopilot_factory: Callable[[Any], Autopilot] | None = None,
        model_path: str | Path | None = None,
        snapshot_type: Callable[..., Any] = SimpleNamespace,
    ):
        self.robot = robot
        self.keys = keys
        self.keymap = keymap if keymap is not None else KeyMap.default()
        skills = list(skills)
        if skill is not None and skill not in skills:
            skills.append(skill)
        self.control = KeyboardControl(
            self.keymap, skills, deadman=deadman, file_skill=skill, learning=learner is not None
        )
        self.discretizer = _discretizer(self.keymap, recognizer, learner)
        self.learner = learner
        self.model_path = Path(model_path) if model_path is not None else None
        self.autopilot: Autopilot | None = None
        if learner is not None:
            if autopilot_factory is None:
                raise TypeError(
                    "a live learner needs an autopilot_factory (the "
                    "application's khepera.app.live.Autopilot) for p to hand "
                    "the wheels over"
                )
            self.autopilot = autopilot_factory(learner)
        self.snapshot_type = snapshot_type
        #: Who drives the next stage: "teacher" (the keys) or "PSL".
        self.driver = "teacher"
        self._stage_autonomous = False
        self._new_demonstration = False
        self._session = datetime.now().astimezone().isoformat(timespec="milliseconds")
        self._parts = 0
        self.model_saves = 0
        self._save_pending = False
        self._commanded: tuple[int, int] | None = None
        self.record_dir = Path(record_dir) if record_dir is not None else None
        self.recognizer = recognizer
        self.model_note = model_note
        self.display = display
        self.metadata = dict(metadata or {})
        self.loop = self._sensor_motor_loop(robot, rate_hz, readings, recognizer, learner)
        # The HUD is a display: if it fails it is dropped and the robot goes on.
        self.hud_sink = _HudSink(self)
        self.loop.subscribe(self.hud_sink, critical=False)
        clock = self.loop.clock
        assert clock is not None  # the loop takes the robot's when given none
        self.clock = clock
        if stall_limit == "auto":
            stall_limit = max(STALL_PERIODS * self.loop.period, 2 * getattr(robot, "timeout", 0.5))
        self.watchdog = StallWatchdog(stall_limit, lambda: write_stop(robot.port, "stall"))
        self.result = TeleopResult()
        self.message = ""
        self.last_stage: Stage | None = None
        self.recording: _ActiveRecording | None = None
        self.versions: dict | None = None
        self._times: deque[float] = deque(maxlen=RATE_WINDOW)
        self._quit = False

    def _sensor_motor_loop(
        self,
        robot: Khepera,
        rate_hz: float,
        readings: Sequence[str],
        recognizer: Recognizer | None,
        learner: LiveLearner | None,
    ) -> SensorMotorLoop:
        """The loop the app is the controller and first sink of, its stages
        annotated by the recognizer and the live learner."""
        loop = SensorMotorLoop(
            robot, controller=self, rate_hz=rate_hz, readings=readings, subscribers=[self]
        )
        if recognizer is not None:
            # The stages the app and every other sink get carry its lambdas.
            loop.annotate(LambdaAnnotator(recognizer))
        if learner is not None:
            # Learned (and recognized) before any sink sees the stage, so the
            # stage the HUD and the CAN publisher get carries its lambdas.
            loop.annotate(_LearnAnnotator(self))
        return loop

    # -- the loop's controller ------------------------------------------------

    def next_action(self, last: Stage | None) -> tuple[int, int] | None:
        now = self.clock.now()
        for key in self.keys.poll(0.0):
            self._apply(self.control.press(key, now))
            if self._quit:
                return None
        timeout = self.control.tick(now)
        if timeout is not None:
            self.message = timeout.message
        if self.autopilot is None:
            return self.control.action
        # The controller follows the stream every stage, whoever drives, so
        # it knows the context at a hand-over.
        predicted = self.autopilot.step(last)
        self._stage_autonomous = False
        self._commanded = None
        if self._save_pending:
            self._stage_autonomous = self.driver == "PSL"
            self._commanded = (0, 0)
            return (0, 0)
        if self.driver != "PSL":
            return self.control.action
        deadman = self.control.deadman
        since = self.control.last_key_time
        if deadman is not None and since is not None and now - since >= deadman:
            self._take_back(f"dead-man: no key for {deadman:g} s, PSL stopped; you drive")
            return self.control.action
        if self.autopilot.stopped_why:
            self.message = self.autopilot.stopped_why
        self._stage_autonomous = True
        self._commanded = predicted
        return predicted

    def _hand_over(self) -> None:
        self.control.stop()
        self.driver = "PSL"
        if self.autopilot is not None:
            self.autopilot.take_over()  # built over what has been taught so far
        self.message = "PSL drives with what it has learned so far; a movement key takes back"

    def _take_back(self, message: str) -> None:
        self.driver = "teacher"
        self._commanded = None
        self.message = message

    def marks(self) -> frozenset[str]:
        return frozenset(self.control.marks)

    # -- the loop's subscriber --------------------------------------------------

    def on_stage(self, stage: Stage) -> None:
        self.watchdog.feed()
        self.last_stage = stage
        self._times.append(stage.t)
        autonomous = self._stage_autonomous
        if self.recording is not None:
            self.recording.on_stage(stage, autonomous)
        if self._save_pending:
            # The stage that stopped the robot is learned and recorded: write.
            self._save_pending = False
            with self.watchdog.held():
                self.save_model()

    def close(self) -> None:
        """Called by the loop when it ends: finish the recording (the loop
        closes the recognizer, its annotator)."""
        self._stop_recording()

    # -- keys' requests ------------------------------------------------------------

    def _apply(self, effect: Effect) -> None:
        self.message = effect.message
        if effect.kind == "drive" and self.driver == "PSL":
            # Any movement key (stop included) takes the wheels back at once.
            self._take_back(f"{effect.message}: you drive again")
        if effect.kind == "quit":
            self._quit = True
            self.result.stop_reason = f"quit ({effect.key})"
        elif effect.kind == "handover":
            if self.driver == "PSL":
                self.control.stop()
                self._take_back("took back from PSL: stopped, you drive")
            else:
                self._hand_over()
        elif effect.kind == "save":
            # Written after this stage, with the motors stopped: on a big
            # library writing takes seconds, and the robot must not drive on
            # its last command meanwhile.
            self._save_pending = True
            self.control.stop()
            self.message = "stopping to write the model"
        elif effect.kind == "record" and self.learner is not None:
            # Learning: the recording never pauses (every learned stage is
            # in a file); r starts the next file, a new demonstration.
            self._stop_recording()
            self._new_demonstration = True
            if self.record_dir is not None:
                try:
                    self._start_recording()
                except RecordingError as error:
                    self.message = f"cannot record: {error}"
            else:
                self.message = "new demonstration (not recording: no --record DIR)"
        elif effect.kind == "record":
            if self.recording is not None:
                self._stop_recording()
            else:
                try:
                    self._start_recording()
                except RecordingError as error:
                    # Nothing was recorded yet: say why on the HUD and keep
                    # driving (a failure mid-recording ends the session).
                    self.message = f"cannot record: {error}"
        elif effect.kind in ("load", "unload"):
            self._teacher_hands(effect.kind)
        elif effect.kind == "mark" and self.recording is None and self.record_dir is not None:
            self.message += " (not recording: r starts)"
        self.hud_sink.show(force=True)

    def world(self) -> Any:
        """The simulated world (its teacher's hands and map), or None on a
        real robot."""
        simulator = getattr(self.robot.port, "simulator", None)
        return getattr(simulator, "world", None) if simulator is not None else None

    def _teacher_hands(self, what: str) -> None:
        world = self.world()
        if world is None:
            self.message = "the teacher's hands (L, U) exist only on the simulated robot (sim://)"
            return
        if what == "load":
            done = world.load_cylinder()
            self.message = (
                "teacher: cylinder loaded onto the robot"
                if done
                else "teacher: no cylinder within reach in front of the robot"
                if not world.carrying
                else "teacher: already carrying a cylinder"
            )
        else:
            done = world.unload_cylinder()
            self.message = (
                "teacher: cylinder placed to the robot's right"
                if done
                else "teacher: not carrying a cylinder"
                if not world.carrying
                else "teacher: no free place to the robot's right"
            )

    def _new_path(self) -> Path:
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        name = self.control.file_skill or "task"
        record_dir = self.record_dir
        assert record_dir is not None  # called only when recording is on
        for n in range(1, 1000):
            path = record_dir / f"{name}-{stamp}-{n:02d}{SUFFIX}"
            if not path.exists():
                return path
        raise RecordingError(
            f"cannot choose a new file name in {self.record_dir}: {name}-{stamp}-01..999 all exist."
        )

    def _start_recording(self) -> None:
        if self.record_dir is None:
            self.message = "not recording: start with --record DIR to record demonstrations"
            return
        skill = self.control.file_skill
        url = self.robot.url
        recorder = Recorder(
            self._new_path(),
            port=url,
            rate_hz=self.loop.rate_hz,
            discretizer=self.discretizer,
            baud=None if url.startswith("sim://") else self.robot.baudrate,
            robot=self.versions,
            skill=skill,
            metadata={
                "program": "khepera teleop",
                "skills": list(self.control.skills),
                "keymap": self.keymap.to_dict(),
                **self._learn_metadata(),
                **self.metadata,
            },
        )
        self.recording = _ActiveRecording(recorder, skill)
        self.message = f"recording to {recorder.path}"

    def _learn_metadata(self) -> dict:
        """Learning: the session and the file's place in it, so that
        ``khepera train --marks`` reads the files in the order they were made."""
        if self.learner is None:
            return {}
        self._parts += 1
        settings = self.learner.settings
        return {
            "learn": {
                "session": self._session,
                "part": self._parts,
                "nu_stages": settings.nu_stages,
            }
        }

    def save_model(self) -> Path | None:
        """Write the live model to ``model_path`` (the format ``khepera
        train`` writes); says on the HUD what happened. None when nothing
        was written (nothing taught yet, or no learner)."""
        if self.learner is None or self.model_path is None:
            return None
        try:
            model = self.learner.save(self.model_path)
        except (KheperaError, OSError) as error:
            self.message = f"model not written: {str(error).rstrip('.')}"
            return None
        self.model_saves += 1
        self.message = (
            f"saved the model {self.model_path} ({', '.join(model.skills)}; "
            f"{len(self.learner.library)} hypotheses)"
        )
        return self.model_path

    def _stop_recording(self) -> None:
        recording, self.recording = self.recording, None
        if recording is None:
            return
        recording.recorder.close()
        path = recording.recorder.path
        self.result.recordings.append(path)
        self.message = f"saved {path} ({recording.recorder.stages_written} stages)"

    # -- running ---------------------------------------------------------------

    def run(self, max_stages: int | None = None) -> TeleopResult:
        """Drive until a quit key (or ``max_stages``), then stop the motors.
        On an error the loop has stopped the motors; the error propagates."""
        # The robot's versions go into every recording's header.
        version = self.robot.version()
        self.versions = {"bios": version.bios, "protocol": version.protocol}
        if self.learner is not None and self.record_dir is not None and self.recording is None:
            try:
                self._start_recording()
            except RecordingError as error:
                self.message = f"cannot record: {error}"
        self.hud_sink.show(force=True)
        with self.watchdog:
            stats = self.loop.run(max_stages)
        self.result.stages = stats.stages
        if not self.result.stop_reason:
            self.result.stop_reason = stats.stop_reason
        self.control.stop()
        self.robot.stop()
        return self.result

    # -- the HUD's view ------------------------------------------------------------

    def rate_hz(self) -> float:
        """Stages per second over the last :data:`RATE_WINDOW` stages."""
        times = self._times
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def snapshot(self, stage: Stage | None = None) -> Any:
        """Everything the HUD shows, now (``stage``: the latest stage, by
        default the last one the app got)."""
        stage = stage if stage is not None else self.last_stage
        world = self.world()
        control = self.control
        recording = self.recording
        stats = self.robot.stats
        return self.snapshot_type(
            port=self.robot.url,
            k=stage.k if stage is not None else None,
            t=stage.t if stage is not None else 0.0,
            proximity=stage.proximity if stage is not None else None,
            levels=(
                tuple(self.discretizer.level(v) for v in stage.proximity)
                if stage is not None
                else None
            ),
            action=self._shown_action(),
            action_symbol=self.discretizer.action(self._shown_action()),
            drive_key=control.drive_key,
            speed_level=control.level,
            speed_levels=len(self.keymap.levels),
            rate_hz=self.rate_hz(),
            target_hz=self.loop.rate_hz,
            retries=stats.retries,
            timeouts=stats.timeouts,
            overruns=self.loop.stats.overruns,
            strict_note=getattr(self.robot, "strict_note", None),
            record_dir=str(self.record_dir) if self.record_dir is not None else None,
            recording=(
                RecordingState(
                    str(recording.recorder.path),
                    recording.recorder.stages_written,
                    recording.last_t,
                    recording.skill,
                )
                if recording is not None
                else None
            ),
            recordings_done=len(self.result.recordings),
            file_skill=control.file_skill,
            skills=control.skills,
            marks=frozenset(control.marks),
            lambdas=(
                dict(stage.lambdas)
                if stage is not None and stage.lambdas is not None
                else dict(self.recognizer.lambdas())
                if self.recognizer is not None
                else None
            ),
            model_note=self.model_note,
            world_map=world.text_map(MAP_COLS, MAP_ROWS) if world is not None else None,
            carrying=world.carrying if world is not None else None,
            deadman=control.deadman,
            message=self.message,
            help_lines=tuple(self.keymap.help_lines(control.level)) + self._learn_help(),
            driver=self.driver if self.learner is not None else None,
            driver_skill=(
                self.autopilot.skill()
                if self.autopilot is not None and self.driver == "PSL"
                else None
            ),
            learning=self._learning_line(),
        )

    def _shown_action(self) -> tuple[int, int]:
        """The action the robot was last sent while PSL drives (or writing
        stops it), else the person's latched action."""
        if self.learner is not None and self._commanded is not None:
            return self._commanded
        return self.control.action

    def _learn_help(self) -> tuple[str, ...]:
        if self.learner is None:
            return ()
        return tuple(f"{key}: {what}" for key, what in LEARN_KEYS.items())

    def _learning_line(self) -> str | None:
        return self.learner.describe() if self.learner is not None else None


__all__ = [
    "TeleopApp",
    "TeleopResult",
    "SignalGuard",
    "StallWatchdog",
    "LoopStalled",
    "Recognizer",
    "Display",
    "Autopilot",
    "RecordingState",
    "write_stop",
]
