"""Recordings replayed into a live learner, in session order."""

from __future__ import annotations

from collections.abc import Sequence

from khepera.errors import RecordingError
from khepera.events import Discretizer
from khepera.recording import Recording
from psl import recognizers as rec
from psl.learner import PSL

from khepera.app.recognition import RecognitionModel

from khepera.app.live.learner import (
    LiveSettings,
    _training,
    _model,
    LiveLearner,
)


def _session_order(recordings: Sequence[Recording]) -> list[Recording]:
    """Recordings in the order they were made: a ``teleop --learn`` session's
    files carry (session, part) in their metadata; others by start time."""

    def key(recording: Recording):
        learn = recording.header.metadata.get("learn") or {}
        return (
            str(learn.get("session") or recording.header.start or ""),
            int(learn.get("part", 0)) if isinstance(learn.get("part", 0), int) else 0,
            recording.header.start or "",
            recording.path or "",
        )

    return sorted(recordings, key=key)


def demonstrations_from_recordings(
    recordings: Sequence[Recording],
    discretizer: Discretizer | None = None,
) -> tuple[list[list[str]], dict[str, list[list[str]]], dict[str, list[int]], int, int]:
    """The runs (H's sequences), each skill's demonstrations and the counts,
    cut from the recordings as :class:`LiveLearner` cuts them live."""
    recordings = _session_order(recordings)
    if not recordings:
        raise RecordingError("no recordings were given.")
    if discretizer is None:
        discretizer = recordings[0].discretizer
    runs: list[list[str]] = []
    demos: dict[str, list[list[str]]] = {}
    counts: dict[str, list[int]] = {}
    taught = autonomous = 0
    for recording in recordings:
        run: list[str] | None = None
        open_: dict[str, list[str]] = {}
        for position, stage in enumerate(recording.stages):
            u, y = discretizer.stage_events(stage)
            if position in recording.autonomous:
                autonomous += 1
                run = None
                open_ = {}
                continue
            taught += 1
            if run is None:
                run = []
                runs.append(run)
            run.extend((u, y))
            open_ = {s: seq for s, seq in open_.items() if s in stage.marks}
            for skill in sorted(stage.marks):
                if skill not in open_:
                    open_[skill] = []
                    demos.setdefault(skill, []).append(open_[skill])
                    counts.setdefault(skill, [0, 0])[0] += 1
                counts[skill][1] += 1
                open_[skill].extend((u, y))
    return runs, demos, counts, taught, autonomous


def train_from_recordings(
    recordings: Sequence[Recording],
    settings: LiveSettings | None = None,
) -> RecognitionModel:
    """``khepera train --marks``: the live model built in one batch from a
    session's recordings (``PSL.fit`` per skill and for H, then PSLH's
    profile counted over the final H): what :class:`LiveLearner` must equal."""
    settings = settings or LiveSettings()
    recordings = list(recordings)
    if not recordings:
        raise RecordingError("no recordings were given.")
    discretizer = recordings[0].discretizer
    for recording in recordings[1:]:
        discretizer.check_compatible(recording.discretizer, recording.path or "recording")
    runs, demos, counts, taught, autonomous = demonstrations_from_recordings(
        recordings, discretizer
    )
    skills = list(demos)
    library = PSL().fit(runs)
    libraries = {s: PSL().fit(demos[s]) for s in skills}
    activations, positions = rec.activation_counts(library, {s: demos[s] for s in skills})
    training = _training(skills, counts, taught, autonomous, len(runs), discretizer, settings)
    return _model(
        skills, discretizer, libraries, library, activations, positions, settings, training
    )


def replay_recordings(
    recordings: Sequence[Recording],
    settings: LiveSettings | None = None,
    skills: Sequence[str] = (),
) -> LiveLearner:
    """A session's recordings fed to a :class:`LiveLearner` stage by stage
    (a killed session rebuilt; what ``train_from_recordings`` is checked
    against)."""
    recordings = _session_order(list(recordings))
    if not recordings:
        raise RecordingError("no recordings were given.")
    learner = LiveLearner(recordings[0].discretizer, skills, settings=settings)
    for recording in recordings:
        learner.new_demonstration()
        for position, stage in enumerate(recording.stages):
            learner.stage(stage, autonomous=position in recording.autonomous)
    return learner
