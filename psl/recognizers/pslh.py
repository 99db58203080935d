"""PSLH-Comparison (eq. 4 and Algorithm 3 of the paper): how well the
hypothesis activations of the window match each skill's, in one library H
trained on every skill; and :func:`activation_counts`, the skills' profiles."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from psl.learner import PSL
from psl.recognizers.base import (
    Event,
    RecognizerError,
    Ring,
    Skill,
    _best_correct_ids,
    _check_demos,
    _check_nu,
    _checked_reads,
    _field,
    _library_from_dict,
    _new_library,
    _normalized_rows,
    _Windowed,
)


class PSLHComparison(_Windowed):
    """PSLH-Comparison, eq. 4 and Algorithm 3: hypothesis activation match.

    One PSL library H is trained on the demonstrations of every skill. At
    position i of a sequence, b(i) is the best correct hypothesis: among the
    hypotheses matching the history before e_i whose head is e_i, the
    longest, then most confident, then most recently updated
    (``tracker.best_correct``); None when there is none.

    - a_beta(h) = (positions of beta's demonstrations with b(i) = h) / N_beta,
      N_beta the number of all positions (events) of beta's demonstrations;
    - a_t(h) = (positions of the window with b(i) = h) / nu;
    - raw lambda_beta(t) = sum_h min(a_beta(h), a_t(h)) / sum_h a_t(h), and 0
      when no position of the window has a b.

    Positions with no b count in both denominators (N_beta and nu), as
    Algorithm 3 divides by the length of the range whatever happened in it:
    a skill whose demonstrations are often unexplained by H has smaller
    shares. The window share divides by nu also while fewer than nu events
    have been seen (as eq. 2), which keeps the update O(1).

    Incremental and exact: with c_h the window count of h, B the number of
    window positions with a b and n_beta(h) the demonstration count,
    lambda_beta = S_beta / (N_beta * B) with the integer
    S_beta = sum_h min(nu * n_beta(h), N_beta * c_h). An event changes one
    c_h up and at most one down, so S_beta changes in at most two terms:
    O(1) work per event and skill, independent of nu and |H|.

    Parameters
    ----------
    library : psl.PSL
        The library H, only read.
    activations : {skill: {hypothesis id: count}}
        n_beta(h), how often b(i) = h over beta's demonstrations.
    positions : {skill: int}
        N_beta, the number of positions (events) of beta's demonstrations.
    nu : int
        Window length in events.
    """

    kind = "pslh"

    def __init__(
        self,
        library: PSL,
        activations: Mapping[Skill, Mapping[int, int]],
        positions: Mapping[Skill, int],
        *,
        nu: int,
    ):
        super().__init__(activations)
        self.nu = _check_nu(nu)
        if set(positions) != set(activations):
            raise RecognizerError(
                "PSLH needs the position count of exactly the skills it has activations for"
            )
        ids = range(len(library))  # a library's ids are 0..|H|-1 (creation order)
        for skill in self._skills:
            n = positions[skill]
            counts = activations[skill]
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise RecognizerError(
                    f"skill {skill!r} must have a positive number of "
                    f"demonstration positions, got {n!r}"
                )
            if any(isinstance(c, bool) or not isinstance(c, int) or c < 1 for c in counts.values()):
                raise RecognizerError(
                    f"activation counts of skill {skill!r} must be positive integers"
                )
            if sum(counts.values()) > n:
                raise RecognizerError(
                    f"skill {skill!r} has more activations ({sum(counts.values())}) "
                    f"than demonstration positions ({n})"
                )
            unknown = {h for h in counts if h not in ids}
            if unknown:
                raise RecognizerError(
                    f"activations of skill {skill!r} name hypotheses "
                    f"{sorted(unknown)[:5]} that are not in the library"
                )
        self._setup(
            library,
            {skill: dict(activations[skill]) for skill in self._skills},
            {skill: positions[skill] for skill in self._skills},
        )

    def _setup(
        self, library: PSL, activations: dict[Skill, dict[int, int]], positions: dict[Skill, int]
    ) -> None:
        """The state of a recognizer of window ``self.nu`` from checked
        arguments (the constructor's own copies)."""
        self._library = library
        self._activations = activations
        self._positions = positions
        # Per hypothesis id: the (skill index, nu * n_beta(h), N_beta) of every
        # skill that activated it, so an update touches only those skills.
        self._targets: dict[int, list[tuple[int, int, int]]] = {}
        for index, skill in enumerate(self._skills):
            n = self._positions[skill]
            for hypothesis_id, count in self._activations[skill].items():
                self._targets.setdefault(hypothesis_id, []).append((index, self.nu * count, n))
        self._tracker = library.tracker()
        self.reset()

    @classmethod
    def train(
        cls,
        demos: Mapping[Skill, Iterable[Sequence[Event]]],
        *,
        nu: int,
        counting: str = "paper",
        max_length: int | None = None,
        unlabeled: Iterable[Sequence[Event]] = (),
    ) -> PSLHComparison:
        """Train H on every skill's demonstrations (and on ``unlabeled``
        sequences, e.g. whole-task runs, which shape H but count for no skill),
        then count b(i) over each skill's demonstrations."""
        _check_nu(nu)
        demos = _check_demos(demos)
        extra = [list(sequence) for sequence in unlabeled]
        library = _new_library(counting, max_length)
        library.fit([s for sequences in demos.values() for s in sequences] + extra)
        activations, positions = activation_counts(library, demos)
        return cls(library, activations, positions, nu=nu)

    def with_nu(self, nu: int) -> PSLHComparison:
        """The same trained state with window ``nu`` (events): what the
        constructor makes of :meth:`_arguments` and ``nu``, without checking
        again the counts it checked here (choosing nu makes a copy per
        candidate and validation run setting: the checks walk every count)."""
        _check_nu(nu)
        copy = object.__new__(type(self))
        copy._skills = self._skills
        copy.nu = nu
        copy._setup(
            self._library,
            {skill: dict(counts) for skill, counts in self._activations.items()},
            dict(self._positions),
        )
        return copy

    @property
    def library(self) -> PSL:
        """The shared library H."""
        return self._library

    @property
    def activations(self) -> dict[Skill, dict[int, int]]:
        """n_beta(h): per skill, hypothesis id -> count of b(i) = h."""
        return {skill: dict(counts) for skill, counts in self._activations.items()}

    @property
    def positions(self) -> dict[Skill, int]:
        """N_beta: per skill, the number of positions of its demonstrations."""
        return dict(self._positions)

    def _arguments(self) -> tuple[tuple[Any, ...], dict[str, Any]]:
        return (self._library, self._activations, self._positions), {}

    def reset(self) -> None:
        self._tracker.reset()
        self._ring = Ring(self.nu)
        self._window_counts: dict[int, int] = {}
        self._explained = 0  # B: window positions with a b
        self._sums = [0] * len(self._skills)  # S_beta, exact integers

    def _change(self, hypothesis_id: int, step: int) -> None:
        before = self._window_counts.get(hypothesis_id, 0)
        after = before + step
        if after:
            self._window_counts[hypothesis_id] = after
        else:
            del self._window_counts[hypothesis_id]
        for index, demo_term, n in self._targets.get(hypothesis_id, ()):
            self._sums[index] += min(demo_term, n * after) - min(demo_term, n * before)

    def update_one(self, event: Event) -> None:
        best = self._tracker.best_correct(event)
        self._tracker.push(event)
        # A position with no b enters the ring as -1 (None means an empty slot).
        leaving = self._ring.push(-1 if best is None else best.id)
        if leaving is not None and leaving >= 0:
            self._change(leaving, -1)
            self._explained -= 1
        if best is not None:
            self._change(best.id, +1)
            self._explained += 1

    def raw_lambdas(self) -> dict[Skill, float]:
        if self._explained == 0:
            return {skill: 0.0 for skill in self._skills}
        return {
            skill: total / (self._positions[skill] * self._explained)
            for skill, total in zip(self._skills, self._sums)
        }

    def evidence(self, sequence: Iterable[Event]) -> np.ndarray:
        """b(i) at every event of ``sequence``: the id of the best correct
        hypothesis, -1 where there is none (an int array). It does not
        depend on nu. Resets the recognizer."""
        self.reset()
        ids = _best_correct_ids(self._tracker, sequence)
        self.reset()
        return ids

    def trace_evidence(
        self, evidence: np.ndarray, read: Sequence[bool] | None = None
    ) -> np.ndarray:
        """:meth:`trace` from b(i) (:meth:`evidence`), bit for bit, for every
        event at once instead of one ring update each.

        The same integers as the online update: S_beta = sum_h min(nu *
        n_beta(h), N_beta * c_h) changes, when one window count c_h goes
        from c to c', by min(nu n, N c') - min(nu n, N c), whatever the
        order of the changes (S is a function of the counts). An event
        at position p with b = h raises c_h to the number of h in (p - nu,
        p]; it leaves at p + nu, lowering c_h from the number of h in [p,
        p + nu - 1]. Those counts come from the sorted positions of each
        id. Then lambda = S_beta / (N_beta * B) as the same float
        division of exact integers (every one below 2**53), normalized with
        math.fsum row by row as :func:`normalized` does."""
        ids = np.asarray(evidence, dtype=np.int64)
        length, nu, count = len(ids), self.nu, len(self._skills)
        where = np.flatnonzero(ids >= 0)
        present, group = np.unique(ids[where], return_inverse=True)
        group = group.reshape(-1)
        # nu * n_beta(h) for every id of the sequence (0: beta never had h).
        demo_terms = np.array(
            [
                [nu * self._activations[skill].get(h, 0) for skill in self._skills]
                for h in present.tolist()
            ],
            dtype=np.int64,
        ).reshape(-1, count)
        totals = np.array([self._positions[skill] for skill in self._skills], dtype=np.int64)
        # Occurrences sorted by (id, position): one key per occurrence, the
        # ids spaced wider than any position +- nu so windows stay in a group.
        spacing = length + nu + 1
        order = np.argsort(group, kind="stable")
        keys = group[order] * spacing + where[order]
        rank = np.arange(len(keys))
        entering = rank + 1 - np.searchsorted(keys, keys - nu, side="right")
        leaving = np.searchsorted(keys, keys + nu - 1, side="right") - rank
        terms = demo_terms[group[order]]

        def step(after: np.ndarray, before: np.ndarray) -> np.ndarray:
            change: np.ndarray = np.minimum(terms, totals * after[:, None]) - np.minimum(
                terms, totals * before[:, None]
            )
            return change

        # Row ``length`` collects the leavings after the end (discarded).
        changes = np.zeros((length + 1, count), dtype=np.int64)
        changes[where[order]] += step(entering, entering - 1)
        changes[np.minimum(where[order] + nu, length)] += step(leaving - 1, leaving)
        sums = np.cumsum(changes[:length], axis=0)
        explained = (ids >= 0).astype(np.int64)
        arrivals = explained.copy()
        if length > nu:
            arrivals[nu:] -= explained[:-nu]
        window = np.cumsum(arrivals)  # B after each event
        if read is not None:
            chosen = np.asarray(_checked_reads(read, length), dtype=bool)
            sums, window = sums[chosen], window[chosen]
        denominators = totals * window[:, None]
        raw = np.zeros(sums.shape)
        explaining = window > 0
        raw[explaining] = sums[explaining] / denominators[explaining]
        return _normalized_rows(raw)

    def _state(self) -> dict[str, Any]:
        return {
            "nu": self.nu,
            "library": self._library.to_dict(),
            "positions": [self._positions[skill] for skill in self._skills],
            "activations": [
                sorted([hid, count] for hid, count in self._activations[skill].items())
                for skill in self._skills
            ],
        }

    @classmethod
    def from_dict(cls, state: Mapping[str, Any]) -> PSLHComparison:
        skills = cls._check_header(state)
        nu = _field(state, "nu", int, "pslh state")
        library = _library_from_dict(state.get("library"), "pslh state")
        positions = _field(state, "positions", list, "pslh state")
        activations = _field(state, "activations", list, "pslh state")
        if len(positions) != len(skills) or len(activations) != len(skills):
            raise RecognizerError("pslh state must hold positions and activations for every skill")
        counts: dict[Skill, dict[int, int]] = {}
        for skill, pairs in zip(skills, activations):
            if not isinstance(pairs, list) or not all(
                isinstance(p, list) and len(p) == 2 and all(isinstance(v, int) for v in p)
                for p in pairs
            ):
                raise RecognizerError(
                    f"pslh activations of skill {skill!r} must be a list of "
                    "[hypothesis id, count] pairs of integers"
                )
            counts[skill] = {hid: count for hid, count in pairs}
        return cls(library, counts, dict(zip(skills, positions)), nu=nu)


def activation_counts(
    library: PSL, demos: Mapping[Skill, Iterable[Sequence[Event]]]
) -> tuple[dict[Skill, dict[int, int]], dict[Skill, int]]:
    """n_beta(h) and N_beta of PSLH: how often each hypothesis is the best
    correct one b(i) over each skill's demonstrations (history reset between
    demonstrations), and how many positions those demonstrations have."""
    tracker = library.tracker()
    activations: dict[Skill, dict[int, int]] = {}
    positions: dict[Skill, int] = {}
    for skill, sequences in demos.items():
        counts: dict[int, int] = {}
        n = 0
        for sequence in sequences:
            tracker.reset()
            found = tracker.best_correct_ids(sequence)
            for best in found:
                if best is not None:
                    counts[best] = counts.get(best, 0) + 1
            n += len(found)
        activations[skill] = counts
        positions[skill] = n
    tracker.reset()
    return activations, positions
