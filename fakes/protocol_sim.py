"""pyserial URL handler for ``sim://``: a port backed by the simulated robot.

``khepera/__init__.py`` appends ``fakes`` to
``serial.protocol_handler_packages``, so after ``import khepera``::

    port = serial.serial_for_url("sim://?arena=ltu&seed=1&realtime=0", timeout=0.5)

gives a :class:`Serial` whose far end is a :class:`fakes.simulator.Simulator`.
Options (URL query; docs/simulator.md has the full story):

==============  =============================================================
``arena``       built-in arena name or path of an arena file (default
                ``box``); ``none`` for a world-less constant body
``seed``        integer >= 0, seeds the world and the faults (default 0)
``baud``        the robot's rate, one of 9600 19200 38400 57600 115200
                (default 38400); a host at another rate, or with other data
                bits or parity than 8N, reads garbage
``realtime``    1 (default): wall-clock time, like a robot; 0: virtual time
``noise``       sensor noise scale >= 0 (default 1.0)
``faults``      a fault spec, see :mod:`fakes.faults`
``latency``     firmware reaction time per command, seconds (default 0.0005)
``banner``      1: the power-on banner is on the line at open (default 0)
``hands``       1 (default): the person loads and unloads the cylinder,
                seen by the IR (:mod:`fakes.person`); 0: no person
==============  =============================================================

The port keeps pyserial's semantics: ``read(size)`` honours ``timeout``
(None blocks, 0 returns at once, > 0 waits that long) in the port's time
base, which is :attr:`Serial.clock` (a virtual clock in virtual time: a read
that would wait advances it instead of sleeping).
"""

from __future__ import annotations

import math
import numbers
import urllib.parse
from typing import Any

from serial.serialutil import PortNotOpenError, SerialBase, SerialException
from serial.serialutil import to_bytes  # type: ignore[attr-defined]  # not in the stubs

from khepera.errors import ConfigError
from khepera.protocol import BAUD_RATES, DEFAULT_BAUD

from fakes.bodies import ConstantBody
from fakes.firmware import Body
from fakes.faults import FaultSpecError, parse_faults
from fakes.simulator import DEFAULT_LATENCY, LineSettings, Simulator

DEFAULT_ARENA = "box"
WORLDLESS_ARENA = "none"
KNOWN_OPTIONS = (
    "arena",
    "banner",
    "baud",
    "faults",
    "hands",
    "latency",
    "log",
    "noise",
    "realtime",
    "seed",
)


class SimOptionError(ConfigError, ValueError):
    """A ``sim://`` URL with an unknown option or a bad value."""


def _flag(name: str, text: str) -> bool:
    if text not in ("0", "1"):
        raise SimOptionError(f"sim:// URL option {name}={text!r} must be 0 or 1.")
    return text == "1"


def _non_negative(name: str, text: str, unit: str = "") -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:
        raise SimOptionError(f"sim:// URL option {name}={text!r} must be a number >= 0{unit}.")
    return value


def parse_sim_url(url: str) -> dict[str, Any]:
    """The options of a ``sim://`` URL as typed values, defaults filled in.
    Raises :class:`SimOptionError` (a ValueError) with one clear sentence."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != "sim":
        raise SimOptionError(f"{url!r} is not a sim:// URL.")
    if parts.netloc or parts.path.strip("/") or parts.fragment:
        raise SimOptionError(
            f"sim:// URL {url!r} takes no host or path, only options "
            f"after '?', like sim://?arena=ltu&seed=1."
        )
    try:
        pairs = (
            urllib.parse.parse_qsl(parts.query, keep_blank_values=True, strict_parsing=True)
            if parts.query
            else []
        )
    except ValueError:
        raise SimOptionError(
            f"sim:// URL {url!r} has a malformed query; write options as name=value joined by '&'."
        ) from None
    raw: dict[str, str] = {}
    for name, value in pairs:
        if name not in KNOWN_OPTIONS:
            raise SimOptionError(
                f"sim:// URL option {name!r} is unknown; the known options are "
                f"{', '.join(KNOWN_OPTIONS)}."
            )
        if name in raw:
            raise SimOptionError(f"sim:// URL option {name!r} is given twice; give it once.")
        raw[name] = value
    options: dict[str, Any] = {"arena": raw.get("arena", DEFAULT_ARENA) or DEFAULT_ARENA}
    seed = raw.get("seed", "0")
    if not seed.isdigit():
        raise SimOptionError(f"sim:// URL option seed={seed!r} must be an integer >= 0.")
    options["seed"] = int(seed)
    baud = raw.get("baud", str(DEFAULT_BAUD))
    if not baud.isdigit() or int(baud) not in BAUD_RATES:
        raise SimOptionError(
            f"sim:// URL option baud={baud!r} is not a Khepera II rate; use one "
            f"of {', '.join(map(str, BAUD_RATES))}."
        )
    options["baud"] = int(baud)
    options["realtime"] = _flag("realtime", raw.get("realtime", "1"))
    options["banner"] = _flag("banner", raw.get("banner", "0"))
    options["hands"] = _flag("hands", raw.get("hands", "1"))
    options["noise"] = _non_negative("noise", raw.get("noise", "1.0"))
    options["latency"] = _non_negative(
        "latency", raw.get("latency", str(DEFAULT_LATENCY)), " (seconds)"
    )
    try:
        options["faults"] = parse_faults(raw.get("faults", ""))
    except FaultSpecError as error:
        raise SimOptionError(f"sim:// URL option faults: {error}") from None
    # log=FILE: every command the host writes, appended one a line as it is
    # written (flushed at once, so another process can read what the motors
    # were told even after this one was killed).
    options["log"] = raw.get("log") or None
    return options


def make_body(arena: str, *, seed: int = 0, noise: float = 1.0, hands: bool = False) -> Body:
    """The body for an arena name or path: a :class:`fakes.world.World` in
    the arena varied by ``seed``, or a :class:`ConstantBody` for ``none`` (or
    for the default while the world module is absent)."""
    if arena == WORLDLESS_ARENA:
        return ConstantBody()
    try:
        from fakes.arena import load_arena
        from fakes.world import World
    except ModuleNotFoundError as error:
        if error.name not in ("fakes.world", "fakes.arena"):
            raise
        if arena != DEFAULT_ARENA:
            raise ConfigError(
                f"arena {arena!r} needs the simulated world (fakes.world), "
                f"which is not installed; use the arena 'none'."
            ) from None
        return ConstantBody()
    # The seed varies the arena too (walls, start pose, cylinders), as the
    # paper's runs varied: the same seed gives the same world.
    return World(load_arena(arena).varied(seed), seed=seed, noise=noise, hands=hands)


class Serial(SerialBase):
    """A serial port whose far end is the simulated Khepera II."""

    BAUDRATES = BAUD_RATES

    # What SerialBase keeps and its stubs do not declare (no value here: a
    # declaration only).
    _port: str | None
    _baudrate: int
    _bytesize: int
    _parity: str
    _stopbits: float
    _timeout: float | None

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # Both set by open(); every method that reads them checks is_open first.
        self.simulator: Simulator = None  # type: ignore[assignment]
        self.clock: Any = None
        super().__init__(*args, **kwargs)

    def open(self) -> None:
        if self.is_open:
            raise SerialException("Port is already open.")
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        options = parse_sim_url(self.portstr)  # type: ignore[arg-type]  # _port is set
        try:
            body = make_body(
                options["arena"],
                seed=options["seed"],
                noise=options["noise"],
                hands=options["hands"],
            )
        except ConfigError as error:
            raise SimOptionError(f"sim:// URL option arena={options['arena']!r}: {error}") from None
        self.simulator = Simulator(
            body,
            baud=options["baud"],
            realtime=options["realtime"],
            latency=options["latency"],
            faults=options["faults"],
            seed=options["seed"],
            start_banner=options["banner"],
        )
        self.clock = self.simulator.clock
        self.options = options
        self._command_log = None
        if options["log"] is not None:
            try:
                self._command_log = open(options["log"], "ab", buffering=0)
            except OSError as error:
                raise SimOptionError(
                    f"sim:// URL option log={options['log']!r}: cannot open "
                    f"it ({error.strerror or error})."
                ) from None
        self.is_open = True
        self._reconfigure_port()

    def close(self) -> None:
        self.is_open = False
        log, self._command_log = getattr(self, "_command_log", None), None
        if log is not None:
            log.close()
        super().close()

    def _reconfigure_port(self) -> None:
        # pyserial calls this on every change of the timeout too, which a
        # driver does before most reads: the line settings rarely change.
        line = (self._baudrate, self._bytesize, self._parity, self._stopbits)
        if line == getattr(self, "_line", None) and self.simulator is getattr(
            self, "_line_of", None
        ):
            return
        if not isinstance(self._baudrate, numbers.Integral) or not 0 < self._baudrate < 2**32:
            raise ValueError(f"invalid baudrate: {self._baudrate!r}")
        if self.simulator is not None:
            # The rate, data bits and parity must match the robot's 8N2
            # (fakes.simulator.LineSettings.frames_match), as on a real line.
            self.simulator.host_line = LineSettings(*line)
            self._line, self._line_of = line, self.simulator

    def _check(self) -> Simulator:
        if not self.is_open:
            raise PortNotOpenError()
        return self.simulator

    @property
    def in_waiting(self) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        return self.simulator.in_waiting()

    @property
    def out_waiting(self) -> int:
        simulator = self._check()
        simulator.poll()
        return simulator.out_waiting()

    def read(self, size: int = 1) -> bytes:
        """Read up to ``size`` bytes, waiting at most ``timeout`` seconds of
        the port's clock (forever for None)."""
        if not self.is_open:
            raise PortNotOpenError()
        return self.simulator.read(size, self._timeout, name=self._port)  # type: ignore[arg-type]  # open

    def _wait_until(self, t: float) -> None:
        advance_to = getattr(self.clock, "advance_to", None)
        if advance_to is not None:
            advance_to(t)
        else:
            self.clock.sleep(t - self.clock.now())

    def write(self, data: Any) -> int:
        simulator = self._check()
        data = to_bytes(data)
        if self._command_log is not None:
            # The firmware ends commands with CR; one command per log line.
            self._command_log.write(data.replace(b"\r\n", b"\n").replace(b"\r", b"\n"))
        return simulator.write(data)

    def flush(self) -> None:
        """Wait until the bytes written have left (in the port's time base)."""
        if not self.is_open:  # io's close() flushes after is_open went False
            return
        simulator = self._check()
        simulator.poll()
        self._wait_until(simulator.transmit_done_time())

    def reset_input_buffer(self) -> None:
        self._check().reset_input()

    def reset_output_buffer(self) -> None:
        self._check().reset_output()

    def cancel_read(self) -> None:
        pass  # reads never block on another thread's behalf here

    def _update_break_state(self):
        pass

    def _update_rts_state(self):
        pass

    def _update_dtr_state(self):
        pass

    @property
    def cts(self):
        self._check().poll()
        return True

    @property
    def dsr(self):
        self._check().poll()
        return True

    @property
    def ri(self):
        self._check().poll()
        return False

    @property
    def cd(self):
        self._check().poll()
        return True
