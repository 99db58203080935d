"""Stages and responsibility signals on a CAN bus (python-can 4.x).

A node that runs the sensor-motor loop publishes every stage, and optionally
the live lambda of every skill, as a handful of CAN frames; another node
rebuilds the stages from the bus and runs its own recognizers on them (the
hierarchy the paper's discussion points to), or logs the bus in python-can's
own ``.blf`` / ``.asc`` formats for replay.

The package is split as python-can's ``io`` is, one job per module:

- :mod:`khepera.canbus.codec`: :class:`FrameLayout`, :class:`Frame`,
  :func:`encode_stage` (a stage into frames) and :func:`decode_frame` (one
  frame back into a typed part); pure;
- :mod:`khepera.canbus.assembler`: :class:`StageAssembler` assembles parts
  into :class:`ReceivedStage` records by their stage counter, times out
  incomplete stages and counts gaps (:class:`BusStats`); sans-I/O in the
  style of h11: no bus, no clock and no thread;
- :mod:`khepera.canbus.bus`: the python-can glue (:func:`open_bus`,
  :class:`CanPublisher`, :class:`CanStageSource`);
- :mod:`khepera.canbus.logs`: ``.blf`` / ``.asc`` files (:func:`read_log`,
  :func:`write_log`, :class:`LogStageSource`).

The shell imports python-can lazily, so the codec and the assembler work
without it. Every name is importable from :mod:`khepera.canbus` itself.

Frame layout
------------

Every identifier is an 11-bit standard identifier ``base + offset``
(``base`` configurable, :data:`DEFAULT_BASE` = 0x180). All integers are
little-endian. Every frame starts with the same 16-bit *stage counter*
(``stage.k mod 65536``): it assembles the frames of one stage and it is the
heartbeat whose jumps tell a receiver how many stages it lost.

========  ==========================  ===========================================
offset    classic CAN (8 bytes each)  content
========  ==========================  ===========================================
+0        header, 8 bytes             counter u16; left i8, right i8 (pulses per
                                      10 ms); marks u8 (bit i = skill i is
                                      marked); t u24 (milliseconds since the
                                      stream started, mod 2**24)
+1        proximity 0-3, 8 bytes      counter u16; four 12-bit lanes (value i in
                                      bits 12i..12i+11 of a 48-bit integer),
                                      each 0..1023, the top 2 bits of a lane 0
+2        proximity 4-7, 8 bytes      as +1, sensors 4-7
+3 + j    lambda frame j, 8 bytes     counter u16; winner u8 (index of the
                                      largest lambda, first on ties); skill
                                      count N u8; lambda of skills 2j and 2j+1,
                                      u16 fixed point (0..65535 = 0..1), an
                                      unused slot 0
========  ==========================  ===========================================

With CAN FD on (``fd=True``, every frame an FD frame with bit-rate switch):
+0 is the same 8-byte header; +1 carries all eight proximity lanes (counter
u16, 96 bits of lanes, 2 zero bytes: 16 bytes) and +2 is unused; +3 carries
every lambda (counter, winner, N, N x u16, zero-padded to the next FD
length: 8, 12, 16 or 20 bytes).

Order and assembly: a publisher sends proximity, then the lambda frames,
then the header last: the header *commits* the stage. A stage is rebuilt
when its header and its proximity frames have arrived (in any order);
lambda frames that arrived before it are attached, and a stage whose lambda
frames are only partly there is rebuilt without lambdas (and counted). A
stage still incomplete when a later stage is rebuilt, or after
``stage_timeout`` seconds, is dropped and counted. Frames of one publisher
arrive in the order sent on socketcan, the virtual bus and in log files.

Configuration both ends share: the base identifier, FD or classic, and the
skill names in order (they are not on the bus: bit i of the marks and lambda
slot i mean ``skills[i]``). At most :data:`MAX_SKILLS` skills (the marks
byte). A lambda frame's skill count N is checked against the receiver's list,
so a mismatch shows up as unexpected frames instead of wrong numbers.

Not on the bus: ambient light, wheel positions and measured speeds (the
rebuilt stages have None there); ``t`` is rounded to the millisecond.
"""

from khepera.canbus.assembler import (
    RESTART_WINDOW,
    BusStats,
    ReceivedStage,
    StageAssembler,
    received_stages,
)
from khepera.canbus.bus import (
    CanBusError,
    CanPublisher,
    CanStageSource,
    available_interfaces,
    open_bus,
    parse_bus_spec,
)
from khepera.canbus.codec import (
    CLASSIC_LENGTH,
    COUNTER_MODULUS,
    DEFAULT_BASE,
    FD_LENGTHS,
    HEADER,
    LAMBDA_FIRST,
    LAMBDA_SCALE,
    MAX_SKILLS,
    PROXIMITY_HIGH,
    PROXIMITY_LOW,
    STANDARD_ID_MAX,
    TIME_MODULUS_MS,
    Frame,
    FrameError,
    FrameLayout,
    HeaderPart,
    LambdaPart,
    Part,
    ProximityPart,
    _import_can,
    decode_frame,
    encode_lambdas,
    encode_stage,
    winner_index,
)
from khepera.canbus.logs import (
    LOG_SUFFIXES,
    LogStageSource,
    _check_log_path,
    is_log_path,
    loggable,
    read_log,
    write_log,
)

__all__ = [
    # the codec
    "CLASSIC_LENGTH",
    "COUNTER_MODULUS",
    "DEFAULT_BASE",
    "FD_LENGTHS",
    "HEADER",
    "LAMBDA_FIRST",
    "LAMBDA_SCALE",
    "MAX_SKILLS",
    "PROXIMITY_HIGH",
    "PROXIMITY_LOW",
    "STANDARD_ID_MAX",
    "TIME_MODULUS_MS",
    "Frame",
    "FrameError",
    "FrameLayout",
    "HeaderPart",
    "LambdaPart",
    "Part",
    "ProximityPart",
    "decode_frame",
    "encode_lambdas",
    "encode_stage",
    "winner_index",
    # the assembler
    "RESTART_WINDOW",
    "BusStats",
    "ReceivedStage",
    "StageAssembler",
    "received_stages",
    # the bus
    "CanBusError",
    "CanPublisher",
    "CanStageSource",
    "available_interfaces",
    "open_bus",
    "parse_bus_spec",
    # the log files
    "LOG_SUFFIXES",
    "LogStageSource",
    "is_log_path",
    "loggable",
    "read_log",
    "write_log",
    # used by the application's commands (khepera can)
    "_import_can",
    "_check_log_path",
]
