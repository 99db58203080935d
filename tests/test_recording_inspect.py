"""``khepera inspect``: the summary of a recording."""

from __future__ import annotations

import argparse
import json

import pytest

from khepera.app.commands import inspect as inspect_command
from khepera.errors import RecordingError
from khepera.recording import Recorder, open_recording, summarize
from khepera.stage import Stage


def _record(path, stages, **header):
    with Recorder(path, port="sim://", rate_hz=10, **header) as recorder:
        for stage in stages:
            recorder.on_stage(stage)
    return path


def _run_cli(*argv):
    parser = argparse.ArgumentParser(prog="khepera")
    inspect_command.register(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture
def demo(tmp_path):
    marks = [{"load"}, {"load"}, {"load", "corridor"}, set(), {"corridor"}]
    ks = [0, 1, 2, 5, 6]  # stages 3 and 4 were dropped
    stages = [
        Stage(k, k * 0.1, (5, 5) if k < 5 else (0, 0), (0,) * 7 + (500,), marks=frozenset(m))
        for k, m in zip(ks, marks)
    ]
    return _record(
        tmp_path / "demo.jsonl", stages, skill="load", robot={"bios": "5.02", "protocol": "5.01"}
    )


def test_summary_counts_stages_marks_actions_and_dropped_stages(demo):
    summary = summarize(open_recording(demo))
    assert summary["stages"] == 5 and summary["missing_stages"] == 2
    assert summary["marks"] == {"corridor": 2, "load": 3}
    assert summary["unmarked_stages"] == 1 and summary["overlapping_stages"] == 1
    assert summary["actions"] == {"u:5,5": 3, "u:0,0": 2}
    assert summary["distinct_observations"] == 1
    assert summary["duration_s"] == pytest.approx(0.6)
    assert summary["measured_rate_hz"] == pytest.approx(4 / 0.6)
    json.dumps(summary)  # JSON-able


def test_inspect_prints_a_readable_summary(demo, capsys):
    assert _run_cli("inspect", str(demo)) == 0
    out = capsys.readouterr().out
    assert "5 stages over 0.60 s" in out and "2 missing" in out
    assert "marks: corridor 2, load 3" in out and "bios 5.02" in out
    assert out.rstrip().endswith("complete")


def test_inspect_says_when_a_file_was_cut_off(demo, capsys):
    demo.write_bytes(demo.read_bytes()[:-5])
    assert _run_cli("inspect", str(demo)) == 0
    assert "CUT OFF" in capsys.readouterr().out


def test_inspect_json_is_the_summary(demo, capsys):
    assert _run_cli("inspect", str(demo), "--json") == 0
    assert json.loads(capsys.readouterr().out) == json.loads(
        json.dumps(summarize(open_recording(demo)))
    )


def test_inspect_of_a_corrupt_file_is_a_recording_error(tmp_path):
    (tmp_path / "x.jsonl").write_text("not json\n")
    with pytest.raises(RecordingError, match=r"x\.jsonl, line 1"):
        _run_cli("inspect", str(tmp_path / "x.jsonl"))


def test_through_the_khepera_command_a_corrupt_file_is_one_line_and_exit_1(tmp_path, capsys):
    from khepera.app.cli import main

    (tmp_path / "x.jsonl").write_bytes(b"\xff\xfe junk")
    assert main(["inspect", str(tmp_path / "x.jsonl")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "x.jsonl, line 1" in err
