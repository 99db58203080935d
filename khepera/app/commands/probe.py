"""``khepera probe``: find the robot's baud rate and read its versions."""

from __future__ import annotations

import argparse

from khepera.app.options import Subparsers, add_port_arguments, port_from_arguments
from khepera.robot import probe


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "probe",
        help="find the robot's baud rate (tries B at each rate, 38400 first)",
        description="Ask for the software versions (B) at each baud rate the robot's mode "
        "switch can select, 38400 first, and report the first that answers.",
    )
    add_port_arguments(parser, baud=False)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    url = port_from_arguments(args, "probe")
    baudrate, versions = probe(url)
    print(
        f"Khepera II on {url} at {baudrate} baud: BIOS {versions.bios}, "
        f"protocol {versions.protocol}"
    )
    return 0
