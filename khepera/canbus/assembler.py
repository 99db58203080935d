"""The stage assembler: typed parts in, rebuilt stages out (sans-I/O: the
caller passes the time).

:class:`StageAssembler` assembles the parts :func:`~khepera.canbus.codec.decode_frame`
makes of each frame into :class:`ReceivedStage` records by their stage
counter, times out incomplete stages and counts gaps in :class:`BusStats`;
:func:`received_stages` runs one over (frame, arrival time) pairs.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

from khepera.canbus.codec import (
    COUNTER_MODULUS,
    LAMBDA_SCALE,
    TIME_MODULUS_MS,
    Frame,
    FrameError,
    FrameLayout,
    HeaderPart,
    LambdaPart,
    ProximityPart,
    decode_frame,
)
from khepera.errors import ConfigError
from khepera.stage import Stage

#: The package's logger: one name for everything the bus logs.
log = logging.getLogger("khepera.canbus")

#: A counter more than this many stages behind the last one means the
#: publisher restarted (a new stream), not a late frame.
RESTART_WINDOW = 64


@dataclass(frozen=True)
class ReceivedStage:
    """A stage rebuilt from the bus, with the publisher's lambdas when it
    sent them (``lambdas``: skill -> 0..1, quantized to 1/65535; ``winner``:
    the skill the publisher named) and None otherwise."""

    stage: Stage
    lambdas: dict[str, float] | None = None
    winner: str | None = None


@dataclass
class BusStats:
    """What a receiver saw.

    ``frames``: frames fed; ``stages``: stages rebuilt; ``foreign``: frames
    of other nodes (identifiers outside the layout); ``unexpected`` and
    ``malformed``: ours but skipped (``reasons`` counts why); ``late``:
    frames of a stage already rebuilt or dropped; ``incomplete``: stages
    dropped with frames missing; ``gaps``: jumps of the stage counter;
    ``lost``: stages never rebuilt (the jumps added up);
    ``lambdas_incomplete``: stages rebuilt without their lambdas because
    some lambda frames were missing or disagreed; ``restarts``: times the
    counter went far back (a publisher's new stream: k starts again there).
    """

    frames: int = 0
    stages: int = 0
    foreign: int = 0
    unexpected: int = 0
    malformed: int = 0
    late: int = 0
    incomplete: int = 0
    gaps: int = 0
    lost: int = 0
    lambdas_incomplete: int = 0
    restarts: int = 0
    reasons: Counter[str] = field(default_factory=Counter)

    @property
    def skipped(self) -> int:
        """Frames of ours that went into no stage."""
        return self.unexpected + self.malformed + self.late

    def summary(self) -> str:
        """One sentence for a person."""
        text = (
            f"{self.stages} stages rebuilt from {self.frames} frames; "
            f"{self.gaps} gaps ({self.lost} stages lost, {self.incomplete} of them "
            f"incomplete); skipped {self.malformed} malformed, {self.unexpected} "
            f"unexpected, {self.late} late frames; {self.foreign} frames of other nodes"
        )
        if self.restarts:
            text += f"; the publisher restarted {self.restarts} times"
        if self.lambdas_incomplete:
            text += f"; {self.lambdas_incomplete} stages without their lambdas"
        return text + "."


@dataclass
class _Pending:
    first_seen: float
    header: HeaderPart | None = None
    proximity: dict[int, tuple[int, ...]] = field(default_factory=dict)
    lambdas: dict[int, LambdaPart] = field(default_factory=dict)


class StageAssembler:
    """Frames in, rebuilt stages out (sans-I/O: the caller passes the time).

    ``feed(frame, now)`` returns the stages that frame completed (zero or
    one); ``expire(now)`` drops stages incomplete for more than
    ``stage_timeout`` seconds. ``now`` is any clock in seconds, the same for
    every call (arrival time on a live bus, the log's timestamps in a log).
    ``on_gap(previous_k, k, lost)`` is called on every jump of the counter,
    after it is logged as a warning.
    """

    def __init__(
        self,
        layout: FrameLayout,
        *,
        stage_timeout: float = 0.5,
        on_gap: Callable[[int, int, int], None] | None = None,
    ):
        if not (
            isinstance(stage_timeout, (int, float))
            and math.isfinite(stage_timeout)
            and stage_timeout > 0
        ):
            raise ConfigError(
                f"the CAN stage timeout must be a positive number of seconds, "
                f"not {stage_timeout!r}."
            )
        self.layout = layout
        self.stage_timeout = float(stage_timeout)
        self.on_gap = on_gap
        self.stats = BusStats()
        self._pending: dict[int, _Pending] = {}
        self._last_counter: int | None = None
        self._last_k = -1
        self._last_t_ms: int | None = None
        self._t_wraps = 0
        self._proximity_parts = 1 if layout.fd else 2

    def _is_old(self, counter: int) -> bool:
        """Counter at or before the last rebuilt stage (mod 2**16, half range)."""
        if self._last_counter is None:
            return False
        ahead = (counter - self._last_counter) % COUNTER_MODULUS
        return ahead == 0 or ahead >= COUNTER_MODULUS // 2

    def _behind(self, counter: int) -> int:
        last = self._last_counter
        assert last is not None  # called only once _is_old found a last stage
        return (last - counter) % COUNTER_MODULUS

    def _restart(self, counter: int) -> None:
        # Far behind the last stage: the publisher started a new stream.
        log.warning(
            "CAN: the stage counter went back from %d to %d: the publisher "
            "restarted; a new stream begins.",
            self._last_counter,
            counter,
        )
        self.stats.restarts += 1
        self._pending.clear()
        self._last_counter = None
        self._last_k = -1
        self._last_t_ms = None
        self._t_wraps = 0

    def _skip(self, kind: str, reason: str) -> None:
        setattr(self.stats, kind, getattr(self.stats, kind) + 1)
        self.stats.reasons[reason] += 1
        log.debug("CAN frame skipped (%s): %s", kind, reason)

    def feed(self, frame: Frame, now: float) -> list[ReceivedStage]:
        self.stats.frames += 1
        try:
            part = decode_frame(frame, self.layout)
        except FrameError as error:
            if error.kind == "foreign":
                self.stats.foreign += 1
            else:
                self._skip(error.kind, str(error))
            return []
        self.expire(now)
        if self._is_old(part.counter) and self._behind(part.counter) > RESTART_WINDOW:
            self._restart(part.counter)
        if self._is_old(part.counter):
            self._skip("late", f"a frame of stage counter {part.counter}, already past")
            return []
        pending = self._pending.setdefault(part.counter, _Pending(now))
        if isinstance(part, HeaderPart):
            duplicate = pending.header is not None
            pending.header = part
        elif isinstance(part, ProximityPart):
            duplicate = part.first in pending.proximity
            pending.proximity[part.first] = part.values
        else:
            duplicate = part.index in pending.lambdas
            pending.lambdas[part.index] = part
        if duplicate:
            self._skip(
                "unexpected",
                f"a repeated frame 0x{frame.arbitration_id:03X} of stage counter {part.counter}",
            )
        if pending.header is None or len(pending.proximity) < self._proximity_parts:
            return []
        return [self._complete(part.counter, self._pending.pop(part.counter))]

    def expire(self, now: float) -> int:
        """Drop stages waiting longer than the timeout; returns how many."""
        stale = [c for c, p in self._pending.items() if now - p.first_seen > self.stage_timeout]
        for counter in stale:
            del self._pending[counter]
            self.stats.incomplete += 1
            log.debug("CAN stage counter %d timed out incomplete", counter)
        return len(stale)

    def _complete(self, counter: int, pending: _Pending) -> ReceivedStage:
        # Everything older still waiting will never be rebuilt in order.
        for older in [c for c in self._pending if self._is_old_relative(c, counter)]:
            del self._pending[older]
            self.stats.incomplete += 1
        if self._last_counter is None:
            k = counter
        else:
            ahead = (counter - self._last_counter) % COUNTER_MODULUS
            k = self._last_k + ahead
            if ahead > 1:
                lost = ahead - 1
                self.stats.gaps += 1
                self.stats.lost += lost
                log.warning(
                    "CAN: the stage counter jumped from %d to %d: %d stage%s lost.",
                    self._last_k,
                    k,
                    lost,
                    "" if lost == 1 else "s",
                )
                if self.on_gap is not None:
                    self.on_gap(self._last_k, k, lost)
        self._last_counter, self._last_k = counter, k
        header = pending.header
        assert header is not None  # feed completes a stage only once it has its header
        if self._last_t_ms is not None and header.t_ms < self._last_t_ms:
            self._t_wraps += 1
        self._last_t_ms = header.t_ms
        t_ms = self._t_wraps * TIME_MODULUS_MS + header.t_ms
        proximity = tuple(
            v for first in sorted(pending.proximity) for v in pending.proximity[first]
        )
        stage = Stage(
            k=k, t=t_ms / 1000, action=header.action, proximity=proximity, marks=header.marks
        )
        self.stats.stages += 1
        lambdas, winner = self._lambdas(pending)
        return ReceivedStage(stage, lambdas, winner)

    def _is_old_relative(self, counter: int, newest: int) -> bool:
        behind = (newest - counter) % COUNTER_MODULUS
        return 0 < behind < COUNTER_MODULUS // 2

    def _lambdas(self, pending: _Pending) -> tuple[dict[str, float] | None, str | None]:
        if not pending.lambdas:
            return None, None
        found = [pending.lambdas.get(j) for j in range(self.layout.lambda_frames)]
        parts = [p for p in found if p is not None]
        if len(parts) != len(found) or len({p.winner for p in parts}) != 1:
            self.stats.lambdas_incomplete += 1
            return None, None
        raw = [v for p in parts for v in p.values]
        skills = self.layout.skills
        return ({s: v / LAMBDA_SCALE for s, v in zip(skills, raw)}, skills[parts[0].winner])


def received_stages(
    frames: Iterable[tuple[Frame, float]],
    layout: FrameLayout,
    *,
    stage_timeout: float = 0.5,
    assembler: StageAssembler | None = None,
) -> Iterator[ReceivedStage]:
    """Rebuild stages from (frame, arrival seconds) pairs, e.g. a log;
    incomplete stages left at the end are counted in the assembler's stats."""
    assembler = assembler or StageAssembler(layout, stage_timeout=stage_timeout)
    last = 0.0
    for frame, now in frames:
        last = now
        yield from assembler.feed(frame, now)
    assembler.expire(last + 2 * assembler.stage_timeout + 1.0)
