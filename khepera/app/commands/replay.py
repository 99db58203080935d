"""``khepera replay FILE``: drive a robot with a recorded action sequence."""

from __future__ import annotations

import argparse
import sys

from khepera.app.options import Subparsers, add_port_arguments, port_from_arguments
from khepera.recording import Recorder, open_recording
from khepera.robot import Khepera, stop_motors_on_signals
from khepera.stage import StageSubscriber
from khepera.stream import ScriptedController, SensorMotorLoop


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "replay",
        help="drive the robot with the actions of a recording",
        description="Send the recorded action of every stage of FILE to the robot at the "
        "recording's stage rate, with the recorded skill marks, optionally "
        "recording the new run. The motors stop at the end, on Ctrl-C and on "
        "any error.",
    )
    parser.add_argument("file", metavar="FILE", help="a demonstration recording (.jsonl)")
    add_port_arguments(parser)
    parser.add_argument(
        "--record", metavar="OUT", default=None, help="record the replayed run to OUT (.jsonl)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    recording = open_recording(args.file)
    if recording.truncated:
        print(
            f"khepera replay: {args.file} was cut off; replaying its "
            f"{len(recording)} complete stages.",
            file=sys.stderr,
        )
    url = port_from_arguments(args, "replay")
    header = recording.header
    controller = ScriptedController(
        [s.action for s in recording.stages], [s.marks for s in recording.stages]
    )
    with Khepera(url, baudrate=args.baud, strict=args.strict) as robot:
        restore = stop_motors_on_signals(robot)
        try:
            subscribers: list[StageSubscriber] = []
            if args.record:
                subscribers.append(
                    Recorder(
                        args.record,
                        port=url,
                        rate_hz=header.rate_hz,
                        baud=args.baud,
                        discretizer=header.discretizer,
                        skill=header.skill,
                        metadata={"replay_of": str(args.file)},
                    )
                )
            loop = SensorMotorLoop(
                robot, controller, rate_hz=header.rate_hz, subscribers=subscribers
            )
            stats = loop.run()
        finally:
            restore()
    print(
        f"replayed {stats.stages} stages of {args.file} on {url} in {stats.elapsed:.1f} s "
        f"of robot time ({stats.overruns} overruns, {robot.stats.retries} retries)"
        + (f"; recorded to {args.record}" if args.record else "")
        + "."
    )
    return 0
