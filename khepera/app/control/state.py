"""The driver's mutable state, one dataclass (:class:`DriverState`): what the
driver has seen since its last reset and what its rules remember. A reset
is a fresh instance; nothing else of the driver changes while it drives
(its libraries, plans and switches are fixed when it is built)."""

from __future__ import annotations

from dataclasses import dataclass, field

from khepera.app.calibration import StillCalibration

from ._events import STOP
from .rejudge import PendingStop


@dataclass
class RestTurn:
    """What rule ``rest-turn`` remembers (:mod:`.restturn`): the last turn
    on the spot the library made (its wheel pair and stages), and, once the
    rule turns, its way and the stages it has turned."""

    spin: tuple[int, int] | None = None
    run: int = 0
    way: tuple[int, int] | None = None
    taps: int = 0
    #: Stages the rule changed (a counter for a display or a benchmark).
    acted: int = 0


@dataclass
class DriverState:
    """Everything a :class:`~khepera.app.control.driver.LibraryDriver`
    changes while it drives. Stages are 0.1 s; readings raw IR counts."""

    # -- counters a display or a benchmark reads
    #: Stages whose action was not the plain Algorithm 2 prediction.
    fallbacks: int = 0
    #: Deadlocks detected (rule ``deadlock``).
    deadlocks: int = 0
    #: Stages predicted.
    stages: int = 0
    #: Observations replaced by the nearest known one (rule ``nearest-observation``).
    substitutions: int = 0
    #: Moves held back while something moved next to the robot (rule ``settle``).
    holds: int = 0
    #: Stages the held turn after the hands changed (rule ``turn``).
    turned: int = 0
    #: Stages the push changed (rule ``push``), and those its end changed.
    pushes_held: int = 0
    capped: int = 0
    #: Forward keys turned into an arc away from a wall (rule ``keep-clear``).
    steered: int = 0
    #: Forward keys arced towards the closer front sensor (rule ``face-ahead``).
    faced: int = 0
    #: Pushing keys turned towards the object's closer side (rule ``keep-ahead``).
    kept_ahead: int = 0
    #: The next stage carries a move of ``keep-ahead``'s, which the libraries
    #: are not shown (rule ``slip-unseen``); how many stages were so kept from them.
    unseen_next: bool = False
    unseen: int = 0
    #: Forward moves turned on the spot away from something ahead (rule ``turn-away``).
    turned_away: int = 0
    #: Spins turned into arcs (rule ``spin-cap``) and held (rule ``spin-hold``).
    spins_capped: int = 0
    spins_held: int = 0
    #: Pushing keys turned to aim past the object, and the turn's way while
    #: it is held (rule ``aim-past``: 1 left, -1 right, 0 none), and
    #: whether this push (something close ahead since) has aimed already.
    aimed: int = 0
    aiming: int = 0
    aimed_push: bool = False
    #: Stages in a row driven forward reading the driving skill's end cue,
    #: whether rule ``end-cue`` ended the drive (until the cue is no longer
    #: read), how many drives it ended and how many forward moves it stopped.
    cue_run: int = 0
    cue_ended: bool = False
    cue_ends: int = 0
    cue_stops: int = 0
    #: Hand episodes seen.
    hand_episodes: int = 0

    # -- what the last prediction was
    #: True after a prediction for which the library had no action at all.
    nothing_to_predict: bool = False
    last_symbol: str | None = None
    last_pair: tuple[int, int] = STOP
    #: The skill asked last (:meth:`LibraryDriver.predict`).
    driving_now: str | None = None

    # -- the stream of stages
    #: The robot has moved since the reset (rule ``idle-start``).
    moved: bool = False
    #: The last stage repeated the stop stage before it (a wait goes on).
    repeated_wait: bool = False
    last_stage: tuple | None = None
    #: library -> the events its tracker took (kept for the deadlock's look back).
    events: dict = field(default_factory=dict)
    #: The last observation symbol and raw readings.
    observation: str | None = None
    readings: tuple = ()
    was_stopped: bool = False
    #: The last stage was a push.
    pushed_last: bool = False
    #: The spin the last stages turned (None: the last was no spin), how
    #: many stages in a row, and how many spins began since the skill
    #: asked last (``spin_skill``) took over (rules ``spin-cap``, ``spin-hold``).
    spin_pair: tuple[int, int] | None = None
    spin_run: int = 0
    spins_begun: int = 0
    spin_skill: str | None = None
    #: The last spin and the still view's turn after it (rule ``rest-turn``).
    rest_turn: RestTurn = field(default_factory=RestTurn)

    # -- settle and deadlock
    #: Stages stopped with an unchanged observation, since which observation
    #: and readings, and where each library's history was when that began.
    still: int = 0
    still_from: str = ""
    still_readings: tuple = ()
    wait_began: dict = field(default_factory=dict)
    #: The stage at which the still robot's view last changed, and from what.
    changed_at: int = -(1 << 30)
    scene_from: tuple = ()
    in_deadlock: bool = False
    deadlock_from: str = ""

    #: The robot's own noise, estimated from its first still stages (rule
    #: ``robot-noise``; for a model without calibration the only estimate).
    still_noise: StillCalibration = field(default_factory=StillCalibration)

    # -- hand episodes and what follows them
    stop_run: int = 0
    stop_changed: bool = False
    stop_readings: tuple = ()
    #: The stop's readings while the robot's own noise is not yet measured
    #: (rule ``rejudge-stop``).
    pending_stop: PendingStop = field(default_factory=PendingStop)
    #: The skill that drove when the last hands acted (its plan follows).
    hand_owner: str | None = None
    after_hand_moving: int = 0
    after_hand_forward: int = 0
    after_hand_turn: int = 0
    turning_after_hand: bool = False
    #: The way round of the turn after the hands, and the one chosen at the
    #: first move after them (before the episode is counted).
    turn_way: tuple[int, int] | None = None
    pending_way: tuple[int, int] | None = None
