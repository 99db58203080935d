"""``khepera sensors``: the versions and one reading of every sensor."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

from khepera import protocol as p
from khepera.app.options import Subparsers, add_port_arguments, port_from_arguments
from khepera.robot import Khepera

if TYPE_CHECKING:
    from khepera.connection import Statistics

#: Where each IR sensor looks (docs/protocol.md, sensor poses).
SENSOR_PLACES = ("left", "f-left", "front", "front", "f-right", "right", "b-right", "b-left")
#: One batch, sent back to back: versions, then every sensor.
READINGS = [p.build("B"), p.build("N"), p.build("O"), p.build("E"), p.build("H"), p.build("K")] + [
    p.build("I", channel) for channel in range(p.ADC_CHANNELS)
]


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "sensors",
        help="read the versions and every sensor once",
        description="Read the software versions and one value of every sensor: IR "
        "proximity, ambient light, wheel speeds and position counters, the "
        "motion controller status and the A/D channels.",
    )
    add_port_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead")
    parser.set_defaults(func=run)


def read_all(robot: Khepera) -> dict[str, Any]:
    """Every reading, as plain JSON-able values (units in the key names'
    documentation: docs/protocol.md)."""
    # Typed by position, not by the union: READINGS' replies, in order.
    replies: list[Any] = robot.pipeline(READINGS)
    versions, proximity, ambient, speed, position, motion, *adc = replies
    return {
        "port": robot.url,
        "baudrate": robot.baudrate,
        "versions": asdict(versions),
        "proximity": list(proximity.values),
        "ambient": list(ambient.values),
        "speed": asdict(speed),
        "position": asdict(position),
        "motion": asdict(motion),
        "adc": [
            {"channel": c, "counts": a.value, "volts": round(a.volts, 4)} for c, a in enumerate(adc)
        ],
    }


def _wheel(motion: dict, side: str) -> str:
    mode = "position" if motion[f"mode_{side}"] == p.MODE_POSITION else "speed"
    target = "on target" if motion[f"on_target_{side}"] else "moving"
    return f"{side} {target}, {mode} mode, error {motion[f'error_{side}']}"


def format_readings(r: dict[str, Any], stats: Statistics) -> str:
    """The readings as a small aligned report for a terminal."""
    cell = 8
    row = "".join
    lines = [
        f"Khepera II on {r['port']} at {r['baudrate']} baud: BIOS {r['versions']['bios']}, "
        f"protocol {r['versions']['protocol']}",
        "",
        " " * 11 + row(f"{i:>{cell}}" for i in range(p.SENSOR_COUNT)),
        " " * 11 + row(f"{place:>{cell}}" for place in SENSOR_PLACES),
        "proximity  " + row(f"{v:>{cell}}" for v in r["proximity"]) + "   0..1023, higher = closer",
        "ambient    " + row(f"{v:>{cell}}" for v in r["ambient"]) + "   0..1023, lower = brighter",
        "",
        f"speed      left {r['speed']['left']}, right {r['speed']['right']} pulses/10 ms "
        f"(1 ~ 8 mm/s)",
        f"position   left {r['position']['left']}, right {r['position']['right']} pulses "
        f"(~12 per mm)",
        f"motion     {_wheel(r['motion'], 'left')}; {_wheel(r['motion'], 'right')}",
        "adc        "
        + "  ".join(f"{a['channel']}: {a['counts']} ({a['volts']:.3f} V)" for a in r["adc"]),
        "",
        f"link       {stats.commands} commands, {stats.retries} retries, "
        f"{stats.timeouts} timeouts, {stats.discarded_lines} lines discarded",
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    url = port_from_arguments(args, "sensors")
    with Khepera(url, baudrate=args.baud, strict=args.strict) as robot:
        readings = read_all(robot)
        stats = robot.stats
        if args.json:
            readings["link"] = asdict(stats)
            print(json.dumps(readings))
        else:
            print(format_readings(readings, stats))
    return 0
