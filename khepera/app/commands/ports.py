"""``khepera ports``: the serial ports on this machine, one line each."""

from __future__ import annotations

import argparse

from khepera import DEFAULT_PORT
from khepera.app.options import Subparsers
from khepera.ports import available_ports


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "ports",
        help="list the serial ports on this machine",
        description="List the serial ports on this machine, one a line, then the simulated "
        "robot. Any of them goes to --port.",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    ports = available_ports()
    width = max([len(device) for device, _ in ports] + [len(DEFAULT_PORT)])
    if not ports:
        print("no serial ports found on this machine")
    for device, description in ports:
        print(f"{device:<{width}}  {description if description != 'n/a' else ''}".rstrip())
    print(f"{DEFAULT_PORT:<{width}}  the simulated Khepera II (built in)")
    return 0
