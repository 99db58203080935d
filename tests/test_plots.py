"""The figures of ``khepera evaluate --plot``: drawn on their own canvas,
leaving the process's matplotlib backend and pyplot alone."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parent.parent

PROGRAM = """
import sys, types
import numpy as np
import matplotlib
matplotlib.use("svg")  # a program that chose its own backend
from pathlib import Path
from khepera.stage import Stage
from khepera.app.plots import plot_figures

stages = [Stage(k=k, t=k / 10, action=(0, 0), proximity=(0,) * 8,
                marks=frozenset({"a"} if k < 5 else {"b"})) for k in range(10)]
paths = plot_figures(types.SimpleNamespace(skills=("a", "b")),
                     types.SimpleNamespace(stages=stages),
                     {"pslh": np.full((10, 2), 0.5)}, Path(sys.argv[1]))
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules,
      sorted(p.name for p in paths), min(p.stat().st_size for p in paths) > 1000)
"""


def test_plots_leave_the_backend_alone_and_write_every_figure(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run(
        [sys.executable, "-c", PROGRAM, str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split(" ", 2)[:2] == ["svg", "False"]
    assert "['figure3-template.png', 'figure4-a.png', 'figure5-b.png'] True" in done.stdout
