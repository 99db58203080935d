"""The conformance check every recognizer passes, in the manner of river's
``check_estimator``.

:func:`check_recognizer` takes a factory of trained recognizers (each call a
fresh one, in the state a newly loaded model is in) and a short event
sequence, and checks the properties the online interface promises
(:class:`~psl.recognizers.base.Recognizer`):

- ``lambdas``: a distribution over ``skills`` before and after every event:
  one value per skill, each finite and in [0, 1], summing to 1 (within
  1e-9);
- ``reset``: after a sequence, ``reset()`` makes the recognizer equal to a
  fresh one: the same lambdas on the same following events;
- ``to_dict``: ``to_dict()`` is JSON (no NaN), loads back through JSON to a
  recognizer with the same ``to_dict()`` and the same lambdas on the same
  events, and does not depend on the events observed;
- ``trace``: ``trace(events)`` equals a loop of ``update_one`` reading
  ``lambdas()`` after every event, read wherever ``read_after`` says,
  whatever the recognizer saw before (trace resets), and reading lambdas
  changes nothing;
- ``trace_evidence``: ``trace_evidence(evidence(events), read)`` equals
  ``trace`` bit for bit;
- copies: ``with_nu(nu)`` of its own ``nu`` and ``with_parameters()`` with
  no change (where the recognizer has them) give the same lambdas.

Lambdas are compared exactly: each of these paths runs the same arithmetic
on the same numbers, so any difference is a bug, not rounding. A failure
raises AssertionError naming the recognizer and the property, e.g.
``PSLEComparison fails 'reset() equals a fresh recognizer': ...``.

>>> from psl.recognizers import PSLEComparison
>>> demos = {"ab": ["ABABABAB"], "cd": ["CDCDCDCD"]}
>>> check_recognizer(lambda: PSLEComparison.train(demos, nu=4), "ABABCDCDAB")
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from psl.recognizers.base import Event, Recognizer, _Windowed

Factory = Callable[[], Recognizer]
Loader = Callable[[Mapping[str, Any]], Recognizer]

#: How far from 1 a sum of lambdas may be (fsum of values each rounded once).
SUM_TOLERANCE = 1e-9


def check_recognizer(
    make: Factory,
    events: Sequence[Event],
    *,
    load: Loader | None = None,
    read_after: Callable[[Event], bool] | None = None,
) -> None:
    """Run every check on recognizers from ``make()`` over ``events``.

    ``load`` turns a ``to_dict()`` state back into a recognizer (default:
    the class's ``from_dict``; AANN needs its featurizer passed, so give
    ``lambda state: AANNComparison.from_dict(state, featurize=...)``).
    ``read_after`` picks the events a partial trace reads after (default:
    every other distinct event). Raises AssertionError naming the first
    property that fails.
    """
    events = list(events)
    for check in CHECKS:
        check(make, events, load=load, read_after=read_after)


def _fail(recognizer: Recognizer, prop: str, detail: str) -> None:
    raise AssertionError(f"{type(recognizer).__name__} fails {prop!r}: {detail}")


def _row(recognizer: Recognizer) -> list[float]:
    current = recognizer.lambdas()
    return [current[skill] for skill in recognizer.skills]


def _rows_after_each(recognizer: Recognizer, events: Sequence[Event]) -> list[list[float]]:
    """lambdas (in skill order) after every event fed by ``update_one``."""
    rows = []
    for event in events:
        recognizer.update_one(event)
        rows.append(_row(recognizer))
    return rows


def _first_difference(
    got: Sequence[Sequence[float]], expected: Sequence[Sequence[float]]
) -> str | None:
    """Where two lists of lambda rows first differ (None: they are equal)."""
    if len(got) != len(expected):
        return f"{len(got)} readings, expected {len(expected)}"
    for index, (a, b) in enumerate(zip(got, expected)):
        if list(a) != list(b):
            return f"at reading {index}: {list(a)} instead of {list(b)}"
    return None


def check_lambdas_are_a_distribution(make: Factory, events: Sequence[Event], **_: Any) -> None:
    """Before and after every event: one finite lambda in [0, 1] per skill,
    summing to 1."""
    prop = "lambdas are a distribution over the skills"
    recognizer = make()
    skills = tuple(recognizer.skills)
    for position in range(len(events) + 1):
        if position:
            recognizer.update_one(events[position - 1])
        where = f"after {position} events"
        current = recognizer.lambdas()
        if tuple(current) != skills:
            _fail(
                recognizer,
                prop,
                f"{where}, lambdas name {list(current)}, the skills are {list(skills)}",
            )
        for skill, value in current.items():
            if not (isinstance(value, float) and math.isfinite(value) and 0.0 <= value <= 1.0):
                _fail(recognizer, prop, f"{where}, lambda of {skill!r} is {value!r}")
        total = math.fsum(current.values())
        if abs(total - 1.0) > SUM_TOLERANCE:
            _fail(recognizer, prop, f"{where}, lambdas sum to {total!r}")


def check_reset_equals_fresh(make: Factory, events: Sequence[Event], **_: Any) -> None:
    """After ``events`` and ``reset()``, the same lambdas as a fresh
    recognizer, at once and after each of ``events`` again."""
    prop = "reset() equals a fresh recognizer"
    used, fresh = make(), make()
    _rows_after_each(used, events)
    used.reset()
    if _row(used) != _row(fresh):
        _fail(used, prop, f"right after reset, lambdas {_row(used)}, a fresh one's {_row(fresh)}")
    difference = _first_difference(_rows_after_each(used, events), _rows_after_each(fresh, events))
    if difference:
        _fail(used, prop, f"after {len(events)} events and reset, {difference} (a fresh one's)")


def check_round_trip(
    make: Factory, events: Sequence[Event], *, load: Loader | None = None, **_: Any
) -> None:
    """to_dict() is JSON, does not depend on the events seen, and loads back
    to an equal recognizer."""
    prop = "to_dict()/from_dict() round-trips"
    recognizer = make()
    state = recognizer.to_dict()
    try:
        text = json.dumps(state, allow_nan=False)
    except (TypeError, ValueError) as error:
        _fail(recognizer, prop, f"to_dict() is not JSON ({error})")
    _rows_after_each(recognizer, events)
    if recognizer.to_dict() != state:
        _fail(
            recognizer,
            prop,
            f"to_dict() changed after {len(events)} events; it must save the trained state only",
        )
    loader = load if load is not None else type(recognizer).from_dict
    loaded = loader(json.loads(text))
    if loaded.to_dict() != state:
        _fail(recognizer, prop, "the loaded recognizer's to_dict() differs from the saved one")
    if tuple(loaded.skills) != tuple(recognizer.skills):
        _fail(
            recognizer,
            prop,
            f"the loaded recognizer has skills {list(loaded.skills)}, "
            f"the saved one {list(recognizer.skills)}",
        )
    difference = _first_difference(
        _rows_after_each(loaded, events), _rows_after_each(make(), events)
    )
    if difference:
        _fail(recognizer, prop, f"the loaded recognizer's lambdas differ {difference}")


def _default_reads(events: Sequence[Event]) -> Callable[[Event], bool]:
    chosen = set(list(dict.fromkeys(events))[::2])
    return lambda event: event in chosen


def check_trace_equals_updates(
    make: Factory,
    events: Sequence[Event],
    *,
    read_after: Callable[[Event], bool] | None = None,
    **_: Any,
) -> None:
    """trace(events) is the loop of update_one, read after every event (or
    where ``read_after`` says), from a reset whatever came before."""
    prop = "trace() equals a loop of update_one()"
    expected = _rows_after_each(make(), events)
    recognizer = make()
    _rows_after_each(recognizer, events)  # trace must reset first
    full = recognizer.trace(events)
    skills = len(recognizer.skills)
    if not (isinstance(full, np.ndarray) and full.shape == (len(events), skills)):
        _fail(
            recognizer,
            prop,
            f"trace() gave {getattr(full, 'shape', type(full).__name__)}, "
            f"expected an array of shape {(len(events), skills)}",
        )
    difference = _first_difference(full.tolist(), expected)
    if difference:
        _fail(recognizer, prop, f"reading after every event, {difference}")
    reads = read_after or _default_reads(events)
    partial = recognizer.trace(events, read_after=reads)
    wanted = [row for row, event in zip(expected, events) if reads(event)]
    difference = _first_difference(np.asarray(partial).reshape(-1, skills).tolist(), wanted)
    if difference:
        _fail(recognizer, prop, f"reading after some events, {difference}")


def check_trace_evidence_equals_trace(
    make: Factory,
    events: Sequence[Event],
    *,
    read_after: Callable[[Event], bool] | None = None,
    **_: Any,
) -> None:
    """trace_evidence(evidence(events), read) is trace(events, ...) bit for bit."""
    prop = "trace_evidence(evidence()) equals trace()"
    recognizer = make()
    reads = read_after or _default_reads(events)
    for read in (None, [reads(event) for event in events]):
        expected = make().trace(events, read_after=None if read is None else reads)
        _rows_after_each(recognizer, events)  # evidence must reset first
        got = recognizer.trace_evidence(recognizer.evidence(events), read)
        difference = _first_difference(
            np.asarray(got).reshape(-1, len(recognizer.skills)).tolist(), expected.tolist()
        )
        if difference:
            which = "every event" if read is None else "some events"
            _fail(recognizer, prop, f"reading after {which}, {difference}")


def check_copies(make: Factory, events: Sequence[Event], **_: Any) -> None:
    """with_nu(its own nu) and with_parameters() with no change are equal
    to the recognizer they copy."""
    prop = "an unchanged copy equals the original"
    recognizer = make()
    copies = []
    if isinstance(recognizer, _Windowed):
        copies.append(("with_nu", recognizer.with_nu(recognizer.nu)))
    if hasattr(recognizer, "with_parameters"):
        copies.append(("with_parameters", recognizer.with_parameters()))
    if not copies:
        return
    expected = _rows_after_each(recognizer, events)
    for name, copy in copies:
        difference = _first_difference(_rows_after_each(copy, events), expected)
        if difference:
            _fail(recognizer, prop, f"{name}() {difference}")


#: Every check, in the order :func:`check_recognizer` runs them.
CHECKS = (
    check_lambdas_are_a_distribution,
    check_reset_equals_fresh,
    check_round_trip,
    check_trace_equals_updates,
    check_trace_evidence_equals_trace,
    check_copies,
)
