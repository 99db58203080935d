"""How long the demonstrations turned on the spot, and the two rules that
keep the robot's spins to it (``spin-cap``, ``spin-hold``; docs/control.md).

Turning on the spot, the robot cannot see how far it has turned: between two
walls the view facing back along them is the view facing ahead, and a
library that sees the same things at the start and at the end of a turn
cannot tell them apart. What the demonstrations show is how many stages
their spins lasted; the rules count the robot's own.

* :func:`spin_limits`: per skill that drives forward (it has a forward
  limit, rule ``turn-away``) and waits for no hands, the longest run of one
  spin (stages in a row turning on the spot one way) in any of its
  demonstrations: such a skill spins only to correct its heading.
* :func:`spin_holds`: per skill that never drove forward (no forward limit)
  and waits for no hands, whose every demonstration began by turning on
  the spot, the shortest such first spin: the skill *is* a turn on the
  spot, and none of its demonstrations turned less before it stopped or
  turned back.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING

from ._events import ARC_LEFT_KEY, ARC_RIGHT_KEY, STOP, actions_of, is_spin

if TYPE_CHECKING:
    from .decision import Decision, LibraryDriver


def spin_runs(actions: Iterable[tuple[int, int]]) -> list[int]:
    """The lengths of the runs of one spin (the same wheel pair turning on
    the spot, stage after stage) in a sequence of actions; a stop or any
    other action ends a run."""
    runs: list[int] = []
    last = None
    for action in actions:
        pair = (int(action[0]), int(action[1]))
        if is_spin(pair):
            if pair == last:
                runs[-1] += 1
            else:
                runs.append(1)
            last = pair
        else:
            last = None
    return runs


def _drives_alone(skill: str, plans: Mapping) -> bool:
    return plans.get(skill) is None


def spin_limits(
    demonstrations: Mapping, skills: Sequence[str], plans: Mapping, forward: Mapping[str, int]
) -> dict[str, int]:
    """Per skill without hands (no plan in ``plans``) that drove forward
    (an entry in ``forward``, the forward limits) and spun at all in its
    demonstrations (``{skill: [Recording]}``): the longest run of one spin
    in any of them (rule ``spin-cap``)."""
    limits = {}
    for skill in skills:
        if not _drives_alone(skill, plans) or skill not in forward:
            continue
        runs = [n for run in demonstrations.get(skill) or [] for n in spin_runs(actions_of(run))]
        if runs:
            limits[skill] = max(runs)
    return limits


def first_spin(actions: Sequence[tuple[int, int]]) -> int:
    """The stages of the first move if it is a spin (its run), else 0."""
    start = next((i for i, a in enumerate(actions) if tuple(a) != STOP), None)
    if start is None or not is_spin((int(actions[start][0]), int(actions[start][1]))):
        return 0
    return spin_runs(actions[start:])[0]


def spin_holds(
    demonstrations: Mapping, skills: Sequence[str], plans: Mapping, forward: Mapping[str, int]
) -> dict[str, int]:
    """Per skill without hands that never drove forward (no entry in
    ``forward``) and whose every demonstration began with a spin: the
    shortest first spin of its demonstrations (rule ``spin-hold``)."""
    holds = {}
    for skill in skills:
        runs = demonstrations.get(skill) or []
        if not runs or not _drives_alone(skill, plans) or skill in forward:
            continue
        firsts = [first_spin(actions_of(run)) for run in runs]
        if all(firsts):
            holds[skill] = min(firsts)
    return holds


# --- the rules (the driver walks them, :data:`~khepera.app.control.rules.ACTION_RULES`)


def spin_cap(driver: LibraryDriver, d: Decision) -> None:
    """``spin-cap``: a skill that drives forward and waits for no hands
    spins one way no longer than its demonstrations ever did
    (:func:`spin_limits`); the spin that would go on becomes the forward
    arc the same way round (it keeps turning, and drives on). *Assumes*
    a long spin is no part of such a skill: its demonstrations spin only to
    correct the heading. *Justified* by laps training sets 80-82 (test
    seeds 1900-1919, development): the corners' demonstrations never spun
    more than 3 stages in a row, while in the first lap's right corners of
    the dent the learned corner library spun 12-22 stages in a row (60-110
    deg), turned 150-190 deg instead of 90 and drove back the way it came
    (5 of the 7 failed whole tasks traced: set 82 seeds 1900, 1901, 1903,
    set 81 seeds 1902, 1904)."""
    limit = driver.limits.spin.get(d.name)
    s = driver.state
    if limit is None or not is_spin(d.pair) or d.pair != s.spin_pair or s.spin_run < limit:
        return
    arc = ARC_LEFT_KEY if d.pair[1] > 0 else ARC_RIGHT_KEY
    if arc in d.actions.pairs:
        d.take_pair(arc)
        d.fallback = True
        s.spins_capped += 1


def spin_hold(driver: LibraryDriver, d: Decision) -> None:
    """``spin-hold``: a skill that is a turn on the spot (:func:`spin_holds`)
    holds the first spin it begins, one way round, for the shortest first
    spin of its demonstrations, through predicted stops and spins the other
    way. *Assumes* the robot cannot see how far it has turned (facing back
    between two walls looks as facing ahead did). *Justified* by laps
    training set 82 (test seeds 1900-1919, development): 5 of its 8
    turn-around demonstrations end with the person's correction (stop, 2-3
    stages the other way) after a first spin of 33-38 stages; the learned
    library, seeing the start's view again after 4-6 stages, took that
    correction there and turned back and forth on the spot (8 of 20
    turn-arounds failed)."""
    hold = driver.limits.hold.get(d.name)
    s = driver.state
    if hold is None or s.spin_pair is None or s.spins_begun != 1 or s.spin_run >= hold:
        return
    if d.pair != s.spin_pair:
        d.take_pair(s.spin_pair)
        d.fallback = True
        s.spins_held += 1
