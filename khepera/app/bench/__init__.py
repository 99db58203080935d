"""Benchmarks, run by hand through ``khepera bench NAME`` and never timed in CI.

Every module here that defines ``register(subparsers)`` adds one benchmark
under ``khepera bench``. Figures are quoted as ratios measured side by side in
one run: these machines are shared and noisy.
"""

from __future__ import annotations

import datetime
import os
import subprocess
from pathlib import Path


def source_commit() -> str:
    """The commit of the checkout this package runs from (``git describe
    --always --dirty``), or ``"unknown"`` outside a git checkout."""
    try:
        done = subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    described = done.stdout.strip()
    return described if done.returncode == 0 and described else "unknown"


def run_metadata(command: str) -> dict:
    """The ``meta`` block of a benchmark's JSON: the command that made it, the
    commit, the UTC date (ISO 8601, seconds) and the machine's one-minute load
    average when the run ended (None where the system has none), since timings
    on a shared machine depend on it."""
    now = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0)
    try:
        load: float | None = round(os.getloadavg()[0], 1)
    except (AttributeError, OSError):
        load = None
    return {
        "command": command,
        "commit": source_commit(),
        "date": now.isoformat(),
        "load_average": load,
    }
