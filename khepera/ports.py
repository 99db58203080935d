"""Serial ports: listing them and opening one with errors a person can act on.

The driver opens every port here, so "no such port", "port busy" and
"permission denied" always read the same, and always list the ports that do
exist.
"""

from __future__ import annotations

import errno
from typing import Any, Protocol

import serial
import serial.tools.list_ports

from khepera.errors import KheperaError, PortError


class SerialPort(Protocol):
    """What the driver uses of a port: a pyserial port (a device, or a URL
    handler's such as ``sim://``) or a test's stand-in."""

    #: Seconds a read waits for its bytes (None: until they come).
    timeout: float | None

    @property
    def in_waiting(self) -> int:
        """Bytes received and not yet read."""
        ...

    def read(self, size: int = 1) -> bytes: ...
    def write(self, data: bytes, /) -> int | None: ...
    def reset_input_buffer(self) -> None: ...
    def close(self) -> None: ...


#: Package that holds ``protocol_sim.py``, the handler for ``sim://`` URLs.
SIM_HANDLER_PACKAGE = "fakes"


def register_sim_scheme() -> None:
    """Let ``serial.serial_for_url("sim://...")`` open the simulated robot.

    Idempotent. Called by :func:`open_port`; call it yourself before using
    ``serial.serial_for_url`` directly with a ``sim://`` URL. The driver knows
    the simulator only through this name (a package appended to pyserial's
    ``protocol_handler_packages``), never by importing :mod:`fakes`.
    """
    if SIM_HANDLER_PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(SIM_HANDLER_PACKAGE)


#: Shown with the real ports: the simulated robot needs no hardware.
SIMULATED_PORT_HINT = "sim:// (the simulated robot)"


def available_ports() -> list[tuple[str, str]]:
    """The serial ports on this machine: (device, description), sorted."""
    return sorted(
        (port.device, port.description or "") for port in serial.tools.list_ports.comports()
    )


def describe_available_ports() -> str:
    """One clause naming the ports that exist, for error messages."""
    devices = [device for device, _ in available_ports()]
    listed = ", ".join(devices) if devices else "no serial ports found"
    return f"ports here: {listed}; or {SIMULATED_PORT_HINT}"


def _is_url(url: str) -> bool:
    return "://" in url


def _cause(error: BaseException) -> int | None:
    number = getattr(error, "errno", None)
    if isinstance(number, int):
        return number
    # pyserial sometimes nests the OSError's errno in args[0].
    if error.args and isinstance(error.args[0], int):
        return error.args[0]
    return None


def open_port(url: str, *, baudrate: int, timeout: float) -> SerialPort:
    """Open ``url`` (a device path or any pyserial URL) at 8N2, no flow
    control, with ``timeout`` seconds for reads.

    Raises PortError with one sentence: what failed, why, and the ports that
    do exist (or how to get access, for permission denied).
    """
    register_sim_scheme()
    options: dict[str, Any] = dict(
        baudrate=baudrate,
        bytesize=serial.EIGHTBITS,
        parity=serial.PARITY_NONE,
        stopbits=serial.STOPBITS_TWO,
        timeout=timeout,
    )
    if not _is_url(url):
        # A device another program holds should fail loudly, not share bytes.
        options["exclusive"] = True
    try:
        return serial.serial_for_url(url, **options)
    except KheperaError:
        raise  # the sim:// handler's own typed errors (bad URL options)
    except (serial.SerialException, OSError, ValueError, KeyError) as error:
        raise PortError(_explain(url, baudrate, error)) from error


def _explain(url: str, baudrate: int, error: BaseException) -> str:
    number = _cause(error)
    text = str(error)
    if isinstance(error, ValueError) and "not known" in text:
        scheme = url.split("://", 1)[0]
        return (
            f"cannot open {url}: no handler for URLs starting {scheme}:// "
            f"({describe_available_ports()})."
        )
    if number == errno.ENOENT or "No such file" in text or "could not find" in text.lower():
        return f"cannot open {url}: no such port ({describe_available_ports()})."
    if number in (errno.EACCES, errno.EPERM) or "Permission denied" in text:
        return (
            f"cannot open {url}: permission denied; add yourself to the port's group "
            f"(usually: sudo usermod -aG dialout $USER, then log in again)."
        )
    if number in (errno.EBUSY, errno.EAGAIN) or "busy" in text.lower() or "lock" in text.lower():
        return (
            f"cannot open {url}: the port is busy (another program has it open; "
            f"close it and retry)."
        )
    if isinstance(error, KeyError):
        return f"cannot open {url}: pyserial does not accept an option of this URL ({text})."
    if isinstance(error, ValueError):
        return f"cannot open {url} at {baudrate} baud: {text.rstrip('.')}."
    return f"cannot open {url}: {text.rstrip('.')} ({describe_available_ports()})."
