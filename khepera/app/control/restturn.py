"""Rule ``rest-turn`` (docs/control.md): a turn on the spot ends at rest,
and there the still view turns the robot on, one stage at a time, the way
the skill's demonstrations turned when they moved from rest with that view.

A person turning the robot on the spot towards something they see lets go
of the key when it faces it, and every turn of theirs ends in a stop; the
wheels answer a key a stage late, and a learned turn can end only once its
view has changed, so it comes to a stop, or drives on, a stage or two off
(past the goal, or, ending on a flicker of the view, short of it). Read at
rest, the view is then one from which the demonstrations began a turn on
the spot.

* :func:`rest_spins`: per skill that waits for no hands, drives forward and
  ended every turn on the spot in a stop, the still views from which its
  demonstrations, moving from rest (two stop stages or more, the driver's
  "at rest"), mostly began a turn on the spot, and that turn.
* :func:`rest_turn`: the rule. The skill's first turn is the one its
  demonstrations began from rest (19 of 20 runs of the find of training
  set 82), and the one held to rest; a later one (a correction at the
  object, a rule's turn) may end by driving on.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from ._events import STOP, STOP_SYMBOL, actions_of, is_spin

if TYPE_CHECKING:
    from khepera.events import Discretizer

    from .decision import Decision, LibraryDriver
    from .state import RestTurn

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
        events = [
            (u, pair, y)
            for (u, y), pair in zip(map(discretizer.stage_events, run.stages), actions_of(run))
        ]
        for y, pair in _moves_from_rest(events):
            moves.setdefault(y, []).append(pair)
    return moves


def _spins_end_in_stops(run) -> bool:
    """Every turn on the spot of the demonstration ``run`` ends in a stop."""
    actions = actions_of(run)
    return all(b == STOP for a, b in zip(actions, actions[1:]) if is_spin(a) and b != a)


def rest_spins(
    demonstrations: Mapping,
    skills: Sequence[str],
    plans: Mapping,
    forward: Mapping[str, int],
    discretizer: Discretizer,
) -> dict[str, dict[str, tuple[int, int]]]:
    """Per skill without hands (no plan in ``plans``) that drove forward
    (an entry in ``forward``, the forward limits) and whose demonstrations
    ended every turn on the spot in a stop: ``{view: spin}`` for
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
        runs = demonstrations.get(skill) or []
        if not all(_spins_end_in_stops(run) for run in runs):
            continue
        moves = _views_and_moves(runs, discretizer)
        table = {}
        for y, pairs in sorted(moves.items()):
            spin = max(set(pairs), key=lambda p: (pairs.count(p), p))
            if is_spin(spin) and 2 * pairs.count(spin) > len(pairs):
                table[y] = spin
        if table:
            out[skill] = table
    return out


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
    """``rest-turn``: for a skill with a table (:func:`rest_spins`), the
    first turn on the spot since it took over, if the library ends it by
    anything but a stop (a forward key, say), stops instead, until the
    robot is at rest (a later turn the library so ends is its own); at the
    first stage at rest
    after the turn, a still view from which the skill's demonstrations,
    moving from rest, mostly turned on the spot becomes that turn for one
    stage; the robot then stops until it is at rest again and the view is
    read again; it goes on while the view asks for the same turn, for at
    most as many stages as the turn just made; then the library's move
    stands. *Assumes* a learned turn towards something seen ends a stage or
    two off it (the wheels answer a key a stage late, and the library ends
    it only once its view has changed), and that what the demonstrations
    did from rest with a view is what that view asks for. *Justified* by
    training sets 82 and 86 of the task with the light (development): the
    learned turn came to rest 7.6 deg past its goal (set 82, seed 1919:
    the still view read the far side for all 15 stopped stages) or 5.5 deg
    short of it (seed 1909), or drove on at once 12.5 deg past it (set 86,
    seed 2003), where every demonstrated turn had ended in a stop, and the
    robot drove off its goal. A model without the table: the rule does
    nothing."""
    s = driver.state
    t = s.rest_turn
    _follow(driver, t)
    table = driver.limits.rest.get(d.name)
    if not table or t.spin is None or d.held:
        return
    if t.way is None and d.pair == t.spin and s.spin_pair == t.spin:
        return  # the library's turn goes on
    if s.stop_run < AT_REST:
        if t.way is None and d.pair != STOP and s.spins_begun != 1:
            t.spin = None  # a later turn the library ends by moving on: its own
            return
        _take(d, STOP, t)  # the skill's first turn ends at rest, as every demonstrated one did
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
