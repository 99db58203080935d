"""``khepera bench NAME``: the benchmarks of :mod:`khepera.app.bench`, run by hand.

Every benchmark's ``--json`` output passes through :func:`with_meta`, which
adds a ``meta`` block (the command as typed, the commit, the date) so that
``khepera bench report`` can say which command, seeds and code made a table.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shlex
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from khepera.app.bench import run_metadata
from khepera.app.cli import _discover

if TYPE_CHECKING:
    from khepera.app.options import Subparsers


class _RecordingSubParsers(argparse._SubParsersAction):
    """The subparsers action that also keeps the words after ``bench`` as typed."""

    def __call__(self, parser, namespace, values, option_string=None):
        namespace.bench_argv = list(values)
        super().__call__(parser, namespace, values, option_string)


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "bench",
        help="run a benchmark (never timed in CI)",
        description="Benchmarks. Quote ratios measured side by side in one run.",
    )
    inner = parser.add_subparsers(dest="bench", metavar="NAME", action=_RecordingSubParsers)
    _discover("khepera.app.bench", inner)
    for sub in inner.choices.values():
        func = sub.get_default("func")
        if func is not None and any(a.dest == "json" for a in sub._actions):
            sub.set_defaults(func=with_meta(func))

    def usage(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    parser.set_defaults(func=usage)


def with_meta(func: Callable[[argparse.Namespace], Any]) -> Callable[[argparse.Namespace], Any]:
    """``func`` whose JSON on stdout (with ``--json``) gains a ``meta`` block.

    The benchmark's output is held until it returns, then parsed; output that
    is not one JSON object is passed through unchanged.
    """

    def run(args: argparse.Namespace) -> Any:
        if not getattr(args, "json", False):
            return func(args)
        held = io.StringIO()
        with contextlib.redirect_stdout(held):
            status = func(args)
        text = held.getvalue()
        try:
            result = json.loads(text)
        except ValueError:
            result = None
        if not isinstance(result, dict):
            sys.stdout.write(text)
            return status
        result.setdefault("benchmark", args.bench)
        words = getattr(args, "bench_argv", None) or [args.bench]
        result["meta"] = run_metadata("khepera bench " + shlex.join(words))
        print(json.dumps(result, indent=2))
        return status

    return run
