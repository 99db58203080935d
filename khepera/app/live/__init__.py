"""Learning live: the robot learns while it is taught (``khepera teleop
--learn``, ``khepera learn --teacher``). docs/live.md has the whole story.

:class:`LiveLearner` is a stage subscriber, pure of I/O (but :meth:`save`):
every stage a person (or the scripted teacher) drove goes into the learners
as it arrives, through ``PSL.learn_one``:

- the library of each skill marked at that stage (PSLE's and the Bayes
  filter's, shared as ``khepera train`` shares them);
- the library H of the whole session (PSLH's, and the controller's).

Demonstrations, exactly as ``khepera train --marks`` cuts them from the
recordings (:func:`train_from_recordings`):

- a *run* is a maximal stretch of taught stages inside one recording: H's
  history is reset at its start. A run ends at a stage the robot drove
  itself (autonomous), at :meth:`LiveLearner.new_demonstration` (a new
  recording file) and at the end;
- a *demonstration of skill s* is a maximal stretch of consecutive stages
  of one run marked ``s``: the history of s's library is reset at its start.

Stages the robot drives itself are not learned (learning from its own
mistakes would reinforce them); the teacher's corrections afterwards are a
new run, learned as demonstration.

The recognizers follow the growing libraries incrementally: PSLE and the
Bayes filter read the skill libraries through their trackers (which see a
library grow); PSLH's demonstration profile (n_s(h), how often hypothesis h
is the best correct one b(i) over s's demonstrations, and N_s, their
length) is kept exact as H grows: a new hypothesis ``X => I`` of length L is
always made one longer than h_c, the longest matching hypothesis with head
I (the paper's Algorithm 1), so the only positions whose b(i) changes are
those whose b(i) is h_c and whose event L places back is X's first; the
positions are kept grouped by (b(i), that event), so a change costs the
positions that move, never a pass over the demonstrations. Every setting
``khepera train`` would choose on validation runs (nu, the Bayes filter's
parameters) is fixed (:class:`LiveSettings`): the same values given to
``khepera train --marks`` build the same model, to the last count.
"""

from __future__ import annotations

from khepera.app.live.learner import (
    LIVE_METHODS as LIVE_METHODS,
    DEFAULT_SWITCH as DEFAULT_SWITCH,
    DEFAULT_TEMPERING as DEFAULT_TEMPERING,
    DEFAULT_EPSILON as DEFAULT_EPSILON,
    _SKILL_BITS as _SKILL_BITS,
    _SKILL_MASK as _SKILL_MASK,
    LiveSettings as LiveSettings,
    _training as _training,
    _model as _model,
    _PSLHWindow as _PSLHWindow,
    LiveLearner as LiveLearner,
)
from khepera.app.live.replay import (
    _session_order as _session_order,
    demonstrations_from_recordings as demonstrations_from_recordings,
    train_from_recordings as train_from_recordings,
    replay_recordings as replay_recordings,
)
from khepera.app.live.autopilot import (
    _controller as _controller,
    WARM_STAGES as WARM_STAGES,
    Autopilot as Autopilot,
)

__all__ = [
    "LiveLearner",
    "LiveSettings",
    "Autopilot",
    "LIVE_METHODS",
    "train_from_recordings",
    "replay_recordings",
    "demonstrations_from_recordings",
]
