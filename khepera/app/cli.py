"""The ``khepera`` command line.

Subcommands live one per module in :mod:`khepera.app.commands`; each module that
defines ``register(subparsers)`` is discovered here, so adding a command never
means editing this file. A user's mistake (a :class:`KheperaError`, a missing
file, Ctrl-C) ends with one sentence on stderr and a non-zero exit, never a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from khepera import __version__
from khepera.errors import KheperaError

#: Exit status for a user's mistake or a failed robot (2 is argparse's usage).
EXIT_FAILURE = 1
EXIT_INTERRUPTED = 130


def _discover(package_name: str, subparsers) -> None:
    package = importlib.import_module(package_name)
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{package_name}.{info.name}")
        register = getattr(module, "register", None)
        if callable(register):
            register(subparsers)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="khepera",
        description=(
            "Drive a Khepera II (or the built-in simulated one), record "
            "demonstrations, learn them with Predictive Sequence Learning and "
            "recognize skills live. With no --port, commands use the "
            "simulated robot (sim://)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"khepera-psl {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    _discover("khepera.app.commands", subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        status = func(args)
    except KeyboardInterrupt:
        print("khepera: interrupted.", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KheperaError as error:
        print(f"khepera {args.command}: {error}", file=sys.stderr)
        return EXIT_FAILURE
    except (FileNotFoundError, IsADirectoryError, PermissionError) as error:
        name = error.filename if error.filename is not None else "file"
        print(f"khepera {args.command}: {name}: {error.strerror or error}.", file=sys.stderr)
        return EXIT_FAILURE
    except BrokenPipeError:
        return EXIT_FAILURE
    return 0 if status is None else int(status)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
