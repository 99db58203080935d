"""``khepera inspect FILE``: what a recording holds, in a few lines."""

from __future__ import annotations

import argparse
import json
import sys

from khepera.app.options import Subparsers


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "inspect",
        help="summarize a recording",
        description=(
            "Check a demonstration recording and summarize it: header, stage count and "
            "rate, dropped stages, marks per skill, actions used, and whether the file "
            "was cut off. A corrupt file is reported with its line."
        ),
    )
    parser.add_argument("file", metavar="FILE", help="the recording (.jsonl)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(func=run)


def _format(summary: dict) -> str:
    header = summary["header"]
    rate = summary["measured_rate_hz"]
    medium_mm, close_mm = summary["threshold_distances_mm"]
    lines = [
        f"{summary['file']}: {summary['stages']} stages over {summary['duration_s']:.2f} s"
        + (f" ({rate:.2f} Hz measured, {header['rate_hz']:g} Hz set)" if rate else ""),
        f"  skill: {header['skill'] or '(none: several or a full task)'}; "
        f"port {header['port']}, baud {header['baud'] or 'unknown'}, started {header['start']}",
    ]
    if header["robot"]:
        lines.append("  robot: " + ", ".join(f"{k} {v}" for k, v in header["robot"].items()))
    if summary["stages"]:
        lines.append(
            f"  stages k={summary['first_k']}..{summary['last_k']}, "
            f"{summary['missing_stages']} missing"
        )
    marks = ", ".join(f"{name} {count}" for name, count in summary["marks"].items())
    lines.append(
        f"  marks: {marks or 'none'}; unmarked {summary['unmarked_stages']}, "
        f"overlapping {summary['overlapping_stages']}"
    )
    lines.append(
        "  actions: "
        + (", ".join(f"{symbol} {count}" for symbol, count in summary["actions"].items()) or "none")
    )
    lines.append(
        f"  observations: {summary['distinct_observations']} distinct "
        f"(medium < {medium_mm:g} mm, close < {close_mm:g} mm)"
    )
    if header["metadata"]:
        lines.append(f"  metadata: {json.dumps(header['metadata'])}")
    lines.append(
        "  CUT OFF: " + " ".join(summary["warnings"]) if summary["truncated"] else "  complete"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from khepera.recording import open_recording, summarize

    summary = summarize(open_recording(args.file))
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(_format(summary))
    return 0
