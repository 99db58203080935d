"""The simulated Khepera II: firmware, world, ports, faults and teachers.

Shipped with the package because the simulator is the default robot of every
``khepera`` command and a product feature, not only a test helper.
``fakes`` may import :mod:`khepera.protocol` for shared constants; the
driver side of :mod:`khepera` never imports ``fakes`` (it reaches the
simulator only through the ``sim://`` URL handler).
"""
