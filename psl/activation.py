"""Hypothesis activation (the paper's Algorithm 3), as PSLH-Comparison uses it.

b(i) is the best correct hypothesis at position i of a sequence: among the
hypotheses matching the events before e_i whose head is e_i, the longest,
then most confident, then most recently updated. Position 0 has no history,
so no b.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

from psl.learner import PSL


def activation(model: PSL, sequence: Sequence[Hashable]) -> list[int | None]:
    """The id of b(i) at every position i of ``sequence`` (None where there is none).

    The library is only read. O(longest match) per position.
    """
    tracker = model.tracker()
    ids: list[int | None] = []
    for event in sequence:
        ids.append(tracker.best_correct_id(event))
        tracker.push(event)
    return ids


def activation_histogram(
    model: PSL, sequence: Sequence[Hashable], start: int = 0, stop: int | None = None
) -> dict[int, float]:
    """Algorithm 3's a_h for every hypothesis activated in positions ``start..stop-1``.

    Returns ``{id: share}``: the number of positions in ``range(start, stop)``
    whose b(i) is that hypothesis, divided by the number of positions
    ``stop - start``. The paper divides by ``t_stop - t_start`` while it
    counts ``t_start..t_stop`` inclusive, one position more than it divides
    by; the half-open Python range makes the divisor exactly the number of
    positions, so the shares are the share of positions, and sum to at most
    1 (positions with no b count in the divisor but in no bin). The history
    of position ``start`` is the whole sequence before it, as in the paper.
    """
    length = len(sequence)
    stop = length if stop is None else stop
    if type(start) is not int or type(stop) is not int or not 0 <= start <= stop <= length:
        raise ValueError(
            f"activation range {start!r}..{stop!r} does not fit a sequence of "
            f"{length} events: need 0 <= start <= stop <= {length}"
        )
    if stop == start:
        return {}
    ids = activation(model, sequence[:stop])
    counts: dict[int, int] = {}
    for id_ in ids[start:stop]:
        if id_ is not None:
            counts[id_] = counts.get(id_, 0) + 1
    positions = stop - start
    return {id_: count / positions for id_, count in counts.items()}
