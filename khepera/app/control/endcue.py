"""The view a skill's demonstrations all ended their drive at, and the rule
that ends a forward drive there (``end-cue``; docs/control.md).

Proximity levels cannot tell a push that reached its goal from one on the
way: the object is close ahead all along. Where an observation has another
part (the levels after the eight proximity levels, e.g. the ambient light),
the demonstrations may show the goal in it: a value every one of them read
when it made its last forward move, and none read when it began. A library
that drives on past that (its view's proximity part is one its
demonstrations never stopped at: a wall seen, the object slipped) pushes
its object past the goal into whatever lies beyond.

* :func:`end_cue`: the cue of a skill's demonstrations (the other part's
  values at their last forward move, none of them read at any
  demonstration's first stage), its stretch (the most stages in a row
  any demonstration drove forward reading it) and what they did next (the
  first move after their last forward move, the most common one).
* :func:`end_cue_rule`: the rule.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from ._events import STOP, STOP_SYMBOL, actions_of, is_forward
from .aim import other_part

if TYPE_CHECKING:
    from khepera.events import Discretizer
    from khepera.recording import Recording

    from .decision import Decision, LibraryDriver

#: A skill's end cue: its values, its stretch, the move after (or None).
EndCue = tuple[frozenset[str], int, "tuple[int, int] | None"]


def end_cue(recordings: Sequence[Recording], discretizer: Discretizer) -> EndCue | None:
    """(the cue's values, its stretch, the move after) of ``recordings``,
    or None: the values of the view's other part at each demonstration's
    last forward stage (both wheels ahead), if none of them is one a
    demonstration read at its first stage; the stretch is the most stages
    in a row any of them drove forward with the other part one of those
    values; the move after is the most common first move (no stop) after
    the last forward stage (None if none moved again). None for a view
    without another part, demonstrations that never drove forward, or an
    end value some demonstration also began at."""
    runs: list = []
    after: Counter[tuple[int, int]] = Counter()
    for run in recordings:
        parts = [other_part(discretizer.stage_events(stage)[1]) for stage in run.stages]
        pairs = actions_of(run)
        forward = [is_forward(pair) for pair in pairs]
        if parts and any(forward):
            last = max(i for i, f in enumerate(forward) if f)
            runs.append((parts, forward, last))
            moves = [pair for pair in pairs[last + 1 :] if pair != STOP]
            if moves:
                after[moves[0]] += 1
    if not runs:
        return None
    ends = frozenset(parts[last] for parts, _, last in runs)
    starts = frozenset(parts[0] for parts, _, _ in runs)
    if "" in ends or ends & starts:
        return None
    stretch = 0
    for parts, forward, _ in runs:
        current = 0
        for part, ahead in zip(parts, forward):
            current = current + 1 if ahead and part in ends else 0
            stretch = max(stretch, current)
    return ends, stretch, (min(after.items(), key=lambda kv: (-kv[1], kv[0]))[0] if after else None)


def end_cues(
    demonstrations: Mapping, skills: Sequence[str], discretizer: Discretizer
) -> dict[str, dict]:
    """:func:`end_cue` of every skill's demonstrations (``{skill:
    [Recording]}``) in its stored form ``{"views": [...], "stretch": n,
    "after": [left, right] or None}``, for the skills that have one."""
    found = {}
    for skill in skills:
        cue = end_cue(demonstrations.get(skill) or [], discretizer)
        if cue is not None:
            views, stretch, after = cue
            found[skill] = {
                "views": sorted(views),
                "stretch": stretch,
                "after": None if after is None else list(after),
            }
    return found


def follow(driver: LibraryDriver, action: tuple, view: str) -> None:
    """After each stage: how many stages in a row the robot has driven
    forward reading the driving skill's cue, and whether a drive the rule
    ended is still in it."""
    s = driver.state
    cue = driver.limits.end.get(s.driving_now or "")
    inside = cue is not None and other_part(view) in cue[0]
    s.cue_run = s.cue_run + 1 if inside and is_forward(action) else 0
    if not inside:
        s.cue_ended = False  # out of the cue: a later drive may read it afresh


def end_cue_rule(driver: LibraryDriver, d: Decision) -> None:
    """``end-cue``: a forward move with the view's other part one of the
    skill's cue values (:func:`end_cue`), after the robot has driven forward
    reading it as long as its demonstrations ever did (the stretch), becomes
    a stop, and so does every forward move after it while the cue is read:
    the libraries are shown the stop, and what their demonstrations did
    after their last forward move follows (a push's: wait, back away). A
    forward move asked for after the robot has stood there the driver's
    deadlock stages (a wait nothing ends, as for rule ``deadlock``) becomes
    the move the demonstrations made after their last forward move (back),
    if they made one: a library that asks to drive on for ever would keep
    the robot standing in contact.
    *Assumes* the other part shows the goal (a light, where the person
    stopped) and every demonstration drove to it. *Justified* by lamp
    training set 93, test seeds 2106, 2108, 2110, 2114 (docs/control.md):
    each push read the lamp's glare (the cue's level) 90-110 mm from it, as
    every demonstration did at its end, drove on, with the walls in the
    view, and pinned the cylinder in the lamp's corner to the budget,
    never letting go."""
    s = driver.state
    cue = driver.limits.end.get(d.name)
    if cue is None or not is_forward(d.pair) or other_part(s.observation or "") not in cue[0]:
        return
    if s.cue_ended or s.cue_run >= cue[1]:
        if not s.cue_ended:
            s.cue_ends += 1
        s.cue_ended = True
        after = cue[2]
        if after is not None and after in d.actions and s.still >= driver.deadlock_stages:
            d.take_pair(after)
        else:
            d.take_symbol(STOP_SYMBOL)
        d.fallback = True
        s.cue_stops += 1


__all__ = ["end_cue", "end_cue_rule", "end_cues", "follow"]
