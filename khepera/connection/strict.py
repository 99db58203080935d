"""Strict mode's agreement of the copies of a reading (a base of
:class:`khepera.connection.Connection`)."""

from __future__ import annotations

import logging
import math

from khepera import protocol as p
from khepera.connection.rules import (
    COUNTER_GAP_SLACK_S,
    COUNTER_PULSES_PER_S,
    _reachable,
)
from khepera.errors import (
    ProtocolError,
)
from khepera.connection.reading import _LineReader

log = logging.getLogger("khepera.robot")


class _StrictAgreement(_LineReader):
    """Strict mode's half of :class:`~khepera.connection.Connection`; the
    attributes are the connection's (set in its ``__init__``)."""

    strict_copies: int
    name: str
    _last_counters: tuple[float, p.Position] | None
    _implausible: tuple[float, p.Position] | None
    _reset_pending: bool
    _reapplying: bool

    def _agree(
        self,
        sent: list[p.Command],
        first: list[int],
        sent_now: list[int],
        resend: list[int],
        replies: list[p.Reply | None],
        failures: list[ProtocolError | None],
    ) -> list[int]:
        """Strict mode: the indices to send again after an attempt.

        A reading is taken when all its copies, sent back to back in this
        attempt, arrived intact and are identical; otherwise all its copies
        are sent again, together. Copies read back to back usually hold one
        sensor sample (sensors refresh every 20 ms); copies from different
        attempts often hold two, so they are never mixed."""
        sent_now_set = set(sent_now)
        again = set(resend)
        copies = self.strict_copies
        for index in first:
            group = range(index, index + copies)
            if not (index + copies <= len(sent) and all(sent[i] is sent[index] for i in group)):
                continue  # not a copied reading
            if index not in sent_now_set:
                continue  # taken in an earlier attempt
            values = [reply for i in group if (reply := replies[i]) is not None]
            agreed = self._agreed(sent[index], values) if len(values) == copies else None
            if agreed is not None:
                for i in group:
                    replies[i] = agreed
                    again.discard(i)
                continue
            if len(set(map(repr, values))) > 1:
                self.stats.disagreements += 1
                error = ProtocolError(
                    f"the {copies} reads of {sent[index]} never all agreed (last: "
                    f"{', '.join(map(str, values))})",
                    command=sent[index].encode(),
                    port=self.name,
                )
                for i in group:
                    failures[i] = error
            for i in group:
                replies[i] = None
                again.add(i)
        return sorted(again)

    def _agreed(self, command: p.Command, values: list[p.Reply]) -> p.Reply | None:
        """The value all intact copies of ``command`` agree on, or None.

        Readings are held between refreshes, so their copies must be
        identical. The position counters (``H``) count encoder pulses as
        the wheels turn, so copies read back to back may differ by the
        motion in between: they must be monotonic per wheel, spread by no
        more than the top speed allows over the copies' time on the wire,
        and two neighbouring copies must be identical (their value is
        taken). A lost digit (a factor of ten) or a changed one in a single
        copy fails this; only the same damage in two copies would pass."""
        if command.letter != "H":
            return values[0] if all(v == values[0] for v in values) else None
        counters = [v for v in values if isinstance(v, p.Position)]
        if len(counters) != len(values):
            return None
        gap = (
            self.wire_time(len(command.encode()) + p.max_reply_length(command))
            + COUNTER_GAP_SLACK_S
        )
        spread = math.ceil(COUNTER_PULSES_PER_S * gap) * (len(counters) - 1)
        for wheel in ("left", "right"):
            counts = [getattr(v, wheel) for v in counters]
            steps = [b - a for a, b in zip(counts, counts[1:])]
            if not (all(s >= 0 for s in steps) or all(s <= 0 for s in steps)):
                return None
            if abs(counts[-1] - counts[0]) > spread:
                return None
        pair = next((a for a, b in zip(counters, counters[1:]) if a == b), None)
        if pair is None:
            return None
        # Plausibility against the last counters strict mode took: a wheel
        # cannot count faster than the top speed. This is what catches the
        # same digit lost in every copy (299918 read as 29918 three times:
        # a run of equal digits gives the same damage from each of them).
        now = self._now
        if self._last_counters is not None and not _reachable(
            self._last_counters, (now, pair), spread
        ):
            # Two attempts in a row whose copies agree, and agree with each
            # other over the time between them, but not with the counters
            # taken before: those are stale (a reset whose banner was lost
            # on the wire zeroed the counters), not the new copies damaged,
            # which would need the same damage in six copies. Without this,
            # strict mode would refuse the robot's counters for ever.
            candidate, self._implausible = self._implausible, (now, pair)
            if candidate is None or not _reachable(candidate, (now, pair), spread):
                return None
            log.warning(
                "%s: the position counters jumped from %s to %s (a reset whose "
                "banner was lost?); taking the new counters and re-applying the "
                "settings",
                self.name,
                self._last_counters[1],
                pair,
            )
            self.stats.counter_jumps += 1
            # Treated as the reset it most likely was: re-applying settings
            # the robot still has costs a batch; not re-applying ones it
            # lost leaves it running with its power-on gains.
            self._reset_pending = not self._reapplying
        self._implausible = None
        self._last_counters = (now, pair)
        return pair
