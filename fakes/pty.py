"""The simulated robot on a pseudo-terminal, so any serial program (minicom,
screen, a driver written for the real robot) can talk to it.

:func:`serve` pumps bytes between the pty's master end and a real-time
:class:`fakes.simulator.Simulator`: what a client writes to the slave device
reaches the firmware at the simulated line rate, and the replies come back
byte by byte when the line would deliver them. Both ends are raw
(``tty.setraw``): no echo, no line editing, no CR/LF translation. We keep
the slave open ourselves so the device stays valid between clients; an EIO
on the master (every slave closed) is treated as a hang-up, not an error.
"""

from __future__ import annotations

import errno
import os
import select
import tty
from typing import Callable

from fakes.simulator import Disconnected, Simulator

#: Longest wait between two looks at the simulator, seconds: bounds how late
#: a fault event (reset, disconnect) is noticed when the line is idle.
MAX_IDLE_WAIT = 0.05


class PseudoTerminal:
    """A raw pty pair; ``path`` is the slave device a client opens."""

    def __init__(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)

    def close(self) -> None:
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError as error:
                if error.errno != errno.EBADF:
                    raise
        self.master = self.slave = -1


def serve(simulator: Simulator, terminal: PseudoTerminal, *,
          should_stop: Callable[[], bool] = lambda: False) -> str:
    """Run the simulated robot on ``terminal`` until ``should_stop()`` is
    true (checked at least every 50 ms), an exception such as
    KeyboardInterrupt ends it, or the ``disconnect`` fault strikes. Returns
    why it stopped: ``"stopped"`` or ``"disconnected"``."""
    master = terminal.master
    clock = simulator.clock
    pending = bytearray()   # robot bytes due but not yet taken by the pty
    while not should_stop():
        try:
            simulator.poll()
        except Disconnected:
            return "disconnected"
        pending += simulator.take(1 << 16)
        if pending:
            try:
                written = os.write(master, pending)
                del pending[:written]
            except BlockingIOError:
                pass  # the pty's buffer is full: the client is not reading
            except OSError as error:
                if error.errno != errno.EIO:
                    raise
                pending.clear()  # hang-up: nobody to send to
        wake = simulator.next_byte_time()
        wait = MAX_IDLE_WAIT if wake is None else min(max(wake - clock.now(), 0.0), MAX_IDLE_WAIT)
        readable, _, _ = select.select([master], [master] if pending else [], [], wait)
        if readable:
            try:
                data = os.read(master, 4096)
            except BlockingIOError:
                continue
            except OSError as error:
                if error.errno != errno.EIO:
                    raise
                # Hang-up (no slave open): wait for the next client.
                select.select([], [], [], MAX_IDLE_WAIT)
                continue
            if data:
                simulator.write(data)
    return "stopped"
