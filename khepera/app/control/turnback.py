"""Rule ``turn-back`` (docs/control.md): a turn on the spot that ended past
where its skill's demonstrations would have stopped is turned back, one
stage at a time, as far as the still view asks for it.

A person turning the robot on the spot lets go of the key when they see it
face the goal; the wheels answer a key a stage late, so the learned turn,
which can only stop once its view has changed, comes to rest a stage or
two past the goal. Standing there, the library predicts a stop (the turn
is over, as in every demonstration) and the view, read at rest, is the
view from which the demonstrations began a turn the other way.

* :func:`rest_spins`: per skill that waits for no hands, the still views
  from which its demonstrations, moving from rest (two stop stages or more,
  the driver's "at rest"), mostly began a turn on the spot, and that turn.
* :func:`turn_back`: the rule.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ._events import STOP, STOP_SYMBOL, is_spin

if TYPE_CHECKING:
    from khepera.events import Discretizer

    from .decision import Decision, LibraryDriver

NAME = "turn-back"
#: Stop stages in a row after which the robot is at rest: the first stop
#: stage's reading is taken while the wheels come to rest, the second is
#: the still robot's view (the driver's ``stop_run`` convention).
AT_REST = 2


def _moves_from_rest(events: Sequence[tuple[str, tuple[int, int], str]]) -> list:
    """(view at rest, the move that followed) for every move from rest in
    one demonstration's stages, given as (action symbol, pair, view)."""
    found, stops = [], 0
    for (u, _, y), (_, pair, _) in zip(events, events[1:]):
        stops = stops + 1 if u == STOP_SYMBOL else 0
        if stops >= AT_REST and pair != STOP:
            found.append((y, pair))
    return found


def rest_spins(
    demonstrations: Mapping, skills: Sequence[str], plans: Mapping, discretizer: Discretizer
) -> dict[str, dict[str, tuple[int, int]]]:
    """Per skill without hands (no plan in ``plans``): ``{view: spin}`` for
    every observation symbol from which more than half of its
    demonstrations' moves from rest were one turn on the spot (one wheel
    pair), that turn (rule ``turn-back``). A skill with hands moves from
    rest after them by its plan's turn (rule ``turn``); one with no such
    view gets none."""
    out: dict[str, dict[str, tuple[int, int]]] = {}
    for skill in skills:
        if plans.get(skill) is not None:
            continue
        moves: dict[str, list[tuple[int, int]]] = {}
        for run in demonstrations.get(skill) or []:
            events = []
            for stage in run.stages:
                u, y = discretizer.stage_events(stage)
                events.append((u, (int(stage.action[0]), int(stage.action[1])), y))
            for y, pair in _moves_from_rest(events):
                moves.setdefault(y, []).append(pair)
        table = {}
        for y, pairs in sorted(moves.items()):
            spin = max(set(pairs), key=lambda p: (pairs.count(p), p))
            if is_spin(spin) and 2 * pairs.count(spin) > len(pairs):
                table[y] = spin
        if table:
            out[skill] = table
    return out


@dataclass
class TurnBack:
    """What the rule remembers: the last turn on the spot the robot made
    (its wheel pair and stages), and, once it turns back, that way and the
    stages it has turned back."""

    spin: tuple[int, int] | None = None
    run: int = 0
    back: tuple[int, int] | None = None
    taps: int = 0
    #: Stages the rule changed (a counter for a display or a benchmark).
    acted: int = 0


def _opposite(a: tuple[int, int], b: tuple[int, int] | None) -> bool:
    return b is not None and is_spin(a) and is_spin(b) and (a[1] > 0) != (b[1] > 0)


def _follow(driver: LibraryDriver, t: TurnBack) -> None:
    """Remember the spin the last stage made (not the rule's own taps);
    any other move forgets it."""
    s = driver.state
    if s.spin_pair is not None:
        if t.back is None or s.spin_pair != t.back:
            t.spin, t.run, t.back, t.taps = s.spin_pair, s.spin_run, None, 0
    elif s.last_pair != STOP:
        t.spin, t.back = None, None


def turn_back(driver: LibraryDriver, d: Decision) -> None:
    """``turn-back``: after a turn on the spot that ended in a predicted
    stop, at the first stage at rest, a still view from which the skill's
    demonstrations, moving from rest, mostly turned on the spot the other
    way (:func:`rest_spins`) becomes that turn for one stage; then the
    robot stops until it is at rest again, and the view is read again; at
    most as many stages as the turn just made. *Assumes* a turn that
    stopped a stage or two late (the wheels answer a key a stage late, and
    the library stops only once its view has changed) stands past the goal,
    and that what the demonstrations did from rest with a view is what that
    view asks for. *Justified* by lamp training set 82 (test seed 1919,
    noise-free, development): the learned turn came to rest 7.6 deg past
    its goal, the still view read the goal's far side for all its 15
    stopped stages (the side from which every demonstration began its turn
    that way), and ``deadlock`` then drove on with the forward key, past
    the goal. A model without the table: the rule does nothing."""
    s = driver.state
    t = s.turn_back
    _follow(driver, t)
    table = driver.limits.back.get(d.name)
    if not table or t.spin is None or d.held:
        return
    if t.back is None and d.pair != STOP:
        t.spin = None  # the library moved on by itself
        return
    if s.stop_run < AT_REST:
        if t.back is not None:  # between two taps: wait for rest
            _take(d, STOP, t)
        return
    want = table.get(s.observation or "")
    if t.back is None and _opposite(t.spin, want):
        t.back = want
    if t.back is not None and want == t.back and t.taps < t.run and t.back in d.actions.pairs:
        t.taps += 1
        _take(d, t.back, t)
        return
    t.spin, t.back = None, None  # the view asks for no turn back: the library's again


def _take(d: Decision, pair: tuple[int, int], t: TurnBack) -> None:
    if pair != d.pair:
        d.take_pair(pair)
        d.fallback = True
        t.acted += 1
