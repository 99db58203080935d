"""``khepera bench loop``: the sensor-motor loop's stage rate against the
line's bound, on the real-time simulated robot.

One stage sends ``D,l,r`` and ``N`` back to back and reads their replies; at
8N2 each byte is 11 bit times. The line is full duplex, so the ``d`` reply
overlaps the sending of ``N``; the robot answers a command only after it has
arrived, and the next stage starts when the last reply is in. The bound is
that critical path in bytes (``critical_bytes``: the ``D`` command, then the
later of the rest of the commands and the ``d`` reply, then the ``n``
reply), with zero firmware latency. The loop runs unpaced (stages back to
back) in real time and its rate is reported as a fraction of the bound.
"""

from __future__ import annotations

import argparse
import json
import time

from khepera import protocol as p
from khepera.app.options import Subparsers
from khepera.robot import Khepera
from khepera.stream import ConstantController, SensorMotorLoop

BAUDS = (9600, 38400, 115200)


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "loop",
        help="stage rate of the sensor-motor loop against the line's bound",
        description=__doc__.split("\n\n")[1].replace("\n", " "),
    )
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument(
        "--seconds", type=float, default=3.0, help="wall seconds per baud rate (default 3)"
    )
    parser.add_argument(
        "--latency",
        type=float,
        default=0.0,
        help="simulated firmware latency per command, s (default 0)",
    )
    parser.set_defaults(func=run)


def critical_path_bytes(commands: list[float], replies: list[float]) -> float:
    """Byte times from the first command byte to the last reply byte of a
    pipelined batch on a full-duplex line: command i is answered once it has
    arrived and the robot's transmitter is free."""
    sent = 0.0
    transmitter_free = 0.0
    for command, reply in zip(commands, replies):
        sent += command
        transmitter_free = max(sent, transmitter_free) + reply
    return transmitter_free


class _CountingPort:
    """Wraps a port and counts the bytes that cross it."""

    def __init__(self, port):
        object.__setattr__(self, "_port", port)
        object.__setattr__(self, "sent", 0)
        object.__setattr__(self, "received", 0)

    def write(self, data):
        object.__setattr__(self, "sent", self.sent + len(data))
        return self._port.write(data)

    def read(self, size=1):
        data = self._port.read(size)
        object.__setattr__(self, "received", self.received + len(data))
        return data

    def __getattr__(self, name):
        return getattr(self._port, name)

    def __setattr__(self, name, value):
        setattr(self._port, name, value)


def measure(baud: int, seconds: float, latency: float) -> dict:
    url = f"sim://?realtime=1&baud={baud}&latency={latency}"
    with Khepera(url, baudrate=baud) as robot:
        SensorMotorLoop(robot, ConstantController((0, 0)), pace=False).run(3)  # warm up
        widest_sent, widest_received = SensorMotorLoop(robot).stage_bytes()
        counter = _CountingPort(robot.port)
        robot.port = counter
        stages = max(5, int(seconds * baud / p.BITS_PER_BYTE / 40))
        loop = SensorMotorLoop(robot, ConstantController((0, 0)), pace=False)
        began = time.perf_counter()
        stats = loop.run(stages)
        wall = time.perf_counter() - began
        robot.port = counter._port
        retries = robot.stats.retries
    bytes_per_stage = (counter.sent + counter.received) / stats.stages
    d_command, n_command = len(p.build("D", 0, 0).encode()), len(p.build("N").encode())
    d_reply = len(b"d\r\n")
    n_reply = counter.received / stats.stages - d_reply
    critical = critical_path_bytes([d_command, n_command], [d_reply, n_reply])
    bound = baud / p.BITS_PER_BYTE / critical
    rate = stats.stages / wall
    return {
        "baud": baud,
        "stages": stats.stages,
        "wall_s": round(wall, 3),
        "bytes_per_stage": round(bytes_per_stage, 2),
        "critical_bytes": round(critical, 2),
        "bytes_per_stage_widest": widest_sent + widest_received,
        "stages_per_s": round(rate, 1),
        "bound_stages_per_s": round(bound, 1),
        "fraction_of_bound": round(rate / bound, 3),
        "retries": retries,
    }


def run(args: argparse.Namespace) -> int:
    results = [measure(baud, args.seconds, args.latency) for baud in BAUDS]
    if args.json:
        print(
            json.dumps(
                {
                    "benchmark": "loop",
                    "latency_s": args.latency,
                    "results": {str(r["baud"]): r for r in results},
                },
                indent=2,
            )
        )
    else:
        print(
            f"{'baud':>7} {'bytes/stage':>11} {'critical':>8} {'stages/s':>9} {'bound':>8} "
            f"{'fraction':>8}"
        )
        for r in results:
            print(
                f"{r['baud']:>7} {r['bytes_per_stage']:>11} {r['critical_bytes']:>8} "
                f"{r['stages_per_s']:>9} "
                f"{r['bound_stages_per_s']:>8} {r['fraction_of_bound']:>8}"
            )
    return 0
