"""``khepera sim --pty`` as a user runs it: a subprocess, a device path on
the first line, and plain pyserial on the client side (no project code)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys

import pytest
import serial

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")


@pytest.fixture
def simulated_robot():
    process = subprocess.Popen(
        [sys.executable, "-m", "khepera", "sim", "--pty", "--arena", "none", "--seed", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        path = process.stdout.readline().decode().strip()
        assert path.startswith("/dev/"), (path, process.stderr.read() if process.poll() else "")
        yield process, path
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=10)
        process.stdout.close()
        process.stderr.close()


def ask(port, command: bytes) -> bytes:
    port.write(command + b"\r")
    return port.read_until(b"\r\n")


def test_plain_pyserial_client_gets_exact_replies(simulated_robot):
    process, path = simulated_robot
    with serial.Serial(path, 38400, timeout=2) as port:
        assert ask(port, b"B") == b"b,5.02,5.01\r\n"
        assert ask(port, b"N") == b"n,40,35,50,45,30,40,25,35\r\n"
        assert ask(port, b"H") == b"h,0,0\r\n"
        assert ask(port, b"D,5,5") == b"d\r\n"
        assert ask(port, b"X") == b"z,Command not found\r\n"
        assert ask(port, b"D,0,0") == b"d\r\n"
        left, right = map(int, re.fullmatch(rb"h,(\d+),(\d+)\r\n", ask(port, b"H")).groups())
        assert left == right > 0  # the wheels turned while D,5,5 was on


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_ends_it_cleanly(simulated_robot, stop):
    process, path = simulated_robot
    with serial.Serial(path, 38400, timeout=2) as port:
        assert ask(port, b"B") == b"b,5.02,5.01\r\n"
    process.send_signal(stop)
    assert process.wait(timeout=10) == 0
    assert b"Traceback" not in process.stderr.read()


def test_bad_option_is_one_sentence_and_exit_1():
    result = subprocess.run([sys.executable, "-m", "khepera", "sim", "--pty", "--faults", "drop=7"],
                            capture_output=True, timeout=30)
    assert result.returncode == 1
    assert result.stderr.decode().strip() == \
        "khepera sim: fault 'drop=7': probability '7' must be between 0 and 1."


def test_disconnect_fault_hangs_up_the_device_and_exits_0():
    process = subprocess.Popen(
        [sys.executable, "-m", "khepera", "sim", "--pty", "--arena", "none",
         "--faults", "disconnect@1.5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        path = process.stdout.readline().decode().strip()
        with serial.Serial(path, 38400, timeout=2) as port:
            assert ask(port, b"B") == b"b,5.02,5.01\r\n"
            assert process.wait(timeout=10) == 0
            with pytest.raises(serial.SerialException):
                port.write(b"B\r")
                port.read(1)
        assert b"disconnected at 1.5 s" in process.stderr.read()
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=10)
        process.stdout.close()
        process.stderr.close()


def test_unknown_arena_is_one_sentence_and_exit_1():
    result = subprocess.run([sys.executable, "-m", "khepera", "sim", "--pty", "--arena", "atlantis"],
                            capture_output=True, timeout=30)
    assert result.returncode == 1
    message = result.stderr.decode().strip()
    assert message.startswith("khepera sim: arena 'atlantis' is neither a built-in arena")
    assert "\n" not in message and result.stdout == b""
