"""What the keys mean, as a pure state machine (no terminal, no robot).

:class:`KeyboardControl` turns key presses into the latched action, the speed
level, the skill marks and requests for the app (record, teacher's hands,
quit). Time comes in as an argument (seconds on the loop's clock), so the
dead-man timeout is tested in virtual time.

Latching: a drive key sets the action until the next drive or stop key (a
terminal sends no key-up events, so "hold to drive" is only possible through
the key's auto-repeat, which is what the dead-man timeout uses: with
``deadman`` seconds set, no key at all for that long stops the robot).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from khepera.errors import ConfigError

from teleop.keymap import MARK_KEYS, STOP, KeyMap
from teleop.keys import describe_key


@dataclass(frozen=True)
class Effect:
    """What one key did.

    ``kind``: ``"drive"``, ``"level"``, ``"mark"``, ``"skill"``, ``"deadman"``
    (handled here), or a request the app carries out: ``"record"``,
    ``"load"``, ``"unload"``, ``"quit"``, and with live learning
    ``"handover"`` and ``"save"``; ``"unbound"`` for a key that means
    nothing. ``message``: one line for the screen.
    """

    kind: str
    message: str
    key: str | None = None


class KeyboardControl:
    """The teleoperation state: latched action, level, marks, file skill.

    Args:
        keymap: the key map.
        skills: the skill names ``1``..``9`` toggle marks for (at most 9).
        deadman: seconds without any key after which the robot stops, or
            None (latch forever).
        file_skill: the skill of the next recording file (None: a full-task
            run with several skills); ``s`` cycles it through ``skills``.
        learning: the keys of live learning (:data:`LEARN_KEYS`: ``p`` hands
            over to PSL and back, ``w`` writes the model) are bound; a key
            map that uses them is refused.
    """

    def __init__(
        self,
        keymap: KeyMap,
        skills: Sequence[str] = (),
        deadman: float | None = None,
        file_skill: str | None = None,
        learning: bool = False,
    ):
        if len(skills) > len(MARK_KEYS):
            raise ConfigError(
                f"at most {len(MARK_KEYS)} skills can have mark keys (1-9), got {len(skills)}."
            )
        if deadman is not None and not deadman > 0:
            raise ConfigError(f"the dead-man timeout must be > 0 seconds, got {deadman!r}.")
        if learning:
            for key in LEARN_KEYS:
                if keymap.drive_key(key) is not None or keymap.command(key) is not None:
                    raise ConfigError(
                        f"the key map binds {describe_key(key)}, which live "
                        f"learning needs ({LEARN_KEYS[key]}); bind it to "
                        f"nothing in the key map to use --learn."
                    )
        self.learning = learning
        self.keymap = keymap
        self.skills = tuple(skills)
        self.deadman = deadman
        self.file_skill = file_skill
        self.level = keymap.start_level
        self.drive_key: str | None = None
        self.action: tuple[int, int] = STOP
        self.marks: set[str] = set()
        self.last_key_time: float | None = None

    def press(self, key: str, now: float) -> Effect:
        """Handle one key pressed at ``now`` (seconds)."""
        self.last_key_time = now
        keymap = self.keymap
        drive = keymap.drive_key(key)
        if drive is not None:
            self.drive_key = drive
            self.action = keymap.speed(drive, self.level)
            if self.action == STOP:
                self.drive_key = None
            return Effect(
                "drive", f"{describe_key(key)}: wheels {self.action[0]:+d},{self.action[1]:+d}", key
            )
        command = keymap.command(key)
        if command in ("faster", "slower"):
            return self._change_level(+1 if command == "faster" else -1, key)
        if command == "skill":
            choices = (None, *self.skills)
            index = choices.index(self.file_skill) if self.file_skill in choices else 0
            self.file_skill = choices[(index + 1) % len(choices)]
            return Effect(
                "skill", f"next recording: skill {self.file_skill or '(none: full task)'}", key
            )
        if command is not None:
            return Effect(command, COMMAND_MESSAGES[command], key)
        if self.learning and key in LEARN_KEYS:
            return Effect(LEARN_COMMANDS[key], LEARN_KEYS[key], key)
        if key in MARK_KEYS:
            index = MARK_KEYS.index(key)
            if index >= len(self.skills):
                return Effect("unbound", f"{key}: no skill {index + 1} (give --skills)", key)
            skill = self.skills[index]
            if skill in self.marks:
                self.marks.discard(skill)
                return Effect("mark", f"mark {skill} off", key)
            self.marks.add(skill)
            return Effect("mark", f"mark {skill} on", key)
        return Effect("unbound", f"{describe_key(key)}: not bound", key)

    def _change_level(self, step: int, key: str) -> Effect:
        count = len(self.keymap.levels)
        new = self.level + step
        if not 0 <= new < count:
            which = "fastest" if step > 0 else "slowest"
            if count == 1:
                return Effect("level", "one speed level only (the key map's action set)", key)
            return Effect("level", f"already at the {which} level {self.level + 1}/{count}", key)
        self.level = new
        if self.drive_key is not None:
            # As in teleop_twist_keyboard: a speed change applies at once.
            self.action = self.keymap.speed(self.drive_key, new)
        return Effect("level", f"speed level {new + 1}/{count}", key)

    def tick(self, now: float) -> Effect | None:
        """Check the dead-man timeout at ``now``; stops and says so once."""
        if self.deadman is None or self.action == STOP:
            return None
        since = self.last_key_time
        if since is not None and now - since < self.deadman:
            return None
        self.action = STOP
        self.drive_key = None
        return Effect("deadman", f"dead-man: no key for {self.deadman:g} s, stopped")

    def stop(self) -> None:
        """Unlatch: the action is (0, 0)."""
        self.action = STOP
        self.drive_key = None


COMMAND_MESSAGES = {
    "record": "record",
    "load": "teacher: load the cylinder",
    "unload": "teacher: unload the cylinder",
    "quit": "quit",
}

#: The keys of live learning (``teleop --learn``), and what each does.
LEARN_KEYS = {"p": "hand over to PSL / take back", "w": "write (save) the model now"}
LEARN_COMMANDS = {"p": "handover", "w": "save"}

__all__ = ["KeyboardControl", "Effect", "LEARN_KEYS"]
