"""The live head-up display of the commands that drive or watch a robot
live: ``khepera teleop``, ``recognize``, ``can`` and ``demo``.

:func:`render` is a pure function of a :class:`HudSnapshot` (what the
teleop app, :class:`teleop.app.TeleopApp`, or the live view,
:class:`khepera.app.liveview.LiveView`, knows after a stage) to a rich
renderable; :func:`render_text` gives it as
plain text, so the layout is tested without a terminal. :class:`LiveHud`
is the thin shell that shows it with ``rich.live.Live`` on the terminal's
alternate screen.

Everything is ASCII (bars of ``=``), so the HUD reads the same on any
terminal and in ``tmux capture-pane``.
"""

from __future__ import annotations

import io
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import Protocol

from rich import box
from rich.console import Console, Group, RenderableType
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from khepera.protocol import SENSOR_MAX

LEVEL_NAMES = ("far", "medium", "close")
LEVEL_STYLES = ("green", "yellow", "bold red")
BAR_WIDTH = 24
LAMBDA_BAR_WIDTH = 30
#: Columns of the left half (sensors, status); the map and key help go right.
LEFT_WIDTH = 72
#: The sensors of a Khepera II, by position on the body.
SENSOR_PLACES = ("left", "left 45", "front L", "front R", "right 45", "right", "back R", "back L")


class ShownRecording(Protocol):
    """A recording in progress, as the HUD shows it
    (:class:`teleop.app.RecordingState`): ``path``, ``stages`` written,
    ``duration`` (seconds of stage time since it started), ``skill`` of the
    file."""

    @property
    def path(self) -> str: ...

    @property
    def stages(self) -> int: ...

    @property
    def duration(self) -> float: ...

    @property
    def skill(self) -> str | None: ...


@dataclass(frozen=True)
class HudSnapshot:
    """What the HUD shows, after one stage (or before the first: ``k`` None).

    Units: proximity raw 0..1023; ``action`` (left, right) pulses per 10 ms;
    ``t`` and ``deadman`` seconds; ``rate_hz`` stages per second measured,
    ``target_hz`` the rate asked for.
    """

    port: str
    k: int | None = None
    app: str = "teleop"
    t: float = 0.0
    proximity: tuple[int, ...] | None = None
    levels: tuple[int, ...] | None = None
    action: tuple[int, int] = (0, 0)
    action_symbol: str = "u:0,0"
    drive_key: str | None = None
    speed_level: int = 0
    speed_levels: int = 1
    rate_hz: float = 0.0
    target_hz: float = 10.0
    retries: int = 0
    timeouts: int = 0
    overruns: int = 0
    #: The driver's word on strict reading (``Khepera.strict_note``), shown
    #: when it is off: readings may then be wrong unnoticed.
    strict_note: str | None = None
    record_dir: str | None = None
    recording: ShownRecording | None = None
    recordings_done: int = 0
    file_skill: str | None = None
    skills: tuple[str, ...] = ()
    marks: frozenset[str] = frozenset()
    lambdas: Mapping[str, float] | None = None
    model_note: str | None = None
    world_map: str | None = None
    carrying: bool | None = None
    deadman: float | None = None
    message: str = ""
    help_lines: tuple[str, ...] = field(default_factory=tuple)
    #: Live learning (``teleop --learn``): who drives (``"teacher"`` or
    #: ``"PSL"``; None without learning), the skill PSL thinks it is doing,
    #: and one line on what has been learned.
    driver: str | None = None
    driver_skill: str | None = None
    learning: str | None = None


def bar(fraction: float, width: int) -> str:
    """``[=====     ]``: ``fraction`` in 0..1 (clamped) of ``width`` cells."""
    fraction = min(1.0, max(0.0, fraction))
    filled = round(fraction * width)
    return "[" + "=" * filled + " " * (width - filled) + "]"


def _sensors(snapshot: HudSnapshot) -> RenderableType:
    table = Table(
        title="IR proximity",
        title_justify="left",
        box=None,
        pad_edge=False,
        show_header=True,
        header_style="bold",
    )
    table.add_column("#", justify="right")
    table.add_column("where")
    table.add_column("value", justify="right")
    table.add_column("0" + " " * (BAR_WIDTH - 2) + "1023", no_wrap=True)
    table.add_column("level")
    proximity = snapshot.proximity
    for i, place in enumerate(SENSOR_PLACES):
        if proximity is None:
            table.add_row(str(i), place, "-", bar(0, BAR_WIDTH), "-")
            continue
        value = proximity[i]
        level = snapshot.levels[i] if snapshot.levels is not None else None
        level_text = (
            Text(LEVEL_NAMES[level], style=LEVEL_STYLES[level]) if level is not None else Text("-")
        )
        table.add_row(str(i), place, str(value), bar(value / SENSOR_MAX, BAR_WIDTH), level_text)
    return table


def _status(snapshot: HudSnapshot) -> RenderableType:
    lines = Text()
    left, right = snapshot.action
    key = f" (key {snapshot.drive_key})" if snapshot.drive_key else ""
    lines.append("action ", style="bold")
    lines.append(f"{snapshot.action_symbol}  wheels {left:+d},{right:+d}{key}\n")
    lines.append(f"speed level {snapshot.speed_level + 1}/{snapshot.speed_levels}")
    lines.append(
        f"   dead-man {snapshot.deadman:g} s\n"
        if snapshot.deadman
        else "   latching (no dead-man)\n"
    )
    stage = "-" if snapshot.k is None else str(snapshot.k)
    lines.append(
        f"stage {stage}  t {snapshot.t:.1f} s  rate {snapshot.rate_hz:.1f}/"
        f"{snapshot.target_hz:g} Hz\n"
    )
    lines.append(
        f"driver: retries {snapshot.retries}  timeouts {snapshot.timeouts}  "
        f"overruns {snapshot.overruns}\n"
    )
    if snapshot.strict_note and snapshot.strict_note.lower().startswith("strict reading off"):
        lines.append(f"{snapshot.strict_note}\n")
    lines.append(_recording_line(snapshot))
    lines.append("\n")
    if snapshot.driver is not None:
        lines.append("driving ", style="bold")
        if snapshot.driver == "PSL":
            lines.append(
                f"PSL, doing {snapshot.driver_skill or '(no skill yet)'}",
                style="bold white on blue",
            )
            lines.append("  (a movement key takes back)\n")
        else:
            lines.append(f"{snapshot.driver}  (p: hand over to PSL)\n")
    if snapshot.learning is not None:
        lines.append("learning ", style="bold")
        lines.append(snapshot.learning + "\n")
    lines.append("marks ", style="bold")
    if snapshot.skills:
        for index, skill in enumerate(snapshot.skills):
            on = skill in snapshot.marks
            lines.append(
                f"{index + 1}:{skill}[{'X' if on else ' '}] ", style="reverse" if on else ""
            )
    else:
        lines.append("(no skills: give --skills)")
    extra = sorted(snapshot.marks - set(snapshot.skills))
    if extra:
        lines.append(" " + ", ".join(extra))
    if snapshot.carrying is not None:
        lines.append(f"\ncylinder {'on the robot' if snapshot.carrying else 'not carried'}")
    return lines


def _recording_line(snapshot: HudSnapshot) -> Text:
    text = Text()
    recording = snapshot.recording
    if recording is not None:
        text.append("REC ", style="bold white on red")
        text.append(
            f"{recording.path}  {recording.stages} stages  {recording.duration:.1f} s"
            f"  skill {recording.skill or '(full task)'}"
        )
    elif snapshot.record_dir is not None:
        text.append("not recording", style="dim")
        text.append(
            f" (r: record to {snapshot.record_dir}, skill "
            f"{snapshot.file_skill or '(full task)'}; {snapshot.recordings_done} saved)"
        )
    else:
        text.append("not recording (no --record DIR)", style="dim")
    return text


def _lambdas(snapshot: HudSnapshot) -> RenderableType | None:
    if snapshot.lambdas is None:
        return Text(snapshot.model_note) if snapshot.model_note else None
    table = Table(
        title="lambda (recognizer)",
        title_justify="left",
        box=None,
        pad_edge=False,
        show_header=False,
    )
    table.add_column("skill")
    table.add_column("bar", no_wrap=True)
    table.add_column("value", justify="right")
    for skill, value in snapshot.lambdas.items():
        table.add_row(skill, bar(value, LAMBDA_BAR_WIDTH), f"{value:.2f}")
    return table


def render(snapshot: HudSnapshot) -> RenderableType:
    """The whole HUD for ``snapshot`` (pure: no I/O, no clock)."""
    top = Table.grid(padding=(0, 2))
    # A fixed left column: the sensor table never squeezes (the HUD is
    # laid out for 120 x 40; the right column takes what is left).
    top.add_column(width=LEFT_WIDTH)
    top.add_column()
    left_parts: list[RenderableType] = [_sensors(snapshot), Text(""), _status(snapshot)]
    lambdas = _lambdas(snapshot)
    if lambdas is not None:
        left_parts += [Text(""), lambdas]
    right_parts: list[RenderableType] = []
    if snapshot.world_map is not None:
        right_parts.append(
            Panel(
                Text(snapshot.world_map, no_wrap=True),
                title="world (sim)",
                box=box.ASCII,
                expand=False,
            )
        )
    if snapshot.help_lines:
        right_parts.append(Text("\n".join(snapshot.help_lines), style="dim"))
    top.add_row(Group(*left_parts), Group(*right_parts))
    title = Text(f"khepera {snapshot.app}  {snapshot.port}", style="bold")
    message = Text(snapshot.message or " ", style="bold cyan")
    return Group(title, top, message)


def render_text(snapshot: HudSnapshot, width: int = 120) -> str:
    """:func:`render` as plain text, ``width`` columns (tests, logs)."""
    buffer = io.StringIO()
    console = Console(
        file=buffer,
        width=width,
        color_system=None,
        force_terminal=False,
        legacy_windows=False,
        emoji=False,
        highlight=False,
    )
    console.print(render(snapshot))
    return buffer.getvalue()


class LiveHud:
    """Shows snapshots on the terminal (``rich.live.Live``, alternate screen).

    The size is the terminal's own, read at every redraw (so a resized
    window is followed), not the COLUMNS and LINES of the environment, which
    rich would prefer and which may be stale.

    ``show(snapshot)`` redraws at most every ``min_interval`` seconds of
    wall time (a redraw costs more than a stage at high rates) unless
    ``force``. A context manager: the screen and cursor come back on exit.
    """

    def __init__(
        self, console: Console | None = None, min_interval: float = 0.1, screen: bool = True
    ):
        self.console = console if console is not None else Console(highlight=False, emoji=False)
        self.min_interval = min_interval
        self._live = Live(
            console=self.console,
            auto_refresh=False,
            screen=screen,
            transient=not screen,
            redirect_stdout=False,
            redirect_stderr=False,
        )
        self._last = -float("inf")
        self.redraws = 0

    def __enter__(self) -> LiveHud:
        self._live.__enter__()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self._live.__exit__(exc_type, exc, traceback)

    def _fit_terminal(self) -> None:
        try:
            fd = self.console.file.fileno()
            size = os.get_terminal_size(fd)
        except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
            return  # not a terminal (a file, a test's buffer): rich's own size stands
        self.console.size = (size.columns, size.lines)

    def show(self, snapshot: HudSnapshot, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self.min_interval:
            return
        self._last = now
        self._fit_terminal()
        self._live.update(render(snapshot), refresh=True)
        self.redraws += 1
