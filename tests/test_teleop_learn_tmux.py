"""``khepera teleop --learn`` end to end in a real terminal (tmux), as a
person uses it: mark a skill, drive, hand over to PSL, take back, quit; and
a session killed with SIGKILL rebuilt exactly from its recordings.

Waits are polls with a generous bound, never timing assertions. Skips only
where tmux is missing.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import replace

import pytest

from khepera.app.live import train_from_recordings
from khepera.app.recognition import RecognitionModel
from khepera.recording import open_recording
from test_teleop_tmux import TMUX, URL, WAIT_S, pane_factory  # noqa: F401 (the fixture)

pytestmark = pytest.mark.skipif(TMUX is None, reason="tmux is not installed (CI installs it)")


def wait_count(pane, pattern: str, at_least: int) -> int:
    """Poll the screen until ``pattern``'s first group reads >= at_least."""
    deadline = time.monotonic() + WAIT_S
    screen = ""
    while time.monotonic() < deadline:
        screen = pane.screen()
        found = re.search(pattern, screen)
        if found and int(found.group(1)) >= at_least:
            return int(found.group(1))
        time.sleep(0.1)
    raise AssertionError(
        f"{pattern!r} never reached {at_least}; the screen:\n{screen}\nstderr:\n{pane.stderr()}"
    )


def test_teach_hand_over_take_back_and_quit_in_a_real_terminal(pane_factory, tmp_path):
    pane = pane_factory(
        "--port", URL, "--record", "rec", "--skills", "load,corridor", "--learn", "m.json"
    )
    pane.wait_for(
        "driving teacher  (p: hand over to PSL)",
        "p: hand over to PSL / take back",
        "w: write (save) the model now",
        "1:load[ ]",
    )
    pane.send("1")
    pane.wait_for("1:load[X]")
    pane.send("i")
    pane.wait_for("wheels +5,+5 (key i)")
    wait_count(pane, r"; load (\d+)", 15)
    pane.send("p")
    pane.wait_for("driving PSL, doing")
    wait_count(pane, r"by PSL (\d+)", 10)
    pane.send("j")
    pane.wait_for("driving teacher", "wheels -3,+3 (key j)")
    pane.send("C-c")
    assert pane.wait_file("rc") == "0"
    wire = pane.wire()
    assert "D,5,5" in wire and "D,-3,3" in wire and wire[-1] == "D,0,0"
    assert "wrote the model m.json" in pane.stderr()
    (path,) = (tmp_path / "rec").glob("*.jsonl")
    recording = open_recording(path)
    autonomous = sorted(recording.autonomous)
    assert len(autonomous) >= 10
    assert autonomous == list(range(autonomous[0], autonomous[-1] + 1))  # one hand-over
    assert all(i not in recording.autonomous for i in range(autonomous[0]))
    model = RecognitionModel.load(tmp_path / "m.json")
    assert model.to_dict() == train_from_recordings([recording]).to_dict()
    # The model loads where trained models load: recognize runs with it.
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "khepera",
            "recognize",
            str(tmp_path / "m.json"),
            "--no-hud",
            "--stages",
            "30",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr


def test_a_session_killed_with_sigkill_is_rebuilt_from_its_recordings(pane_factory, tmp_path):
    pane = pane_factory(
        "--port", URL, "--record", "rec", "--skills", "load,corridor", "--learn", "m.json"
    )
    pane.wait_for("driving teacher")
    pane.send("2")
    pane.send("o")
    wait_count(pane, r"; corridor (\d+)", 10)
    pane.send("p")
    wait_count(pane, r"by PSL (\d+)", 5)
    pane.send("i")
    pane.send("1")
    wait_count(pane, r"load (\d+)", 5)
    pane.send("w")
    pane.wait_for("saved the model m.json")
    saved = RecognitionModel.load(tmp_path / "m.json")
    os.kill(pane.teleop_pid(), signal.SIGKILL)
    assert pane.wait_file("rc") == str(128 + signal.SIGKILL)
    (path,) = (tmp_path / "rec").glob("*.jsonl")
    recording = open_recording(path)
    # The model saved before the kill is the recording's first n stages trained.
    n = saved.training["taught_stages"] + saved.training["autonomous_stages"]
    assert len(recording.stages) >= n and recording.autonomous
    head = replace(
        recording,
        stages=recording.stages[:n],
        autonomous=frozenset(i for i in recording.autonomous if i < n),
    )
    assert train_from_recordings([head]).to_dict() == saved.to_dict()
    # And the whole killed session rebuilds with the same command a person runs.
    done = subprocess.run(
        [sys.executable, "-m", "khepera", "train", "--marks", "rec", "-o", "rebuilt.json"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    rebuilt = RecognitionModel.load(tmp_path / "rebuilt.json")
    assert rebuilt.training["taught_stages"] + rebuilt.training["autonomous_stages"] == len(
        recording.stages
    )
    assert rebuilt.to_dict() == train_from_recordings([recording]).to_dict()


def test_sigterm_writes_the_model_after_stopping_the_motors(pane_factory, tmp_path):
    pane = pane_factory("--port", URL, "--skills", "load", "--learn", "m.json.gz")
    pane.wait_for("driving teacher")
    pane.send("1")
    pane.send("i")
    wait_count(pane, r"; load (\d+)", 10)
    os.kill(pane.teleop_pid(), signal.SIGTERM)
    assert pane.wait_file("rc") == str(128 + signal.SIGTERM)
    assert pane.wire()[-1] == "D,0,0"
    model = RecognitionModel.load(tmp_path / "m.json.gz")
    assert model.skills == ("load",) and model.training["taught_stages"] >= 10
