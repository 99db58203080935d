"""What a :class:`~khepera.connection.Connection` tells its pump to do, one
typed event at a time (immutable: the connection hands out the same event
objects again and again)."""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass

from khepera import protocol as p
from khepera.errors import KheperaError


@dataclass(frozen=True)
class Write:
    """Put ``data`` on the wire (``command``: the first of them, for messages)."""

    data: bytes
    command: p.Command


@dataclass(frozen=True)
class Read:
    """Read up to ``size`` bytes, or everything already waiting if more,
    waiting at most ``timeout`` seconds; then call ``receive_data`` with
    what came (``b""`` when the wait passed with nothing)."""

    size: int
    timeout: float
    command: p.Command | None = None


@dataclass(frozen=True)
class Drain:
    """Take what is already waiting (no wait), drop the port's input
    buffer, and call ``receive_data`` with what was taken."""

    command: p.Command | None = None


@dataclass(frozen=True)
class Replies:
    """The exchange is done: one typed reply per command, in order."""

    replies: list[p.Reply]


@dataclass(frozen=True)
class Failed:
    """The exchange gave up: raise ``error``."""

    error: KheperaError


Event = Write | Read | Drain | Replies | Failed
#: The one Drain the connection asks for (events are immutable).
_DRAIN = Drain()
#: What the connection's exchange generator yields, and what it is sent back
#: (None after a Write, the bytes after a Read or Drain).
_Task = Generator[Write | Read | Drain, bytes | None, list[p.Reply]]
