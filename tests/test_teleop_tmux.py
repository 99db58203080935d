"""End to end in a real terminal: ``khepera teleop`` inside tmux, typed at with
``send-keys``, read with ``capture-pane``.

Checks that the HUD reacts to keys, that the motors stop (``D,0,0`` is the
last command sent, from the simulated robot's command log, ``sim://?log=FILE``), and that the terminal
settings (``stty -g`` inside the pane) are the same after quit and after a
kill by SIGTERM. Waits are polls with a generous bound, never timing
assertions. Skips only where tmux is missing, and outside CI (CI=true: fails).
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from khepera.recording import open_recording

TMUX = shutil.which("tmux")
#: In CI (CI=true, as .ci/run and every CI service set it) a missing tmux is a
#: failure, not a skip: CI installs it, and a green run must have run these.
IN_CI = os.environ.get("CI", "").lower() == "true"


@pytest.fixture(autouse=True)
def tmux_present():
    if TMUX is None:
        if IN_CI:
            pytest.fail(
                "tmux is not installed, and CI=true: CI must install it (.ci/run) so "
                "the terminal tests run."
            )
        pytest.skip("tmux is not installed (CI installs it)")


WAIT_S = 45.0
URL = "sim://?arena=ltu&seed=2&log=wire"


class Pane:
    """One tmux session on a private server, running a script."""

    def __init__(self, workdir: Path, teleop_args: list[str]):
        self.workdir = workdir
        self.server = f"khepera-teleop-test-{os.getpid()}-{workdir.name}"
        command = " ".join(
            shlex.quote(a) for a in [sys.executable, "-m", "khepera", "teleop", *teleop_args]
        )
        script = workdir / "run.sh"
        script.write_text(
            "cd " + shlex.quote(str(workdir)) + "\n"
            "stty -g > before\n"
            f"{command} 2> stderr\n"
            "echo $? > rc\n"
            "stty -g > after\n"
            "sleep 600\n"
        )
        self.tmux(
            "new-session",
            "-d",
            "-x",
            "120",
            "-y",
            "40",
            "-s",
            "teleop",
            f"sh {shlex.quote(str(script))}",
        )

    def tmux(self, *args: str) -> str:
        done = subprocess.run(
            [TMUX, "-L", self.server, *args], capture_output=True, text=True, timeout=30, check=True
        )
        return done.stdout

    def screen(self) -> str:
        return self.tmux("capture-pane", "-p", "-t", "teleop")

    def send(self, *keys: str) -> None:
        self.tmux("send-keys", "-t", "teleop", *keys)

    def wait_for(self, *texts: str) -> str:
        """The screen once every text is on it at the same time."""
        deadline = time.monotonic() + WAIT_S
        screen = ""
        while time.monotonic() < deadline:
            screen = self.screen()
            if all(text in screen for text in texts):
                return screen
            time.sleep(0.1)
        raise AssertionError(
            f"{texts!r} never appeared on the screen within {WAIT_S:g} s; "
            f"the screen:\n{screen}\nstderr:\n{self.stderr()}"
        )

    def wait_file(self, name: str) -> str:
        path = self.workdir / name
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            if path.exists() and path.read_text().endswith("\n"):
                return path.read_text().strip()
            time.sleep(0.1)
        raise AssertionError(
            f"{name} was not written within {WAIT_S:g} s; the screen:\n"
            f"{self.screen()}\nstderr:\n{self.stderr()}"
        )

    def stderr(self) -> str:
        path = self.workdir / "stderr"
        return path.read_text() if path.exists() else ""

    def teleop_pid(self) -> int:
        shell = int(self.tmux("list-panes", "-t", "teleop", "-F", "#{pane_pid}").split()[0])
        children = Path(f"/proc/{shell}/task/{shell}/children").read_text().split()
        assert len(children) == 1, f"expected one child of the pane's shell, got {children}"
        return int(children[0])

    def wire(self) -> list[str]:
        return (self.workdir / "wire").read_text().split()

    def close(self) -> None:
        subprocess.run([TMUX, "-L", self.server, "kill-server"], capture_output=True, timeout=30)


@pytest.fixture
def pane_factory(tmp_path):
    panes = []

    def start(*args: str) -> Pane:
        pane = Pane(tmp_path, list(args))
        panes.append(pane)
        return pane

    yield start
    for pane in panes:
        pane.close()


def test_drive_record_mark_and_quit_in_a_real_terminal(pane_factory, tmp_path):
    pane = pane_factory("--port", URL, "--record", "rec", "--skills", "load,corridor")
    pane.wait_for("action u:0,0", "IR proximity", "world (sim)", "1:load[ ]", "Ctrl-C: quit")
    pane.send("i")
    pane.wait_for("wheels +5,+5 (key i)")
    pane.send("r")
    pane.wait_for("REC rec/")
    pane.send("1")
    pane.wait_for("1:load[X]")
    pane.send("Left")  # an escape sequence, decoded
    pane.wait_for("wheels -3,+3 (key j)")
    pane.send("r")
    pane.wait_for("saved rec/")
    pane.send("C-c")
    assert pane.wait_file("rc") == "0"
    assert pane.wait_file("after") == pane.wait_file("before")
    wire = pane.wire()
    assert "D,5,5" in wire and "D,-3,3" in wire and wire[-1] == "D,0,0"
    assert "motors stopped" in pane.stderr()
    (path,) = (tmp_path / "rec").glob("*.jsonl")
    recording = open_recording(path)
    assert any("load" in stage.marks for stage in recording.stages)
    assert {stage.action for stage in recording.stages} >= {(5, 5), (-3, 3)}


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_signal_stops_the_motors_and_restores_the_terminal(pane_factory, signum):
    pane = pane_factory("--port", URL)
    pane.wait_for("action u:0,0")
    pane.send("o")
    pane.wait_for("wheels +5,+3 (key o)")
    os.kill(pane.teleop_pid(), signum)
    assert pane.wait_file("rc") == str(128 + signum)
    assert pane.wait_file("after") == pane.wait_file("before")
    wire = pane.wire()
    assert "D,5,3" in wire and wire[-1] == "D,0,0"
