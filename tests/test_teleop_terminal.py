"""Raw input on a real pseudo-terminal: keys arrive one by one (Ctrl-C as a
key, arrows decoded) and the settings come back exactly, on every exit."""

from __future__ import annotations

import os
import termios

import pytest

from teleop.terminal import TerminalError, TerminalKeys


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    yield master, slave
    os.close(master)
    os.close(slave)


class Stream:
    def __init__(self, fd):
        self.fd = fd

    def fileno(self):
        return self.fd


def test_keys_arrive_raw_with_ctrl_c_as_a_key_and_arrows_decoded(pty_pair):
    master, slave = pty_pair
    with TerminalKeys(Stream(slave)) as keys:
        mode = termios.tcgetattr(slave)
        assert not mode[3] & (termios.ICANON | termios.ECHO | termios.ISIG)
        assert mode[1] & termios.OPOST  # output still turns \n into \r\n for the HUD
        os.write(master, b"i\x1b[D\x03")
        got = []
        for _ in range(50):  # bounded: the bytes are already written
            got += keys.poll(0.1)
            if len(got) >= 3:
                break
        assert got == ["i", "left", "ctrl-c"]
        assert keys.poll(0) == []


def test_a_lone_escape_is_the_esc_key_after_a_short_wait(pty_pair):
    master, slave = pty_pair
    with TerminalKeys(Stream(slave)) as keys:
        os.write(master, b"\x1b")
        got = []
        for _ in range(50):
            got += keys.poll(0.1)
            if got:
                break
        assert got == ["esc"]


def test_settings_are_restored_exactly_after_an_exception(pty_pair):
    master, slave = pty_pair
    before = termios.tcgetattr(slave)
    with pytest.raises(RuntimeError):
        with TerminalKeys(Stream(slave)):
            assert termios.tcgetattr(slave) != before
            raise RuntimeError("boom")
    assert termios.tcgetattr(slave) == before


def test_input_that_is_not_a_terminal_is_refused_in_one_sentence(tmp_path):
    path = tmp_path / "keys.txt"
    path.write_text("iiii")
    with open(path) as file, pytest.raises(TerminalError) as caught:
        TerminalKeys(file)
    assert str(caught.value).startswith("standard input is not a terminal;")
