"""Recognition templates: the desired responsibility lambda' from the marks.

The paper (section V-A, Figure 3) scores a recognizer against a template
lambda'_beta(k) for every skill beta and stage k, built from which skills the
teacher says each part of a demonstration shows; "overlapping periods are
normalized such that the sum of activity levels for all skills equals 1".
Here the teacher's word is the set of marks of each stage (a recording's
``marks``), so a stage marked with m of the skills gets 1/m on each of them.

Examples
--------
>>> from khepera.stage import Stage
>>> stages = [Stage(k, k * 0.1, (0, 0), (0,) * 8, marks=frozenset(m))
...           for k, m in enumerate([{"load"}, {"load", "corridor"}, {"corridor"}])]
>>> template(stages, ["load", "corridor", "unload"]).tolist()
[[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 1.0, 0.0]]
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from khepera.errors import ConfigError, RecordingError
from khepera.stage import Stage

if TYPE_CHECKING:
    from khepera.recording import Recording

#: What a stage with no mark gets; see :func:`template`.
UNMARKED_POLICIES = ("uniform", "carry", "exclude")


def template(
    recording_or_stages: Recording | Iterable[Stage],
    skills: Sequence[str],
    unmarked: str = "uniform",
) -> np.ndarray:
    """lambda' for every stage: an array of shape (stages, skills), float64.

    Args:
        recording_or_stages: a :class:`~khepera.recording.Recording` (its
            stages) or an iterable of :class:`~khepera.stage.Stage`.
        skills: the skill names, one column each, in this order.
        unmarked: what a stage with no mark gets:

            - ``"uniform"`` (default): 1/len(skills) on every skill. The
              recognizers normalize the same way (uniform when no skill has
              any evidence), so a stage the teacher assigns to no skill is
              one where no skill should be preferred, and every row of the
              template sums to 1 like every output of a recognizer.
            - ``"carry"``: the row of the last marked stage before it (gaps
              between marks are the teacher's hand lagging the robot);
              uniform before the first mark.
            - ``"exclude"``: a row of NaN, to leave the stage out of the
              error (``numpy.nanmean`` skips it).

    Every marked row sums to 1: each of its m marks gets 1/m (the paper's
    Figure 3). A mark that is not one of ``skills`` is an error, not dropped:
    it is usually a typo, and dropping it would silently change the template.
    """
    skill_list = _check_skills(skills)
    if unmarked not in UNMARKED_POLICIES:
        raise ConfigError(
            f"unmarked policy {unmarked!r} is not one of {', '.join(UNMARKED_POLICIES)}."
        )
    stages: Iterable[Stage] = getattr(recording_or_stages, "stages", recording_or_stages)  # type: ignore[arg-type]
    column = {skill: index for index, skill in enumerate(skill_list)}
    uniform = np.full(len(skill_list), 1.0 / len(skill_list))
    rows: list[np.ndarray] = []
    last_marked = uniform
    for stage in stages:
        if stage.marks:
            row = np.zeros(len(skill_list))
            for mark in stage.marks:
                if mark not in column:
                    raise RecordingError(
                        f"stage k={stage.k} is marked {mark!r}, which is not "
                        f"one of the skills {', '.join(skill_list)}."
                    )
                row[column[mark]] = 1.0 / len(stage.marks)
            last_marked = row
        elif unmarked == "uniform":
            row = uniform
        elif unmarked == "carry":
            row = last_marked
        else:
            row = np.full(len(skill_list), np.nan)
        rows.append(row)
    if not rows:
        return np.zeros((0, len(skill_list)))
    return np.vstack(rows)


def _check_skills(skills: Sequence[str]) -> list[str]:
    if isinstance(skills, str) or not isinstance(skills, Sequence):
        raise ConfigError(f"skills {skills!r} is not a list of skill names.")
    skill_list = list(skills)
    if not skill_list:
        raise ConfigError("skills is empty; a template needs at least one skill.")
    for skill in skill_list:
        if not (isinstance(skill, str) and skill):
            raise ConfigError(f"skill {skill!r} is not a non-empty name.")
    if len(set(skill_list)) != len(skill_list):
        raise ConfigError(f"skills {skill_list} names a skill twice.")
    return skill_list


__all__ = ["UNMARKED_POLICIES", "template"]
