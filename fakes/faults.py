"""Fault injection on the simulated serial line.

A fault spec is a short comma-separated text, used as ``faults=`` in a
``sim://`` URL and as ``--faults`` on ``khepera sim``::

    drop=0.01,corrupt=0.001,noise=0.002,late=0.01:0.3,stall=2@10,reset@30,disconnect@60

=================  ==========================================================
``drop=P``         each byte the robot sends is lost with probability P
                   (it still takes its time on the line)
``corrupt=P``      each digit the robot sends is changed to another digit
                   with probability P
``noise=P``        after each byte the robot sends, a random byte is
                   injected with probability P
``burst=P:N``      with probability P per reply, a burst of N random bytes
                   is injected at a random place in it (a noise burst)
``late=P:S``       each reply is held back S seconds with probability P
``stall=S@T``      at time T the robot stops for S seconds: it executes no
                   command and sends nothing; what the host sends waits
``reset@T``        at time T the robot resets: the banner is on the line,
                   the motors stop, commands not yet answered are lost
``disconnect@T``   from time T every I/O on the port raises
                   ``serial.SerialException``, like a pulled USB adapter
=================  ==========================================================

P is a probability 0..1, S and T are seconds (T counted from the moment the
port was opened, in the port's time base). ``stall`` and ``reset`` may be
given several times. Every random choice is drawn from a generator seeded by
the simulator's seed and the fault's name, so a run is reproducible byte for
byte, and adding one fault does not change the draws of another.

The faults act on the wire (:mod:`fakes.simulator`), never inside the
firmware core.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from khepera.errors import ConfigError

#: Random bytes injected by ``noise`` are drawn from the whole byte range.
_DIGITS = b"0123456789"


class FaultSpecError(ConfigError, ValueError):
    """A fault spec that does not parse; the message says which item and why."""


@dataclass(frozen=True)
class FaultSpec:
    """Parsed fault spec (see the module docstring). Times in seconds."""

    drop: float = 0.0
    corrupt: float = 0.0
    noise: float = 0.0
    burst: tuple[float, int] = (0.0, 0)  # probability per reply, bytes
    late: tuple[float, float] = (0.0, 0.0)  # probability, delay seconds
    stalls: tuple[tuple[float, float], ...] = ()  # (at, seconds)
    resets: tuple[float, ...] = ()
    disconnect: float | None = None

    @property
    def any(self) -> bool:
        return self != FaultSpec()

    def __str__(self) -> str:
        """The spec as text that parses back to this spec."""
        items = [
            f"{name}={_text(getattr(self, name))}"
            for name in ("drop", "corrupt", "noise")
            if getattr(self, name)
        ]
        if self.burst[0]:
            items.append(f"burst={_text(self.burst[0])}:{self.burst[1]}")
        if self.late[0]:
            items.append(f"late={_text(self.late[0])}:{_text(self.late[1])}")
        items += [f"stall={_text(seconds)}@{_text(at)}" for at, seconds in self.stalls]
        items += [f"reset@{_text(at)}" for at in self.resets]
        if self.disconnect is not None:
            items.append(f"disconnect@{_text(self.disconnect)}")
        return ",".join(items)


def _text(value: float) -> str:
    short = f"{value:g}"
    return short if float(short) == value else repr(float(value))


def _number(text: str, item: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FaultSpecError(f"fault {item!r}: {what} {text!r} is not a number.") from None
    if not math.isfinite(value) or value < 0:
        raise FaultSpecError(f"fault {item!r}: {what} {text!r} must be a finite number >= 0.")
    return value


def _probability(text: str, item: str) -> float:
    value = _number(text, item, "probability")
    if value > 1:
        raise FaultSpecError(f"fault {item!r}: probability {text!r} must be between 0 and 1.")
    return value


KNOWN_FAULTS = (
    "drop=P",
    "corrupt=P",
    "noise=P",
    "burst=P:BYTES",
    "late=P:SECONDS",
    "stall=SECONDS@T",
    "reset@T",
    "disconnect@T",
)


def parse_faults(text: str | None) -> FaultSpec:
    """Parse a fault spec such as ``"drop=0.01,reset@30"``; empty or None
    means no faults. Raises :class:`FaultSpecError` (a ValueError) naming the
    item at fault."""
    fields: dict = {}
    stalls: list[tuple[float, float]] = []
    resets: list[float] = []
    for item in (text or "").split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, value = item.partition("=")
        if not sep:
            name, sep, value = item.partition("@")
            sep = "@" if sep else ""
        if name in ("drop", "corrupt", "noise", "burst", "late", "disconnect") and name in fields:
            raise FaultSpecError(f"fault {name!r} is given twice in {text!r}; give it once.")
        if name in ("drop", "corrupt", "noise") and sep == "=":
            fields[name] = _probability(value, item)
        elif name == "late" and sep == "=":
            p, colon, delay = value.partition(":")
            if not colon:
                raise FaultSpecError(
                    f"fault {item!r} needs a probability and a delay, like late=0.01:0.3."
                )
            fields["late"] = (_probability(p, item), _number(delay, item, "delay"))
        elif name == "burst" and sep == "=":
            p, colon, size = value.partition(":")
            if not colon:
                raise FaultSpecError(
                    f"fault {item!r} needs a probability and a byte count, like burst=0.01:8."
                )
            count = _number(size, item, "byte count")
            if count != int(count) or not 1 <= count <= 1000:
                raise FaultSpecError(
                    f"fault {item!r}: byte count {size!r} must be a whole number 1..1000."
                )
            fields["burst"] = (_probability(p, item), int(count))
        elif name == "stall" and sep == "=":
            seconds, at_sign, at = value.partition("@")
            if not at_sign:
                raise FaultSpecError(
                    f"fault {item!r} needs a duration and a time, like stall=2@10."
                )
            stalls.append((_number(at, item, "time"), _number(seconds, item, "duration")))
        elif name == "reset" and sep == "@":
            resets.append(_number(value, item, "time"))
        elif name == "disconnect" and sep == "@":
            fields["disconnect"] = _number(value, item, "time")
        else:
            raise FaultSpecError(
                f"fault {item!r} is not understood; the known faults are {', '.join(KNOWN_FAULTS)}."
            )
    return FaultSpec(stalls=tuple(sorted(stalls)), resets=tuple(sorted(resets)), **fields)


class FaultInjector:
    """The random side of a :class:`FaultSpec`, seeded: decides, byte by byte
    and reply by reply, what the wire does to the robot's output."""

    def __init__(self, spec: FaultSpec, seed: int = 0):
        self.spec = spec
        # One generator per fault, so the draws of one do not shift another's.
        self._drop = random.Random(f"{seed}:drop")
        self._corrupt = random.Random(f"{seed}:corrupt")
        self._noise = random.Random(f"{seed}:noise")
        self._late = random.Random(f"{seed}:late")
        self._burst = random.Random(f"{seed}:burst")

    def reply_delay(self) -> float:
        """Seconds this reply is held back (0 unless ``late`` strikes)."""
        probability, delay = self.spec.late
        if probability and self._late.random() < probability:
            return delay
        return 0.0

    def on_the_wire(self, data: bytes) -> list[int]:
        """The byte slots the robot's bytes ``data`` occupy on the line, after
        corruption, drops and noise: a byte value, or -1 for a byte that takes
        its time on the line but never arrives."""
        spec = self.spec
        if not (spec.drop or spec.corrupt or spec.noise or spec.burst[0]):
            return list(data)
        slots = []
        for byte in data:
            if spec.corrupt and byte in _DIGITS and self._corrupt.random() < spec.corrupt:
                byte = self._corrupt.choice([d for d in _DIGITS if d != byte])
            if spec.drop and self._drop.random() < spec.drop:
                byte = -1
            slots.append(byte)
            if spec.noise and self._noise.random() < spec.noise:
                slots.append(self._noise.randrange(256))
        probability, size = spec.burst
        if probability and data and self._burst.random() < probability:
            at = self._burst.randrange(len(slots) + 1)
            slots[at:at] = [self._burst.randrange(256) for _ in range(size)]
        return slots
