"""The keyboard of a real terminal: raw input, restored on every exit path.

:class:`RawTerminal` puts a terminal into raw *input* mode (no line
buffering, no echo, and no signal keys: Ctrl-C arrives as the key
``ctrl-c``) while keeping output processing, so the HUD's newlines still
return the carriage. Leaving the ``with`` block restores the settings exactly
as found, whether the block ends normally or by an exception; SIGTERM and
SIGHUP end the block by an exception when the app installs its signal guard
(:class:`teleop.safety.SignalGuard`), so they restore too. Only SIGKILL cannot
be caught: then ``stty sane`` (or ``reset``) repairs the terminal.

:class:`TerminalKeys` is the :class:`teleop.keys.KeySource` over it.
"""

from __future__ import annotations

import logging
import os
import select
import sys
import termios
from typing import TextIO

from khepera.errors import KheperaError

from teleop.keys import KeyDecoder

log = logging.getLogger(__name__)

#: After an ESC, how long to wait for the rest of an escape sequence, seconds.
#: Terminals send a sequence in one write; 50 ms covers ssh and tmux.
ESCAPE_WAIT = 0.05
READ_SIZE = 256
NOT_A_TERMINAL = (
    "standard input is not a terminal; khepera teleop reads single key presses, "
    "so run it in a terminal (not from a pipe or a file)."
)


class TerminalError(KheperaError):
    """The keyboard is not a terminal, or the terminal could not be set up."""


class RawTerminal:
    """Raw input mode on the terminal ``fd`` for the life of a ``with`` block.

    Raises :class:`TerminalError` when ``fd`` is not a terminal (input from
    a pipe or a file cannot be teleoperation).
    """

    def __init__(self, fd: int):
        self.fd = fd
        self._saved: list | None = None

    def __enter__(self) -> RawTerminal:
        if not os.isatty(self.fd):
            raise TerminalError(NOT_A_TERMINAL)
        try:
            self._saved = termios.tcgetattr(self.fd)
            termios.tcsetattr(self.fd, termios.TCSADRAIN, raw_input_mode(self._saved))
        except termios.error as error:
            raise TerminalError(f"cannot set the terminal to raw input: {error}.") from error
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.restore()

    def restore(self) -> None:
        """Put the saved settings back (once)."""
        if self._saved is None:
            return
        saved, self._saved = self._saved, None
        try:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, saved)
        except termios.error as error:
            # The terminal went away (SIGHUP): nothing left to restore.
            log.warning("could not restore the terminal settings: %s", error)


def raw_input_mode(mode: list) -> list:
    """``mode`` (from ``termios.tcgetattr``) with raw input and output kept:
    what ``cfmakeraw`` does to the input and local flags, minus OPOST."""
    iflag, oflag, cflag, lflag, ispeed, ospeed, cc = mode
    iflag &= ~(
        termios.BRKINT
        | termios.ICRNL
        | termios.INPCK
        | termios.ISTRIP
        | termios.IXON
        | termios.INLCR
        | termios.IGNCR
    )
    lflag &= ~(termios.ECHO | termios.ICANON | termios.ISIG | termios.IEXTEN)
    cc = list(cc)
    cc[termios.VMIN] = 1
    cc[termios.VTIME] = 0
    return [iflag, oflag, cflag, lflag, ispeed, ospeed, cc]


class TerminalKeys:
    """Keys from a terminal in raw mode (a :class:`teleop.keys.KeySource`).

    ``stream``: the terminal to read, default ``sys.stdin``. Use as a context
    manager: raw mode starts on entry and is restored on exit.
    """

    def __init__(self, stream: TextIO | None = None):
        stream = sys.stdin if stream is None else stream
        try:
            self.fd = stream.fileno()
        except (AttributeError, ValueError, OSError) as error:
            raise TerminalError(NOT_A_TERMINAL) from error
        if not os.isatty(self.fd):
            raise TerminalError(NOT_A_TERMINAL)
        self._raw = RawTerminal(self.fd)
        self._decoder = KeyDecoder()

    def __enter__(self) -> TerminalKeys:
        self._raw.__enter__()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _readable(self, timeout: float) -> bool:
        ready, _, _ = select.select([self.fd], [], [], max(0.0, timeout))
        return bool(ready)

    def _read(self) -> bytes:
        data = os.read(self.fd, READ_SIZE)
        if not data:
            raise TerminalError("the terminal closed (end of input).")
        return data

    def poll(self, timeout: float) -> list[str]:
        """Keys typed within ``timeout`` seconds (all that are waiting)."""
        keys: list[str] = []
        wait = timeout
        while self._readable(wait):
            keys += self._decoder.feed(self._read())
            wait = 0.0
        while self._decoder.pending:
            if self._readable(ESCAPE_WAIT):
                keys += self._decoder.feed(self._read())
            else:
                keys += self._decoder.flush()
        return keys

    def close(self) -> None:
        self._raw.restore()
