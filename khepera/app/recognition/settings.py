"""Each recognizer's settings chosen on the validation runs: the windows
(nu), PSLE's cap, the Bayes and PSLH filters' parameters (for
:func:`khepera.app.recognition.training.train_model`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np

from khepera.errors import ModelError
from khepera.events import is_observation
from khepera.app.recognition.model import DEFAULT_NU_STAGES, EVENTS_PER_STAGE
from psl import recognizers as rec
from psl.evaluation import Choice, choose, minimize_compass

#: The kinds with a window nu (:meth:`with_nu`).
_WindowedKind = rec.PSLEComparison | rec.PSLHComparison | rec.AANNComparison
#: The Bayes filter's parameters searched on the validation runs. The grid
#: is kept as it was: ``khepera drive``'s gate uses the filter's choice
#: (docs/control.md) and was built on it. Its choice often lies on an edge
#: of the grid, which the model records (``at_grid_edge``); the lag-free
#: recognizer whose parameters are not at an edge is the PSLH filter.
BAYES_SWITCH_CANDIDATES = (0.001, 0.003, 0.01, 0.03)
BAYES_TEMPERING_CANDIDATES = (0.25, 0.5, 1.0)
#: The PSLH filter's parameters. The switch probability needs no search: it
#: is the rate at which the validation runs' marks change skill, per event
#: (the maximum-likelihood estimate of the sticky chain's transition
#: probability). The tempering is searched on the validation runs: compass
#: search over log2 of it (unbounded), from 0.5, a step of one octave halved
#: down to 1/16. The pseudo count is Laplace's 1, not searched.
FILTER_TEMPERING_START = (-1.0,)
FILTER_TEMPERING_STEP = (1.0,)


def _evidence(
    recognizer: rec.Recognizer, runs: Sequence[tuple[list, np.ndarray]]
) -> list[tuple[object, list[bool], np.ndarray]]:
    """(evidence, reads, template) of every validation run: what the
    recognizer's trained state draws from the run, computed once and shared
    by every window or parameter candidate (``rec.Recognizer.evidence``)."""
    return [
        (recognizer.evidence(events), [is_observation(e) for e in events], lam_template)
        for events, lam_template in runs
    ]


def _validation_error(
    recognizer: rec.Recognizer, passes: Sequence[tuple[object, list[bool], np.ndarray]]
) -> float:
    """The mean over the validation runs of the mean |lambda - template|,
    the recognizer read after each observation (its trace from the runs'
    :func:`_evidence`, the same as its trace of the runs' events)."""
    errors = []
    for evidence, reads, lam_template in passes:
        trace = recognizer.trace_evidence(evidence, reads)
        errors.append(float(np.nanmean(np.abs(trace - lam_template))))
    return float(np.mean(errors))


def _psle_validation_errors(
    psle: rec.PSLEComparison, nu_candidates: Sequence[int], runs: Sequence[tuple[list, np.ndarray]]
) -> dict[int, list[float]]:
    """PSLE's error on each validation run (as :func:`_validation_error`
    averages them) at every window of ``nu_candidates`` (stages), from one
    pass of its predictions over each run (Delta does not depend on nu)."""
    passes = []
    for events, lam_template in runs:
        read = np.fromiter((is_observation(e) for e in events), dtype=bool, count=len(events))
        passes.append((psle.right_predictions(events), read, lam_template))
    return {
        nu: [
            float(
                np.nanmean(
                    np.abs(
                        rec.PSLEComparison.windowed_trace(right, nu * EVENTS_PER_STAGE, read)
                        - lam_template
                    )
                )
            )
            for right, read, lam_template in passes
        ]
        for nu in nu_candidates
    }


def switch_rate(runs: Sequence[tuple[list, np.ndarray]]) -> float | None:
    """How often the marked skill changes, per event, over validation
    ``runs`` ((events, template) pairs): the number of changes of the
    template's leading skill (a stage marked with two skills keeps the one
    that led before it; excluded stages are skipped) divided by the number
    of events. None when there are no events; at least one change is
    counted, so the rate is never 0."""
    changes, events = 0, 0
    for sequence, lam in runs:
        leading = None
        for row in np.asarray(lam, dtype=float):
            if np.isnan(row).any():
                continue
            top = set(np.flatnonzero(row == row.max()).tolist())
            if leading is None or leading not in top:
                changes += leading is not None
                leading = min(top)
        events += len(sequence)
    if events == 0:
        return None
    return min(max(changes, 1) / events, 0.5)


def _choose_settings(
    method: str,
    recognizer: rec.Recognizer,
    runs,
    nu_candidates,
    say,
    psle_caps,
    psle_run_score: str,
) -> tuple[rec.Recognizer, int | None, dict]:
    """Step two of :func:`_train_recognizers` for one method: its window
    (stages) or the filter's parameters chosen on the validation ``runs``
    (the defaults without any). Returns (the recognizer with them, nu_stages
    or None for a filter, the model's record of the choice)."""
    # Each method's recognizer is of the kind the method names (_train_method).
    if method == "bayes":
        return _choose_bayes(cast(rec.BayesFilterComparison, recognizer), runs, say)
    if method == "pslh-filter":
        return _choose_pslh_filter(cast(rec.PSLHFilter, recognizer), runs, say)
    if runs and method == "psle":
        return _choose_psle(psle_caps, runs, nu_candidates, say, psle_run_score)
    return _choose_window(method, cast(_WindowedKind, recognizer), runs, nu_candidates, say)


def _no_runs_choice(recognizer: rec.Recognizer, *names: str) -> dict:
    """The record of a filter's default parameters ``names`` (no validation runs)."""
    return {
        **{name: getattr(recognizer, name) for name in names},
        "validation_error": None,
        "note": "no validation runs: the default parameters",
    }


def _choose_bayes(
    recognizer: rec.BayesFilterComparison, runs, say
) -> tuple[rec.Recognizer, None, dict]:
    """The Bayes filter's switch probability and tempering: the pair of the
    grid (BAYES_SWITCH_CANDIDATES x BAYES_TEMPERING_CANDIDATES) with the
    lowest validation error."""
    if not runs:
        return recognizer, None, _no_runs_choice(recognizer, "switch_probability", "tempering")
    say("choosing the Bayes filter's parameters on the validation runs")
    grid = [(s, t) for s in BAYES_SWITCH_CANDIDATES for t in BAYES_TEMPERING_CANDIDATES]
    passes = _evidence(recognizer, runs)
    choice = choose(
        grid,
        runs,
        lambda p, v: _validation_error(
            recognizer.with_parameters(switch_probability=p[0], tempering=p[1]), passes
        ),
    )
    s, t = choice.value
    record = {
        "switch_probability": s,
        "tempering": t,
        "best_validation_error": choice.scores[choice.value],
        "at_grid_edge": {
            "switch_probability": s in (BAYES_SWITCH_CANDIDATES[0], BAYES_SWITCH_CANDIDATES[-1]),
            "tempering": t in (BAYES_TEMPERING_CANDIDATES[0], BAYES_TEMPERING_CANDIDATES[-1]),
        },
        "validation_error": {f"{a},{b}": e for (a, b), e in choice.scores.items()},
    }
    return recognizer.with_parameters(switch_probability=s, tempering=t), None, record


def _choose_pslh_filter(recognizer: rec.PSLHFilter, runs, say) -> tuple[rec.Recognizer, None, dict]:
    """The PSLH filter's switch probability (the validation runs' rate of
    skill changes, :func:`switch_rate`) and tempering (compass search over
    log2 of it, from FILTER_TEMPERING_START)."""
    if not runs:
        return (
            recognizer,
            None,
            _no_runs_choice(recognizer, "switch_probability", "tempering", "pseudo_count"),
        )
    say("choosing the PSLH filter's tempering on the validation runs")
    rate = switch_rate(runs)
    if rate is None:
        raise ModelError(
            "the validation runs hold no stages to choose the PSLH filter's switch probability on."
        )
    sticky = recognizer.with_parameters(switch_probability=rate)
    passes = _evidence(sticky, runs)
    search = minimize_compass(
        lambda x: _validation_error(sticky.with_parameters(tempering=2.0 ** x[0]), passes),
        FILTER_TEMPERING_START,
        FILTER_TEMPERING_STEP,
    )
    tempering = 2.0 ** search.point[0]
    record = {
        "switch_probability": rate,
        "tempering": tempering,
        "pseudo_count": recognizer.pseudo_count,
        "best_validation_error": search.score,
        "switch_probability_from": "the validation runs' marks (skill changes per event)",
        "search": "tempering: compass search over log2 (unbounded)",
        "evaluations": len(search.evaluations),
        "final_step": search.step[0],
        "local_minimum": search.local_minimum,
        "validation_error": {
            f"{2.0 ** x[0]:.6g}": e for x, e in sorted(search.evaluations.items())
        },
    }
    return sticky.with_parameters(tempering=tempering), None, record


def _choose_psle(
    psle_caps, runs, nu_candidates, say, psle_run_score: str
) -> tuple[rec.Recognizer, int, dict]:
    """PSLE's cap (longest hypothesis) and window together: for each cap of
    ``psle_caps`` the window with the lowest run score (the worst run's
    error, or the mean over the runs), then the cap whose best is lowest
    (the earlier cap on a tie)."""
    say(f"choosing nu and the longest hypothesis for psle on {len(runs)} validation runs")
    aggregate: Callable[[list[float]], Any] = max if psle_run_score == "worst_run" else np.mean
    per_run: dict[int | None, dict[int, list[float]]] = {}
    by_length: dict[int | None, tuple[rec.PSLEComparison, Choice]] = {}
    for length, candidate in psle_caps.items():
        per_run[length] = _psle_validation_errors(candidate, nu_candidates, runs)

        def run_score(nu: int, v: object, e: dict[int, list[float]] = per_run[length]) -> float:
            return float(aggregate(e[nu]))

        by_length[length] = (candidate, choose(list(nu_candidates), runs, run_score))
    order = list(psle_caps)
    length = min(
        order, key=lambda L: (by_length[L][1].scores[by_length[L][1].value], order.index(L))
    )
    recognizer, choice = by_length[length]
    nu = int(choice.value)
    record = {
        "nu_stages": nu,
        "max_length": length,
        "run_score": (
            "the worst validation run's error"
            if psle_run_score == "worst_run"
            else "the mean over the validation runs"
        ),
        "best_validation_error": choice.scores[choice.value],
        "validation_runs_error": per_run[length][choice.value],
        "validation_error": {str(k): e for k, e in choice.scores.items()},
        "by_max_length": {
            str(L): {"nu_stages": int(c.value), "best_validation_error": c.scores[c.value]}
            for L, (_, c) in by_length.items()
        },
    }
    return recognizer.with_nu(nu * EVENTS_PER_STAGE), nu, record


def _choose_window(
    method: str, recognizer: _WindowedKind, runs, nu_candidates, say
) -> tuple[rec.Recognizer, int, dict]:
    """A windowed recognizer's nu (stages): the candidate with the lowest
    mean validation error, or DEFAULT_NU_STAGES without validation runs."""
    if not runs:
        record: dict[str, object] = {
            "nu_stages": DEFAULT_NU_STAGES,
            "validation_error": None,
            "note": "no validation runs: the default window",
        }
        return recognizer.with_nu(DEFAULT_NU_STAGES * EVENTS_PER_STAGE), DEFAULT_NU_STAGES, record
    say(f"choosing nu for {method} on {len(runs)} validation runs")
    passes = _evidence(recognizer, runs)
    choice = choose(
        list(nu_candidates),
        runs,
        lambda nu, v: _validation_error(recognizer.with_nu(nu * EVENTS_PER_STAGE), passes),
    )
    nu = int(choice.value)
    record = {
        "nu_stages": nu,
        "best_validation_error": choice.scores[choice.value],
        "validation_error": {str(k): e for k, e in choice.scores.items()},
    }
    return recognizer.with_nu(nu * EVENTS_PER_STAGE), nu, record
