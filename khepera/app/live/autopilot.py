"""PSL at the wheel of a live session when asked."""

from __future__ import annotations

from collections import deque

import math

from khepera.errors import ModelError
from khepera.events import is_action
from khepera.stage import Stage


from khepera.app.live.learner import (
    LiveLearner,
)


# -- driving --------------------------------------------------------------------


def _controller(learner: LiveLearner):
    """The controller PSL drives with, the same as ``khepera drive``'s: the
    hierarchical one (the gate's lambdas choose which taught skill's
    library drives) once a skill has been taught, else flat PSL over the
    session's library H."""
    from khepera.app.control import controller_for

    if learner.taught_skills:
        try:
            return controller_for(learner.model(), "gated")
        except ModelError:
            pass
    return controller_for(learner, "flat")


#: Stages of recent history a controller built at a hand-over is warmed
#: with (30 s at 10 Hz: longer than any hypothesis a session's library holds
#: in practice, so the controller knows the context as if it had followed).
WARM_STAGES = 300


class Autopilot:
    """PSL at the wheel when asked: the controller of :func:`_controller`
    (``khepera drive``'s), stepped with the stream every stage (whoever
    drives) and built anew at each hand-over (:meth:`take_over`) over what
    has been taught so far, warmed with the last :data:`WARM_STAGES`
    stages, so that it knows the context.

    :meth:`next_action` returns the controller's action, or (0, 0) with
    :attr:`stopped_why` set when PSL has nothing to predict (no hypothesis
    of H matches the recent events and none names an action).
    """

    def __init__(self, learner: LiveLearner):
        self.learner = learner
        self.controller = _controller(learner)
        self.stopped_why: str | None = None
        self.predicted: tuple[int, int] = (0, 0)
        self._recent: deque = deque(maxlen=WARM_STAGES)

    def step(self, last: Stage | None) -> tuple[int, int]:
        """Push the last stage into the controller and get its next action."""
        if last is not None:
            self._recent.append(last)
        return self._predicted(self.controller.next_action(last), last)

    def take_over(self) -> tuple[int, int]:
        """PSL takes the wheels: a controller built now, over the libraries
        as taught so far (a controller's trackers built earlier do not see
        the skills' libraries that grew since), warmed with the recent
        stages; returns its action after the last stage it has seen.
        Autonomous stages are not learned, so it stays current until the
        teacher takes back and teaches more."""
        self.controller = _controller(self.learner)
        action, last = None, None
        for last in self._recent:
            action = self.controller.next_action(last)
        return self._predicted(action, last)

    def _predicted(self, action, last: Stage | None) -> tuple[int, int]:
        self.predicted = (0, 0) if action is None else tuple(action)
        self.stopped_why = None
        if last is not None and self._nothing_to_predict():
            self.predicted = (0, 0)
            self.stopped_why = (
                "PSL has nothing to predict here (no hypothesis matches the last events): stopped"
            )
        return self.predicted

    def _nothing_to_predict(self) -> bool:
        flag = getattr(self.controller, "nothing_to_predict", None)
        if flag is not None:
            return bool(flag() if callable(flag) else flag)
        tracker = getattr(self.controller, "tracker", None)
        if tracker is None:
            return False
        predicted = tracker.predict()
        if predicted is not None and is_action(predicted):
            return False
        return not any(is_action(e) for e in tracker.predict_proba())

    def skill(self) -> str | None:
        """The skill the controller thinks it is doing: its own word when it
        has one (a hierarchical controller), else the live PSLH lambda's
        most responsible skill."""
        own = getattr(self.controller, "driving", None)
        if getattr(self.controller, "kind", None) == "gated" and isinstance(own, str):
            return own
        lambdas = self.learner.lambdas()
        if not lambdas or not self.learner.taught_skills:
            return None
        best = max(lambdas, key=lambda s: (lambdas[s], s))
        return best if math.isfinite(lambdas[best]) else None
