"""What the rules of :mod:`khepera.app.control.rules` and
:mod:`khepera.app.control.spins` read and change: the driver, as the rules
see it, and the decision under way at one stage. Its own module so that
every module of rules can name both without importing another.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from khepera.events import Discretizer

    from .plans import SkillLimits, SkillPlan
    from .state import DriverState


class LibraryDriver(Protocol):
    """What the rules read and change of the driver
    (:class:`khepera.app.control.driver.LibraryDriver`, which walks them; it
    imports this module, so the rules name it by what they use)."""

    state: DriverState
    plans: dict[str, SkillPlan]
    discretizer: Discretizer
    settle_stages: int
    hand_stop_stages: int
    deadlock_stages: int
    limits: SkillLimits

    def moved(self, a: tuple, b: tuple) -> bool: ...
    def library_for(self, name: str) -> str: ...
    def moving_choice(self, name: str) -> str | None: ...
    def frequent_spin(self, name: str) -> tuple[int, int]: ...


@dataclass
class Decision:
    """The action under way for skill ``name`` at one stage, as the rules
    make it: ``predicted`` (its symbol) and ``pair`` (its wheel speeds)."""

    name: str
    predicted: str
    pair: tuple[int, int]
    actions: Any
    #: The action is not the plain Algorithm 2 prediction.
    fallback: bool = False
    #: ``settle`` made this stop: no later rule makes it a move.
    held: bool = False
    #: ``turn`` chose this turn.
    turned_now: bool = False
    #: ``deadlock`` chose this move: the way out of a wait nothing ends.
    way_out: bool = False
    #: ``keep-ahead`` chose this move: no part of the skill (rule ``slip-unseen``).
    kept_ahead: bool = False
    #: ``keep-clear`` chose this move: no part of the skill (rule ``clear-unseen``).
    kept_clear: bool = False

    def take_symbol(self, symbol: str) -> None:
        self.predicted, self.pair = symbol, self.actions.pair(symbol)

    def take_pair(self, pair: tuple[int, int]) -> None:
        self.pair, self.predicted = pair, self.actions.symbol(pair)


__all__ = ["Decision", "LibraryDriver"]
