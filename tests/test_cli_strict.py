"""``--strict`` on the command line: readings taken three times and compared."""

from __future__ import annotations

import json

from khepera.app.cli import main


def test_sensors_strict_reads_every_value_three_times(capsys):
    assert (
        main(
            [
                "sensors",
                "--port",
                "sim://?realtime=0&arena=box&seed=4&noise=0",
                "--strict",
                "--json",
            ]
        )
        == 0
    )
    strict = json.loads(capsys.readouterr().out)
    assert main(["sensors", "--port", "sim://?realtime=0&arena=box&seed=4&noise=0", "--json"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert strict["proximity"] == plain["proximity"]
    assert strict["versions"] == plain["versions"]


def test_replay_strict_on_a_corrupting_line_keeps_every_stage(tmp_path, capsys):
    from khepera.recording import Recorder, open_recording
    from khepera.robot import Khepera
    from khepera.stream import ScriptedController, SensorMotorLoop

    port = "sim://?realtime=0&arena=corridor&seed=3"
    original = tmp_path / "demo.jsonl"
    with Khepera(port) as robot:
        recorder = Recorder(original, port=port, rate_hz=10.0)
        SensorMotorLoop(robot, ScriptedController([(5, 5)] * 40), subscribers=[recorder]).run()
    again = tmp_path / "again.jsonl"
    assert (
        main(
            [
                "replay",
                str(original),
                "--port",
                port + "&faults=corrupt=0.002",
                "--strict",
                "--record",
                str(again),
            ]
        )
        == 0
    )
    assert len(open_recording(again)) == 40


SENSORS = "sim://?realtime=0&arena=box&seed=4&noise=0"


def test_sensors_read_strictly_by_default_and_as_they_come_with_no_strict(capsys):
    assert main(["sensors", "--port", SENSORS, "--json"]) == 0
    default = json.loads(capsys.readouterr().out)["link"]
    assert main(["sensors", "--port", SENSORS, "--no-strict", "--json"]) == 0
    captured = capsys.readouterr()
    plain = json.loads(captured.out)["link"]
    assert default["sent"] > default["commands"]  # copies of every reading
    assert plain["sent"] == plain["commands"]
    assert "--no-strict" in captured.err and "passes unnoticed" in captured.err


def _demo(tmp_path, stages=20):
    from khepera.recording import Recorder
    from khepera.robot import Khepera
    from khepera.stream import ScriptedController, SensorMotorLoop

    path = tmp_path / "demo.jsonl"
    port = "sim://?realtime=0&arena=corridor&seed=3"
    with Khepera(port) as robot:
        SensorMotorLoop(
            robot,
            ScriptedController([(5, 5)] * stages),
            subscribers=[Recorder(path, port=port, rate_hz=10.0)],
        ).run()
    return path


def test_a_loop_at_a_baud_rate_too_slow_for_strict_turns_it_off_and_says_so(tmp_path, caplog):
    # D and N three times take up to 172 ms at 9600 baud: more than the
    # 100 ms period. At 19200 (86 ms) they fit, and strict stays on.
    demo = _demo(tmp_path)
    assert (
        main(
            [
                "replay",
                str(demo),
                "--baud",
                "9600",
                "--port",
                "sim://?realtime=0&arena=corridor&seed=3&baud=9600",
            ]
        )
        == 0
    )
    assert "strict reading OFF" in caplog.text and "9600 baud" in caplog.text
    caplog.clear()
    assert (
        main(
            [
                "replay",
                str(demo),
                "--baud",
                "19200",
                "--port",
                "sim://?realtime=0&arena=corridor&seed=3&baud=19200",
            ]
        )
        == 0
    )
    assert "strict reading OFF" not in caplog.text


def test_strict_and_no_strict_together_are_refused(capsys):
    import pytest

    with pytest.raises(SystemExit) as caught:
        main(["sensors", "--strict", "--no-strict"])
    assert caught.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err
