"""A recording process killed with SIGKILL leaves a file with every stage it
reported as recorded, and nothing invented."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from khepera.recording import open_recording
from khepera.stage import Stage

# The child records stages at a steady pace and, after each on_stage returns,
# tells the parent the stage number on stdout. Stage contents are a function
# of k, so the parent knows exactly what each stage must read back as.
CHILD = textwrap.dedent("""
    import sys, time
    from khepera.recording import Recorder
    from khepera.stage import Stage

    def stage(k):
        return Stage(k=k, t=k * 0.01, action=[(5, 5), (0, 0), (-3, 3)][k % 3],
                     proximity=tuple((k * 7 + i * 31) % 1024 for i in range(8)),
                     ambient=tuple((k + i) % 1024 for i in range(8)),
                     position=(k * 12, -k * 12), speed=(k % 6, -(k % 6)),
                     marks=frozenset(["load", "corridor"][: k % 3]))

    with Recorder(sys.argv[1], port="sim://", rate_hz=100.0, skill="load") as recorder:
        k = 0
        while True:
            recorder.on_stage(stage(k))
            sys.stdout.write(f"{k}\\n")
            sys.stdout.flush()
            k += 1
            time.sleep(0.01)
""")


def expected_stage(k: int) -> Stage:
    namespace: dict = {}
    exec(CHILD.split("with Recorder")[0], namespace)
    return namespace["stage"](k)


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX SIGKILL")
def test_sigkill_mid_run_keeps_every_reported_stage_and_invents_none(tmp_path):
    path = tmp_path / "killed.jsonl"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    reported = -1
    try:
        # Well past the first fsync (one second of wall time at 100 stages/s).
        while reported < 150:
            line = child.stdout.readline()
            if not line:
                pytest.fail(f"the recording process died: {child.stderr.read().decode()}")
            reported = int(line)
        os.kill(child.pid, signal.SIGKILL)
        # stages reported after our last read are also recorded: count them.
        for line in child.stdout:
            reported = int(line)
    finally:
        child.kill()
        child.wait()
        child.stdout.close()
        child.stderr.close()
    assert child.returncode == -signal.SIGKILL

    recording = open_recording(path)
    ks = [stage.k for stage in recording.stages]
    # every stage reported as recorded is in the file; at most one more (written,
    # killed before it could be reported); each reads back exactly as written.
    assert ks[: reported + 1] == list(range(reported + 1))
    assert len(ks) <= reported + 2
    assert list(recording.stages) == [expected_stage(k) for k in ks]
    assert recording.header.skill == "load"
