"""The Khepera II link as a state machine, in h11's manner: no I/O.

A :class:`Connection` owns everything between "these commands, please" and
"here are their typed replies": framing, matching replies to commands,
resends, strict-mode agreement, the counter plausibility rule, reset
detection and the re-application of settings, replies still owed by a
stalled robot, and line ends lost on the wire. It never touches a port.
It is fed bytes and times (seconds on the driver's own clock) and says
what to do next, one typed event at a time:

* :class:`Write`: put these bytes on the wire;
* :class:`Read`: read up to ``size`` bytes (or all already waiting), waiting
  at most ``timeout`` seconds, and give what came (maybe nothing) to
  :meth:`Connection.receive_data`;
* :class:`Drain`: give everything already waiting to
  :meth:`Connection.receive_data` without waiting, and drop the port's
  input buffer;
* :class:`Replies`: the exchange is done, here are the replies in command
  order;
* :class:`Failed`: the exchange gave up; ``error`` is the typed error to
  raise (it names the port, the command and the bytes seen).

:class:`khepera.robot.Khepera` is the pump around a pyserial port. The
``timeout`` of every :class:`Read` is :attr:`Connection.poll` (one longest
reply's time on the wire plus 10 ms, fixed for a baud rate) except when an
attempt's deadline is nearer, so a pump that sets the port's timeout only
when it changes reconfigures a real port once, and again only at the end of
an attempt that timed out.

The package, one job per module:

- :mod:`khepera.connection.machine`: :class:`Connection`, the general state
  machine (every rule, every way an exchange can go wrong);
- :mod:`khepera.connection.clean`: the clean path, the fast path of an
  exchange that goes as it should; at the first thing that is not clean it
  replays every input it was given into the general machine, which goes on
  from there (same events, same state: tests/test_connection.py checks it);
- :mod:`khepera.connection.events`: the event types above;
- :mod:`khepera.connection.rules`: the link's numbers and pure rules (wire
  times, :func:`retries_for`, :func:`strict_fits`, :func:`is_reset_banner`)
  and :class:`Statistics`.

Every name is importable from :mod:`khepera.connection` itself.

>>> from khepera import protocol as p
>>> link = Connection(baudrate=38400, timeout=0.5, retries=0, name="demo")
>>> link.send([p.build("E")], now=0.0)
>>> link.next_event(0.0)           # first, drop whatever is stale on the line
Drain(command=None)
>>> link.receive_data(b"", 0.0)
>>> link.next_event(0.0).data
b'E\\r'
>>> link.next_event(0.0).size      # "e," tells which line it is
2
>>> link.receive_data(b"e,3,-3\\r\\n", 0.004)
>>> link.next_event(0.004)
Replies(replies=[Speed(left=3, right=-3)])
"""

from __future__ import annotations

from khepera.connection.events import Drain, Event, Failed, Read, Replies, Write
from khepera.connection.machine import Connection
from khepera.connection.rules import (
    COUNTER_GAP_SLACK_S,
    COUNTER_PULSES_PER_S,
    DEFAULT_TIMEOUT,
    LINES_PER_COMMAND,
    MAX_REPLY_BYTES,
    READ_ONLY,
    READ_SLACK_S,
    RIDE_OUT_S,
    SEEN_LIMIT,
    SETTLE_QUIET_S,
    STRICT_COPIES,
    STRICT_EXTRA_ROUNDS,
    Statistics,
    exchange_bytes,
    is_reset_banner,
    retries_for,
    strict_fits,
    strict_stage_seconds,
    wire_time,
)

__all__ = [
    "Connection",
    "Drain",
    "Event",
    "Failed",
    "Read",
    "Replies",
    "Write",
    "Statistics",
    "COUNTER_GAP_SLACK_S",
    "COUNTER_PULSES_PER_S",
    "DEFAULT_TIMEOUT",
    "LINES_PER_COMMAND",
    "MAX_REPLY_BYTES",
    "READ_ONLY",
    "READ_SLACK_S",
    "RIDE_OUT_S",
    "SEEN_LIMIT",
    "SETTLE_QUIET_S",
    "STRICT_COPIES",
    "STRICT_EXTRA_ROUNDS",
    "exchange_bytes",
    "is_reset_banner",
    "retries_for",
    "strict_fits",
    "strict_stage_seconds",
    "wire_time",
]
