"""``khepera export FILE --mcap OUT``: a recording as MCAP, for log viewers."""

from __future__ import annotations

import argparse
import sys

from khepera.app.options import Subparsers


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "export",
        help="export a recording to MCAP (needs the mcap extra)",
        description=(
            "Write a demonstration recording as an MCAP file with JSON-schema channels "
            "/khepera/stage (every stage) and /khepera/marks (each change of the skill "
            "marks), timestamped from the stage time, so it opens in robotics log viewers. "
            "Needs: pip install 'khepera-psl[mcap]'."
        ),
    )
    parser.add_argument("file", metavar="FILE", help="the recording (.jsonl)")
    parser.add_argument("--mcap", metavar="OUT", required=True, help="the MCAP file to write")
    parser.add_argument("--force", action="store_true", help="replace OUT if it exists")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from khepera.export import export_mcap
    from khepera.recording import open_recording

    recording = open_recording(args.file)
    for warning in recording.warnings:
        print(f"khepera export: warning: {warning}", file=sys.stderr)
    summary = export_mcap(recording, args.mcap, overwrite=args.force)
    print(
        f"wrote {summary.stages} stages and {summary.mark_changes} mark changes to {summary.path}"
    )
    return 0
