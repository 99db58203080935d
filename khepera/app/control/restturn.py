"""Rule ``rest-turn`` (docs/control.md): after a turn on the spot that came
to rest, the still view turns the robot on, one stage at a time, the way
the skill's demonstrations turned when they moved from rest with that view.

A person turning the robot on the spot towards something they see lets go
of the key when it faces it; the wheels answer a key a stage late, and a
learned turn can stop only once its view has changed, so it comes to rest
a stage or two off (past the goal, or, stopping on a flicker of the view,
short of it). Standing there, its library predicts a stop (the turn is
over, as in every demonstration), and the view, read at rest, is one from
which the demonstrations began a turn on the spot.

* :func:`rest_spins`: per skill that waits for no hands and drives
  forward, the still views from which its demonstrations, moving from rest
  (two stop stages or more, the driver's "at rest"), mostly began a turn on
  the spot, and that turn.
* :func:`rest_turn`: the rule.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ._events import STOP, STOP_SYMBOL, is_spin

if TYPE_CHECKING:
    from khepera.events import Discretizer

    from .decision import Decision, LibraryDriver

NAME = "rest-turn"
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


def _views_and_moves(runs, discretizer: Discretizer) -> dict[str, list[tuple[int, int]]]:
    moves: dict[str, list[tuple[int, int]]] = {}
    for run in runs:
        events = []
        for stage in run.stages:
            u, y = discretizer.stage_events(stage)
            events.append((u, (int(stage.action[0]), int(stage.action[1])), y))
        for y, pair in _moves_from_rest(events):
            moves.setdefault(y, []).append(pair)
    return moves


def rest_spins(
    demonstrations: Mapping,
    skills: Sequence[str],
    plans: Mapping,
    forward: Mapping[str, int],
    discretizer: Discretizer,
) -> dict[str, dict[str, tuple[int, int]]]:
    """Per skill without hands (no plan in ``plans``) that drove forward
    (an entry in ``forward``, the forward limits): ``{view: spin}`` for
    every observation symbol from which more than half of its
    demonstrations' moves from rest were one turn on the spot (one wheel
    pair), that turn (rule ``rest-turn``). A skill with hands moves from
    rest after them by its plan's turn (rule ``turn``); one that never
    drove forward *is* a turn on the spot (rule ``spin-hold``); one with no
    such view gets none."""
    out: dict[str, dict[str, tuple[int, int]]] = {}
    for skill in skills:
        if plans.get(skill) is not None or skill not in forward:
            continue
        moves = _views_and_moves(demonstrations.get(skill) or [], discretizer)
        table = {}
        for y, pairs in sorted(moves.items()):
            spin = max(set(pairs), key=lambda p: (pairs.count(p), p))
            if is_spin(spin) and 2 * pairs.count(spin) > len(pairs):
                table[y] = spin
        if table:
            out[skill] = table
    return out


@dataclass
class RestTurn:
    """What the rule remembers: the last turn on the spot the library made
    (its wheel pair and stages), and, once the rule turns, its way and the
    stages it has turned."""

    spin: tuple[int, int] | None = None
    run: int = 0
    way: tuple[int, int] | None = None
    taps: int = 0
    #: Stages the rule changed (a counter for a display or a benchmark).
    acted: int = 0


def _follow(driver: LibraryDriver, t: RestTurn) -> None:
    """Remember the spin the last stage made (not the rule's own stages);
    any other move forgets it."""
    s = driver.state
    if s.spin_pair is not None:
        if t.way is None or s.spin_pair != t.way:
            t.spin, t.run, t.way, t.taps = s.spin_pair, s.spin_run, None, 0
    elif s.last_pair != STOP:
        t.spin, t.way = None, None


def rest_turn(driver: LibraryDriver, d: Decision) -> None:
    """``rest-turn``: after a turn on the spot that ended in a predicted
    stop, at the first stage at rest, a still view from which the skill's
    demonstrations, moving from rest, mostly turned on the spot
    (:func:`rest_spins`) becomes that turn for one stage; the robot then
    stops until it is at rest again and the view is read again; it goes on
    while the view asks for the same turn, for at most as many stages as
    the turn just made. *Assumes* a learned turn towards something seen
    comes to rest a stage or two off it (the wheels answer a key a stage
    late, and the library stops only once its view has changed), and that
    what the demonstrations did from rest with a view is what that view
    asks for. *Justified* by training set 82 of the task with the light
    (test seeds 1909, 1919, development): the learned turn came to rest
    7.6 deg past its goal (1919, noise-free: the still view read the far
    side for all 15 stopped stages, the side from which the demonstrations
    began their turns that way) or 5.5 deg short of it (1909), and the
    robot then drove on, off its goal. A model without the table: the rule
    does nothing."""
    s = driver.state
    t = s.rest_turn
    _follow(driver, t)
    table = driver.limits.rest.get(d.name)
    if not table or t.spin is None or d.held:
        return
    if t.way is None and d.pair != STOP:
        t.spin = None  # the library moved on by itself
        return
    if s.stop_run < AT_REST:
        if t.way is not None:  # between two stages of the turn: wait for rest
            _take(d, STOP, t)
        return
    want = table.get(s.observation or "")
    if t.way is None and want is not None:
        t.way = want
    if want is None or want != t.way or t.taps >= t.run or want not in d.actions.pairs:
        t.spin, t.way = None, None  # the view asks for no turn: the library's again
        return
    t.taps += 1
    _take(d, want, t)


def _take(d: Decision, pair: tuple[int, int], t: RestTurn) -> None:
    if pair != d.pair:
        d.take_pair(pair)
        d.fallback = True
        t.acted += 1
