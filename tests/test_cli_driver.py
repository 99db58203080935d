"""``khepera ports``, ``khepera probe`` and ``khepera sensors``, as a user
runs them: output to read, and one sentence with exit 1 on bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from fakes.bodies import DEFAULT_PROXIMITY
from khepera.app import cli
from khepera.app.commands import ports as ports_command

SIM = "sim://?arena=none&realtime=0"


def run(capsys, *argv):
    status = cli.main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_ports_lists_each_serial_port_and_the_simulated_robot(capsys, monkeypatch):
    monkeypatch.setattr(
        ports_command,
        "available_ports",
        lambda: [("/dev/ttyUSB0", "FT232R USB UART"), ("/dev/ttyS0", "n/a")],
    )
    status, out, err = run(capsys, "ports")
    lines = out.splitlines()
    assert status == 0 and err == ""
    assert lines[0].split() == ["/dev/ttyUSB0", "FT232R", "USB", "UART"]
    assert lines[1].split() == ["/dev/ttyS0"]
    assert lines[2].startswith("sim://") and "simulated" in lines[2]


def test_ports_says_so_when_there_are_none(capsys, monkeypatch):
    monkeypatch.setattr(ports_command, "available_ports", lambda: [])
    status, out, _ = run(capsys, "ports")
    assert status == 0 and "no serial ports found" in out and "sim://" in out


def test_probe_reports_the_rate_and_versions(capsys):
    status, out, err = run(capsys, "probe", "--port", SIM + "&baud=57600")
    assert status == 0 and err == ""
    assert out.strip() == (
        f"Khepera II on {SIM}&baud=57600 at 57600 baud: BIOS 5.02, protocol 5.01"
    )


def test_sensors_shows_every_reading(capsys):
    status, out, err = run(capsys, "sensors", "--port", SIM)
    assert status == 0 and err == ""
    assert out.startswith(f"Khepera II on {SIM} at 38400 baud: BIOS 5.02, protocol 5.01")
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.strip()}
    assert [int(v) for v in rows["proximity"][1:9]] == list(DEFAULT_PROXIMITY)
    for section in ("ambient", "speed", "position", "motion", "adc", "link"):
        assert section in rows
    assert "retries" in out and "on target" in out


def test_sensors_json_is_one_object_with_every_reading(capsys):
    status, out, _ = run(capsys, "sensors", "--port", SIM, "--json")
    readings = json.loads(out)
    assert status == 0
    assert readings["proximity"] == list(DEFAULT_PROXIMITY)
    assert readings["versions"] == {"bios": "5.02", "protocol": "5.01"}
    assert len(readings["ambient"]) == 8 and len(readings["adc"]) == 6
    assert readings["adc"][0] == {"channel": 0, "counts": 512, "volts": 2.048}
    assert set(readings["motion"]) == {
        "on_target_left",
        "mode_left",
        "error_left",
        "on_target_right",
        "mode_right",
        "error_right",
    }
    assert readings["link"]["retries"] == 0


def test_without_a_port_the_simulated_robot_is_used_and_said(capsys):
    status, out, err = run(capsys, "probe")
    assert status == 0 and "38400" in out
    assert err.strip() == "khepera probe: no --port given, using the simulated robot (sim://)."


@pytest.mark.parametrize(
    "argv,words",
    [
        (["sensors", "--port", "/dev/ttyNOPE"], ["/dev/ttyNOPE", "no such port", "ports here"]),
        (["probe", "--port", "/dev/ttyNOPE"], ["/dev/ttyNOPE", "no such port"]),
        (["sensors", "--port", SIM + "&baud=9600"], ["no reply to B", "wrong baud rate"]),
        (["sensors", "--port", "sim://?arena=none&bogus=1"], ["bogus"]),
        (["probe", "--port", "nope://x"], ["no handler", "nope://"]),
    ],
)
def test_bad_input_ends_with_one_sentence_and_exit_1(capsys, argv, words):
    status, out, err = run(capsys, *argv)
    assert status == 1 and out == ""
    assert len(err.strip().splitlines()) == 1, err
    for word in words:
        assert word in err


def test_a_wrong_probe_names_every_rate_it_tried(capsys):
    status, _, err = run(capsys, "probe", "--port", SIM + "&faults=drop=1")  # silence
    assert status == 1 and len(err.strip().splitlines()) == 1
    for rate in ("38400", "9600", "19200", "57600", "115200"):
        assert rate in err


def test_a_baud_rate_the_robot_cannot_have_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as caught:
        cli.main(["sensors", "--baud", "1234"])
    assert caught.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_the_installed_command_prints_no_traceback():
    result = subprocess.run(
        [sys.executable, "-m", "khepera", "sensors", "--port", "/dev/ttyNOPE"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and "no such port" in result.stderr
