"""Argument types shared by the subcommands, so a bad value reads the same
everywhere: argparse prints "argument --seed: '-1' is not an integer >= 0"
and exits 2."""

from __future__ import annotations

import argparse
import math


def seed(text: str) -> int:
    """A seed: a whole number >= 0."""
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer >= 0")
    return int(text)


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return value


def positive(text: str) -> float:
    """A finite number > 0."""
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def thresholds(text: str) -> str | tuple[int, int]:
    """``auto``, ``fixed`` (alias ``recorded``), or ``MEDIUM,CLOSE`` (raw
    proximity values)."""
    if text in ("recorded", "fixed", "auto"):
        return text
    parts = text.split(",")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not 'auto', 'fixed' or MEDIUM,CLOSE "
            "(two raw proximity values, e.g. 125,275)"
        )
    return (int(parts[0]), int(parts[1]))


def non_negative_int(text: str) -> int:
    """A whole number >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1."""
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return value


def add_without(parser: argparse.ArgumentParser) -> None:
    """``--without RULE[,RULE]``: controller rules switched off by name (read
    with :func:`khepera.app.control.parse_without`), as ``drive`` and
    ``bench control`` take it."""
    parser.add_argument(
        "--without",
        default=None,
        metavar="RULE[,RULE]",
        help="switch these controller rules off (docs/control.md names them)",
    )
