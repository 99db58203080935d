"""Khepera II driver core: protocol codec, robust serial driver, sensor-motor
stream, recordings, CAN codec.

Importing this package (or :mod:`khepera.protocol`, the sans-I/O codec) has no
side effects and does not import pyserial. The simulated robot's ``sim://``
URL scheme is registered explicitly, by :func:`khepera.ports.register_sim_scheme`,
which :func:`khepera.ports.open_port` calls before it opens any port; the driver
knows the simulator only through that registration (a package name appended
to ``serial.protocol_handler_packages``), never by importing :mod:`fakes`.

``from khepera import Khepera, probe, register_sim_scheme`` still works: those
names are loaded on first use (PEP 562), so the codec stays importable without
pyserial. No module of the package imports this file's names: the package
sits on top of its modules, so there is no import cycle through it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # what __getattr__ loads, for the type checker (no import at run time)
    from khepera.ports import SIM_HANDLER_PACKAGE, register_sim_scheme
    from khepera.robot import Khepera, probe

__version__ = "0.1.0"

#: The URL every command uses when no ``--port`` is given.
DEFAULT_PORT = "sim://"


def __getattr__(name: str) -> Any:
    if name in ("Khepera", "probe"):
        from khepera import robot

        return getattr(robot, name)
    if name in ("register_sim_scheme", "SIM_HANDLER_PACKAGE"):
        from khepera import ports

        return getattr(ports, name)
    raise AttributeError(f"module 'khepera' has no attribute {name!r}")


__all__ = [
    "Khepera",
    "probe",
    "DEFAULT_PORT",
    "SIM_HANDLER_PACKAGE",
    "register_sim_scheme",
    "__version__",
]
