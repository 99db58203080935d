"""What the controller needs to know about the robot's sensors and the
person's timing, estimated from the demonstrations (pure: no I/O).

The controller (:mod:`khepera.app.control`) asks two kinds of question
that depend on the robot and the person, not on PSL:

* *Did a reading move?* A stopped robot sees something come or go (a hand
  at work, the cylinder set down) when a raw IR reading changes by more
  than its noise can. :class:`NoiseModel` is the noise, estimated from the
  differences of consecutive readings while the demonstrations' robot
  stood still (:func:`estimate_noise`).
* *How long?* How long the person's hands take (:attr:`Calibration.hand_stop_stages`),
  how long a hand at work may stay still between two movements
  (:attr:`Calibration.settle_stages`) and how long the person ever waited
  with nothing changing (:attr:`Calibration.deadlock_stages`), counted in
  the demonstrations' stops (:func:`estimate_stops`).

Method choices (not measurements, so not estimated): a reading moved when
it differs by more than :data:`MOVED_SIGMAS` standard deviations of the
difference of two readings at rest (Gaussian noise does that about once in
10^9 comparisons); the standard deviation is at least :data:`FLOOR_SD`
(the rounding of two integer readings). A model trained before these
estimates existed has none: the driver then estimates the noise itself
from the first still stages it sees (:class:`StillCalibration`), and keeps
its default stage counts.

Units: readings in raw counts (0..1023), stage counts in stages of the
demonstrations' rate.
"""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from khepera.recording import Recording

__all__ = [
    "FLOOR_SD",
    "MOVED_SIGMAS",
    "Calibration",
    "NoiseModel",
    "StillCalibration",
    "calibrate",
    "estimate_noise",
    "estimate_stops",
]

#: A reading moved when it differs from the one it is compared with by more
#: than this many standard deviations of the difference of two readings at
#: rest. A method choice: for Gaussian noise, one comparison in about 10^9
#: exceeds it by noise alone; a hand or a block in the sensors' plane moves
#: a reading by hundreds of counts.
MOVED_SIGMAS = 6.0
#: The smallest standard deviation of the difference of two integer
#: readings: the rounding of each (uniform, 1/12 count^2 each), so a
#: noise-free sensor still needs a change of a few counts.
FLOOR_SD = math.sqrt(2 / 12)
#: Reading bins for the noise estimate, raw counts (doubling widths: the
#: noise grows with the reading).
BIN_EDGES = (0, 32, 64, 128, 256, 512, 1024)
#: A bin contributes to the fit with at least this many differences.
MIN_PER_BIN = 40
#: Differences farther than this many robust standard deviations from 0 are
#: something moving (a hand, the robot), not noise: left out.
OUTLIER_SIGMAS = 5.0
#: The median absolute deviation of a Gaussian is this fraction of its
#: standard deviation.
_MAD_OF_SD = 0.6744897501960817

STOP = (0, 0)


@dataclass(frozen=True)
class NoiseModel:
    """The standard deviation of the difference of two readings of one
    sensor at rest, ``offset + slope * reading`` (counts), at least
    :data:`FLOOR_SD`."""

    offset: float
    slope: float

    def difference_sd(self, reading: float) -> float:
        return max(FLOOR_SD, self.offset + self.slope * reading)

    def margin(self, reading: float, sigmas: float = MOVED_SIGMAS) -> float:
        """How far two readings about ``reading`` may differ by noise alone."""
        return sigmas * self.difference_sd(reading)

    def moved(self, a: Sequence[float], b: Sequence[float], sigmas: float = MOVED_SIGMAS) -> bool:
        """Some reading of ``a`` differs from ``b``'s by more than the noise can."""
        return any(abs(p - q) > self.margin(max(p, q), sigmas) for p, q in zip(a, b))


@dataclass(frozen=True)
class Calibration:
    """The controller's estimates (:func:`calibrate`), as stored in a model.

    ``noise``: the readings' noise; ``hand_stop_stages``: a stop at least
    this long during which a reading moved is a hand episode;
    ``settle_stages``: a stopped robot whose readings moved less than this
    many stages ago stays stopped; ``deadlock_stages``: a predicted stop
    after this many stages stopped with nothing moving is a deadlock.
    ``how``: how each was found (method, sample sizes, the values behind
    it), for a person reading the model."""

    noise: NoiseModel
    hand_stop_stages: int
    settle_stages: int
    deadlock_stages: int
    moved_sigmas: float = MOVED_SIGMAS
    how: dict = field(default_factory=dict)

    def moved(self, a: Sequence[float], b: Sequence[float]) -> bool:
        return self.noise.moved(a, b, self.moved_sigmas)

    def margin(self, reading: float) -> float:
        return self.noise.margin(reading, self.moved_sigmas)

    def beyond(self, reading: float) -> int:
        """A limit mined from a demonstrated ``reading`` (counts): the reading
        plus the noise's margin, so the same reading again stays within it."""
        return int(reading + self.margin(reading))

    def to_dict(self) -> dict:
        return {
            "noise": asdict(self.noise),
            "hand_stop_stages": self.hand_stop_stages,
            "settle_stages": self.settle_stages,
            "deadlock_stages": self.deadlock_stages,
            "moved_sigmas": self.moved_sigmas,
            "how": self.how,
        }

    @classmethod
    def from_dict(cls, data: dict) -> Calibration:
        noise = data["noise"]
        return cls(
            NoiseModel(float(noise["offset"]), float(noise["slope"])),
            int(data["hand_stop_stages"]),
            int(data["settle_stages"]),
            int(data["deadlock_stages"]),
            float(data.get("moved_sigmas", MOVED_SIGMAS)),
            dict(data.get("how") or {}),
        )


# --- the noise ------------------------------------------------------------------------


def still_differences(
    runs: Iterable[Sequence[tuple[Sequence[int], Sequence[int]]]],
) -> list[tuple[float, float]]:
    """(reading level, difference) of every sensor for every two consecutive
    stages at which the robot stood still: the action stop at both and at
    the stage before (so neither reading was taken while the wheels came to
    rest). ``runs``: per demonstration, its stages' (action, readings)."""
    found = []
    for stages in runs:
        for k in range(1, len(stages) - 1):
            if stages[k - 1][0] == STOP and stages[k][0] == STOP and stages[k + 1][0] == STOP:
                for p, q in zip(stages[k][1], stages[k + 1][1]):
                    found.append(((p + q) / 2, float(q - p)))
    return found


def _robust_sd(differences: Sequence[float]) -> tuple[float, int]:
    """The standard deviation of zero-mean differences, robust to a minority
    of large ones (something moved): a first scale from the median absolute
    difference, then the root mean square of those within
    :data:`OUTLIER_SIGMAS` of it. Returns (sd, differences kept)."""
    first = max(FLOOR_SD, statistics.median(abs(d) for d in differences) / _MAD_OF_SD)
    kept = [d for d in differences if abs(d) <= OUTLIER_SIGMAS * first]
    if not kept:
        return first, 0
    return max(FLOOR_SD, math.sqrt(math.fsum(d * d for d in kept) / len(kept))), len(kept)


def _theil_sen(points: Sequence[tuple[float, float]]) -> tuple[float, float]:
    """(offset, slope) of a line through ``points`` (x, y): the median of the
    pairwise slopes (>= 0: the noise does not fall as the reading grows),
    then the median offset."""
    slopes = [
        (y2 - y1) / (x2 - x1)
        for i, (x1, y1) in enumerate(points)
        for x2, y2 in points[i + 1 :]
        if x2 != x1
    ]
    slope = max(0.0, statistics.median(slopes)) if slopes else 0.0
    offset = statistics.median(y - slope * x for x, y in points)
    return offset, slope


def one_level(sd: float, level: float) -> NoiseModel:
    """A noise line from one level's sd: exact there, half of it constant
    and half growing in proportion to the reading (between the two extremes
    a line ``offset + slope * reading`` with both >= 0 allows)."""
    return NoiseModel(sd / 2, sd / (2 * max(level, 1.0)))


def estimate_noise(differences: Sequence[tuple[float, float]]) -> tuple[NoiseModel, dict]:
    """The noise of the difference of two readings at rest, from
    (level, difference) pairs (:func:`still_differences`): per reading bin
    (:data:`BIN_EDGES`) with at least :data:`MIN_PER_BIN` differences a
    robust standard deviation, then a line ``offset + slope * level``
    through the bins (Theil-Sen), at least :data:`FLOOR_SD`. With one bin
    only, the line through that bin's sd at its level with half of it
    constant and half growing with the reading (:func:`one_level`).
    Returns the model and how it was found."""
    bins = []
    for low, high in itertools.pairwise(BIN_EDGES):
        inside = [d for level, d in differences if low <= level < high]
        if len(inside) >= MIN_PER_BIN:
            sd, kept = _robust_sd(inside)
            level = statistics.median(level for level, _ in differences if low <= level < high)
            bins.append(
                {"level": round(level, 1), "sd": round(sd, 3), "n": len(inside), "kept": kept}
            )
    how = {
        "method": "differences of consecutive readings while stopped; robust sd per "
        "reading bin; Theil-Sen line over the bins",
        "differences": len(differences),
        "bins": bins,
    }
    if not bins:
        return NoiseModel(FLOOR_SD, 0.0), dict(how, note="no still stages: the floor only")
    if len(bins) == 1:
        return (
            one_level(bins[0]["sd"], bins[0]["level"]),
            dict(how, note="one reading bin: half constant, half growing with the reading"),
        )
    offset, slope = _theil_sen([(b["level"], b["sd"]) for b in bins])
    return NoiseModel(max(FLOOR_SD, offset), slope), how


# --- the stops ------------------------------------------------------------------------


@dataclass
class _Stop:
    """One run of stop stages: its length and the offsets (stages from its
    first) at which a reading moved."""

    length: int
    changes: list


def _stops(stages, noise: NoiseModel, sigmas: float) -> list[_Stop]:
    """The stop runs of one demonstration between its first and last moving
    stage (the idle start and end are no wait the skill holds), each with
    where a reading moved, as the driver sees it: against the stop's second
    reading (the first was taken while the wheels came to rest: noise-free,
    it differs from the next by up to 23 counts), and after a move against
    the reading that moved."""
    moving = [k for k, (action, _) in enumerate(stages) if action != STOP]
    if not moving:
        return []
    found, k = [], moving[0]
    while k <= moving[-1]:
        if stages[k][0] != STOP:
            k += 1
            continue
        start, ref, changes = k, stages[k][1], []
        while k <= moving[-1] and stages[k][0] == STOP:
            if k == start + 1:
                ref = stages[k][1]
            elif noise.moved(stages[k][1], ref, sigmas):
                changes.append(k - start)
                ref = stages[k][1]
            k += 1
        found.append(_Stop(k - start, changes))
    return found


def _still_spells(stop: _Stop) -> list[int]:
    """Lengths of the stretches of a stop with nothing moving."""
    marks = [0] + stop.changes + [stop.length]
    return [b - a for a, b in itertools.pairwise(marks) if b > a]


def _hand_stop(hands: list[_Stop], ordinary: list[_Stop], settle: int) -> tuple[int, dict]:
    """The hand stop's stage count (:func:`estimate_stops`) from the stops
    during which a reading moved (``hands``, not empty) and those without
    (``ordinary``), with the settle wait ``settle``; and how it was found."""
    acts = [s.changes[-1] + 1 for s in hands]
    shortest = min(s.length for s in hands)
    longest_ordinary = max((s.length for s in ordinary), default=0)
    # The driver drives on only once the readings have been still for
    # the settle stages: a hand episode it sees lasts at least the
    # quickest act and the settle wait.
    reach = min(acts) + settle - 1
    if longest_ordinary < shortest:
        value = min((longest_ordinary + shortest + 1) // 2, reach)
        method = (
            "midway between the longest stop without a move and the shortest "
            "with one, at most the quickest act plus the settle wait"
        )
    else:
        value = min(acts)
        method = (
            "the stops with and without a move overlap in length: the quickest "
            "act (stop to last move)"
        )
    return max(1, value), {
        "method": method,
        "stops_with_a_move": len(hands),
        "shortest_stop_with_a_move": shortest,
        "median_stop_with_a_move": statistics.median(s.length for s in hands),
        "quickest_act": min(acts),
        "stops_without_a_move": len(ordinary),
        "longest_stop_without_a_move": longest_ordinary,
    }


def estimate_stops(
    runs: Sequence[Sequence[tuple[Sequence[int], Sequence[int]]]],
    noise: NoiseModel,
    sigmas: float = MOVED_SIGMAS,
    defaults: tuple[int, int, int] = (17, 9, 30),
) -> tuple[dict, dict]:
    """The stage counts of the stop rules from the demonstrations' stops
    (``runs`` as for :func:`still_differences`), with ``defaults``
    (hand stop, settle, deadlock) where the demonstrations show nothing:

    * ``hand_stop_stages``: where the stops during which a reading moved
      (the hands at work) and the stops without a move part by length:
      midway between the longest of the latter and the shortest of the
      former, at most the quickest act (stop to last move) plus the settle
      wait (the driver's hand stops are never shorter); if the two overlap,
      the quickest act.
    * ``settle_stages``: the longest still stretch between two moves inside
      one such stop, plus one stage: a hand at work may hold still that
      long (the grip) without being gone.
    * ``deadlock_stages``: the longest still stretch of any stop, plus one
      stage: the person never waited longer with nothing changing.

    Returns ({name: value}, {name: how})."""
    stops = [stop for stages in runs for stop in _stops(stages, noise, sigmas)]
    hands = [s for s in stops if s.changes]
    ordinary = [s for s in stops if not s.changes]
    values, how = {}, {}
    hand_default, settle_default, deadlock_default = defaults
    if hands:
        gaps = [b - a for s in hands for a, b in zip(s.changes, s.changes[1:])]
        if gaps:
            values["settle_stages"] = max(gaps) + 1
            how["settle_stages"] = {
                "method": "longest still stretch between two moves of one stop, plus one",
                "gaps": len(gaps),
                "longest_gap": max(gaps),
            }
        settle = values.get("settle_stages", settle_default)
        values["hand_stop_stages"], how["hand_stop_stages"] = _hand_stop(hands, ordinary, settle)
    if stops:
        spells = [n for s in stops for n in _still_spells(s)]
        values["deadlock_stages"] = max(spells) + 1
        how["deadlock_stages"] = {
            "method": "longest still stretch of any stop, plus one",
            "stops": len(stops),
            "longest_still": max(spells),
        }
    for name, default in (
        ("hand_stop_stages", hand_default),
        ("settle_stages", settle_default),
        ("deadlock_stages", deadlock_default),
    ):
        if name not in values:
            values[name] = default
            how[name] = {
                "method": "default: the demonstrations show no such stop",
                "value": default,
            }
    return values, how


def calibrate(
    runs: Iterable[Iterable[tuple[Sequence[int], Sequence[int]]]],
    defaults: tuple[int, int, int] = (17, 9, 30),
) -> Calibration:
    """Every estimate from the demonstrations: ``runs``, per demonstration,
    its stages' (action, readings) (e.g. ``[(tuple(s.action),
    tuple(s.proximity)) for s in recording.stages]``)."""
    runs = [list(stages) for stages in runs]
    noise, noise_how = estimate_noise(still_differences(runs))
    values, how = estimate_stops(runs, noise, MOVED_SIGMAS, defaults)
    how = {
        "noise": noise_how,
        **how,
        "moved_sigmas": "a method choice: a change beyond what Gaussian noise gives "
        "once in 10^9 comparisons",
        "stages": sum(len(r) for r in runs),
        "demonstrations": len(runs),
    }
    return Calibration(
        noise,
        values["hand_stop_stages"],
        values["settle_stages"],
        values["deadlock_stages"],
        MOVED_SIGMAS,
        how,
    )


def runs_of(recordings: Iterable[Recording]) -> list[list[tuple[tuple[int, ...], tuple[int, ...]]]]:
    """Each recording's stages as (action, readings) pairs."""
    return [[(tuple(s.action), tuple(s.proximity)) for s in r.stages] for r in recordings]


# --- the robot's own still readings ---------------------------------------------------


class StillCalibration:
    """The noise estimated at drive time (for a model without a
    :class:`Calibration` the only estimate; with one, a check that the
    robot is no noisier than its demonstrations were): from the first
    :attr:`needed` pairs of
    consecutive still stages (the robot stopped at both and the stage
    before, as :func:`still_differences` takes them). Until then
    :attr:`noise` is None (the caller judges changes by the levels). The
    robust standard deviation over all sensors, at their median level
    (:func:`one_level`). With ``reference`` (the demonstrations' noise), the
    robust sd of the differences in units of the reference's, and the
    reference scaled by it when above 1 (the robot is noisier now than when
    it was taught), else the reference itself."""

    def __init__(self, needed: int = 10, reference: NoiseModel | None = None):
        self.needed = int(needed)
        self.reference = reference
        self.noise: NoiseModel | None = None
        self._pairs: list[tuple[float, float]] = []
        self._last: tuple | None = None
        self._stopped = 0

    def push(self, action: Sequence[int], readings: Sequence[int]) -> None:
        if self.noise is not None:
            return
        stopped = tuple(action) == STOP
        if stopped and self._stopped >= 2 and self._last is not None:
            self._pairs += [((p + q) / 2, float(q - p)) for p, q in zip(self._last, readings)]
            if len(self._pairs) >= self.needed * len(readings):
                if self.reference is not None:
                    scale, _ = _robust_sd(
                        [d / self.reference.difference_sd(level) for level, d in self._pairs]
                    )
                    scale = max(1.0, scale)
                    self.noise = NoiseModel(
                        self.reference.offset * scale, self.reference.slope * scale
                    )
                else:
                    sd, _ = _robust_sd([d for _, d in self._pairs])
                    self.noise = one_level(sd, statistics.median(lv for lv, _ in self._pairs))
        self._stopped = self._stopped + 1 if stopped else 0
        self._last = tuple(readings)
