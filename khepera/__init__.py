"""Khepera II driver: protocol codec, robust serial driver, sensor-motor stream.

Importing this package registers the simulated robot's URL scheme, so
``serial.serial_for_url("sim://")`` gives a port backed by the simulated
Khepera II in :mod:`fakes`. The driver knows the simulator only through that
registration (a package name appended to ``serial.protocol_handler_packages``).
"""

import serial as _serial

__version__ = "0.1.0"

#: Package that holds ``protocol_sim.py``, the handler for ``sim://`` URLs.
SIM_HANDLER_PACKAGE = "fakes"

if SIM_HANDLER_PACKAGE not in _serial.protocol_handler_packages:
    _serial.protocol_handler_packages.append(SIM_HANDLER_PACKAGE)

#: The URL every command uses when no ``--port`` is given.
DEFAULT_PORT = "sim://"

from khepera.robot import Khepera, probe  # noqa: E402 (after the URL handler registration)

__all__ = ["Khepera", "probe", "DEFAULT_PORT", "SIM_HANDLER_PACKAGE", "__version__"]
