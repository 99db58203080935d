"""``khepera can log|replay|monitor``: the CAN bus from the command line, and
``recognize_from_can``, the other node of ``khepera recognize MODEL
--from-can INTERFACE:CHANNEL``. docs/canbus.md has the frame layout.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import TYPE_CHECKING

from khepera import canbus
from khepera.app import options
from khepera.app.commands._args import positive
from khepera.errors import ConfigError

if TYPE_CHECKING:
    from khepera.app.options import Subparsers
    from khepera.app.recognition import LiveRecognition


def _skills(text: str) -> tuple[str, ...]:
    names = tuple(name.strip() for name in text.split(","))
    if not all(names):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of skill names (an empty name is in it)"
        )
    return names


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "can",
        help="log, replay and watch stages on a CAN bus (python-can)",
        description="The CAN bus bridge: 'khepera recognize --can' and 'drive --can' "
        "publish stages and lambdas; these commands log a bus to a python-can "
        ".blf/.asc file, replay a log onto a bus, and show the stages rebuilt "
        "from a bus or a log. INTERFACE:CHANNEL is any python-can interface, "
        "e.g. virtual:demo or socketcan:can0.",
    )
    commands = parser.add_subparsers(dest="can_command", metavar="ACTION", required=True)

    log = commands.add_parser(
        "log",
        help="write every frame of a bus to a .blf or .asc log",
        description="Write every frame seen on the bus to a python-can "
        "log (.blf or .asc, by the file name) until Ctrl-C, "
        "--seconds or --frames.",
    )
    log.add_argument("bus", metavar="INTERFACE:CHANNEL")
    log.add_argument("file", metavar="FILE")
    log.add_argument("--seconds", type=positive, default=None, help="stop after S seconds")
    log.add_argument("--frames", type=int, default=None, help="stop after N frames")
    log.add_argument("--can-fd", action="store_true", help="open the bus for CAN FD")
    log.set_defaults(func=run_log)

    replay = commands.add_parser(
        "replay",
        help="send a .blf or .asc log onto a bus",
        description="Send every frame of a python-can log onto the "
        "bus, with the log's timing (or --fast).",
    )
    replay.add_argument("file", metavar="FILE")
    replay.add_argument("bus", metavar="INTERFACE:CHANNEL")
    replay.add_argument(
        "--fast", action="store_true", help="send back to back instead of at the log's pace"
    )
    replay.add_argument("--can-fd", action="store_true", help="open the bus for CAN FD")
    replay.set_defaults(func=run_replay)

    monitor = commands.add_parser(
        "monitor",
        help="show the stages rebuilt from a bus or a log",
        description="Rebuild stages from a bus or a .blf/.asc log and print one line per "
        "stage (counter, time, action, proximity, marks, the publisher's "
        "lambdas), then what was skipped and lost.",
    )
    monitor.add_argument("source", metavar="INTERFACE:CHANNEL|FILE")
    monitor.add_argument(
        "--skills",
        type=_skills,
        default=(),
        help="the skill names in bus order, as the publisher has them "
        "(e.g. the model's: load,corridor,unload)",
    )
    monitor.add_argument("--stages", type=int, default=None, help="stop after N stages")
    monitor.add_argument(
        "--can-idle",
        metavar="S",
        type=positive,
        default=None,
        help="on a bus: stop after S seconds without a stage",
    )
    monitor.add_argument(
        "--can-base",
        metavar="ID",
        type=options.can_base_id,
        default=canbus.DEFAULT_BASE,
        help=f"base identifier (default 0x{canbus.DEFAULT_BASE:X})",
    )
    monitor.add_argument("--can-fd", action="store_true", help="CAN FD layout")
    monitor.set_defaults(func=run_monitor)


def _stop_after(frames: int | None, seconds: float | None):
    if frames is not None and frames <= 0:
        raise ConfigError(f"--frames must be a positive number of frames, not {frames}.")
    deadline = time.monotonic() + seconds if seconds is not None else None
    return lambda count: (
        (frames is not None and count >= frames)
        or (deadline is not None and time.monotonic() >= deadline)
    )


def run_log(args: argparse.Namespace) -> int:
    can = canbus._import_can()
    path = canbus._check_log_path(args.file)
    done = _stop_after(args.frames, args.seconds)
    bus = canbus.open_bus(args.bus, fd=args.can_fd, option="the bus")
    count = 0
    interrupted = False
    try:
        writer = can.Logger(path)
        try:
            while not done(count):
                message = bus.recv(timeout=0.1)
                if message is not None:
                    writer.on_message_received(canbus.loggable(message, path))
                    count += 1
        except KeyboardInterrupt:
            interrupted = True
        finally:
            writer.stop()
    finally:
        bus.shutdown()
    print(f"khepera can log: wrote {count} frames from {args.bus} to {path}.", file=sys.stderr)
    return 130 if interrupted else 0


def run_replay(args: argparse.Namespace) -> int:
    can = canbus._import_can()
    path = canbus._check_log_path(args.file)
    reader = can.LogReader(path)
    bus = canbus.open_bus(args.bus, fd=args.can_fd, option="the bus")
    count = 0
    try:
        messages = reader if args.fast else can.MessageSync(reader, timestamps=True)
        for message in messages:
            if message.is_error_frame:
                continue  # a log may hold the bus's error frames; they are not ours to send
            try:
                bus.send(message)
            except can.CanError as error:
                raise canbus.CanBusError(
                    f"the bus {args.bus!r}: sending frame {count + 1} of {path} failed: {error}."
                ) from error
            count += 1
    finally:
        bus.shutdown()
        stop = getattr(reader, "stop", None)
        if callable(stop):
            stop()
    print(f"khepera can replay: sent {count} frames of {path} to {args.bus}.", file=sys.stderr)
    return 0


def _stage_line(received: canbus.ReceivedStage) -> str:
    stage = received.stage
    text = (
        f"k={stage.k} t={stage.t:.3f} action={stage.action[0]},{stage.action[1]} "
        f"proximity={','.join(str(v) for v in stage.proximity)} "
        f"marks={','.join(sorted(stage.marks)) or '-'}"
    )
    if received.lambdas is not None:
        cells = " ".join(f"{skill}={value:.3f}" for skill, value in received.lambdas.items())
        text += f" lambda {cells} winner={received.winner}"
    return text


def run_monitor(args: argparse.Namespace) -> int:
    args.from_can = args.source
    source = options.source_from_arguments(args, args.skills)
    interrupted = False
    try:
        for received in source:
            print(_stage_line(received), flush=True)
    except KeyboardInterrupt:
        interrupted = True
    print(f"khepera can monitor: {source.stats.summary()}", file=sys.stderr)
    return 130 if interrupted else 0


class BusOrigin:
    """What the live display shows as the "port" of stages from a bus: the
    bus's name, and no serial retries or timeouts (there is no serial line
    on this node)."""

    class _NoSerial:
        retries = 0
        timeouts = 0

    def __init__(self, name: str):
        self.url = name
        self.stats = self._NoSerial()


def recognize_from_can(args: argparse.Namespace, live: LiveRecognition) -> int:
    """``khepera recognize MODEL --from-can SOURCE``: the model's recognizers
    on stages rebuilt from a bus (or a log), with the same display, log and
    summary as a live run, and what the bus lost."""
    from khepera.app.liveview import LiveView, print_dropped, print_final_lambdas
    from khepera.stream import StageFanout, replay

    if getattr(args, "driver", None) not in (None, "teacher"):
        raise ConfigError(
            f"--from-can takes the stages from the bus: another node drives, so "
            f"--driver {args.driver} does not apply."
        )
    if getattr(args, "can", None):
        raise ConfigError("--from-can and --can together would echo the bus onto itself; use one.")
    if getattr(args, "port", None):
        raise ConfigError(
            f"--from-can takes the stages from the bus, so --port {args.port} "
            f"has no robot to drive; use one of them."
        )
    source = options.source_from_arguments(args, live.model.skills)
    view = LiveView(
        BusOrigin(source.name),
        live,
        log_path=args.log,
        driver_name=f"another node ({source.name})",
        app_name=getattr(args, "command", None) or "recognize",
    )
    hud = not args.no_hud and sys.stdout.isatty()
    interrupted = False
    fanout = StageFanout()
    view.attach(fanout)
    try:
        if not hud:
            stages = replay(source.stages(), fanout)
        else:
            from khepera.app.hud import LiveHud

            with LiveHud() as display:
                view.display = display
                stages = replay(source.stages(), fanout)
    except KeyboardInterrupt:
        interrupted = True
        stages = source.stats.stages
    print_final_lambdas(f"{stages} stages from {source.name}", view, "the publisher's marks")
    print_dropped(getattr(args, "command", None) or "recognize", fanout.dropped)
    print(f"CAN: {source.stats.summary()}")
    if source.stats.gaps:
        print(
            f"khepera recognize: the bus lost {source.stats.lost} stages in "
            f"{source.stats.gaps} gaps; lambda skipped them.",
            file=sys.stderr,
        )
    if args.log:
        print(f"wrote {args.log}")
    return 130 if interrupted else 0
