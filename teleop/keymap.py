"""The teleoperation key map: which key drives how, and which key does what.

The default is the layout of ROS ``teleop_twist_keyboard``::

    u i o      forward-left   forward   forward-right
    j k l      spin left      stop      spin right
    m , .      back-left      back      back-right

with ``k`` or Space to stop, the arrow keys for forward, back and the two
spins, ``q``/``z`` for the next faster / slower speed level, and Ctrl-C to
quit. Each *level* binds the same drive keys to (left, right) wheel speeds,
pulses per 10 ms. The action alphabet recorded with the demonstrations is
built from the key map (:meth:`KeyMap.action_set`: every level's pairs plus
the stop pair), so no key can command an action the recordings cannot
name. The default map has one level, exactly
:data:`khepera.events.DEFAULT_ACTIONS` (the paper's alphabet of about ten
actions); a map with more levels makes a bigger alphabet, and models trained
on one alphabet refuse recordings of another.

Besides driving: ``r`` starts and stops a recording, ``1``..``9`` toggle the
skill marks (digits are reserved for that and cannot be bound), ``s`` picks
the skill of the next recording file, and on the simulated robot ``L`` and
``U`` are the teacher's hands (load the cylinder onto the robot, unload it).

A key-map file is JSON; every field is optional and defaults as above (a
default alias or command key the file uses for driving is left out; what
the file binds itself must not clash). docs/teleop.md has an example::

    {"levels": [{"u": [3, 5], "i": [5, 5], ...}, {"u": [5, 8], ...}],
     "start_level": 0,
     "aliases": {"space": "k", "up": "i", "down": ",", "left": "j", "right": "l"},
     "commands": {"faster": ["q"], "slower": ["z"], "record": ["r"], "skill": ["s"],
                  "load": ["L"], "unload": ["U"], "quit": ["ctrl-c"]}}

Any problem is a :class:`khepera.errors.ConfigError` naming the file, the
place in it and what is wrong.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from khepera.errors import ConfigError
from khepera.events import TELEOP_KEYS, ActionSet, is_int
from khepera.protocol import SPEED_MAX

from teleop.keys import describe_key, is_key_name

STOP = (0, 0)

#: Commands a key can be bound to, and what each does (shown on screen).
COMMANDS = {
    "faster": "next faster speed level",
    "slower": "next slower speed level",
    "record": "start / stop recording",
    "skill": "skill of the next recording file",
    "load": "teacher: load the cylinder (sim)",
    "unload": "teacher: unload the cylinder (sim)",
    "quit": "quit (motors stop)",
}
DEFAULT_COMMANDS: dict[str, tuple[str, ...]] = {
    "faster": ("q",),
    "slower": ("z",),
    "record": ("r",),
    "skill": ("s",),
    "load": ("L",),
    "unload": ("U",),
    "quit": ("ctrl-c",),
}
DEFAULT_ALIASES: dict[str, str] = {"space": "k", "up": "i", "down": ",", "left": "j", "right": "l"}
#: Keys that toggle skill marks: ``1`` is the first skill of ``--skills``.
MARK_KEYS = tuple("123456789")
#: How the drive keys are laid out on screen (ROS teleop_twist_keyboard).
LAYOUT = (("u", "i", "o"), ("j", "k", "l"), ("m", ",", "."))

_FIELDS = {"format", "version", "levels", "start_level", "aliases", "commands"}
FORMAT = "khepera-keymap"
VERSION = 1


class _Problem(Exception):
    """A problem at a place in the map, before the file name is known."""

    def __init__(self, place: str, problem: str):
        super().__init__(f"{place}: {problem}" if place else problem)


def _pair(value: Any, place: str) -> tuple[int, int]:
    if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(is_int(v) for v in value)):
        raise _Problem(
            place,
            f"{json.dumps(value) if _jsonable(value) else value!r} is not a "
            "[left, right] pair of integer speeds",
        )
    for speed in value:
        if not -SPEED_MAX <= speed <= SPEED_MAX:
            raise _Problem(
                place, f"speed {speed} is outside -{SPEED_MAX}..{SPEED_MAX} pulses per 10 ms"
            )
    return int(value[0]), int(value[1])


def _jsonable(value: Any) -> bool:
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return False
    return True


def _key(name: Any, place: str) -> str:
    if not is_key_name(name):
        raise _Problem(
            place,
            f"{name!r} is not a key name (one character, or one of space, "
            "enter, tab, backspace, esc, up, down, left, right, home, end, "
            "pgup, pgdn, insert, delete, ctrl-a..ctrl-z)",
        )
    if name in MARK_KEYS:
        raise _Problem(place, f"the digit {name!r} is reserved for toggling skill marks")
    return name


def _check(levels, aliases, commands) -> None:
    """Consistency of a whole map; raises _Problem."""
    if not levels:
        raise _Problem("levels", "there is no speed level")
    drive_keys = set(levels[0])
    for index, level in enumerate(levels):
        if set(level) != drive_keys:
            differ = sorted(set(level) ^ drive_keys)
            raise _Problem(
                f"levels[{index}]",
                f"it binds other keys than levels[0] "
                f"({', '.join(differ)}); every level must "
                "bind the same drive keys",
            )
    for name, target in aliases.items():
        if target not in drive_keys:
            raise _Problem(f"aliases.{name}", f"{target!r} is not a drive key of the levels")
        if name in drive_keys:
            raise _Problem(f"aliases.{name}", f"{name!r} is already a drive key")
    owner: dict[str, str] = {k: "a drive key" for k in drive_keys}
    owner.update({k: "an alias" for k in aliases})
    for command, keys in commands.items():
        for key in keys:
            if key in owner:
                raise _Problem(
                    f"commands.{command}", f"{describe_key(key)} is already {owner[key]}"
                )
            owner[key] = f"the key of {command!r}"
    if not commands.get("quit"):
        raise _Problem("commands.quit", "no key quits; bind at least one (e.g. ctrl-c)")


@dataclass(frozen=True)
class KeyMap:
    """A validated key map.

    Attributes:
        levels: speed levels, slowest first by convention; each maps drive
            keys to (left, right) pulses per 10 ms, all binding the same keys.
        start_level: the level the app starts at.
        aliases: key -> drive key it acts as (Space for ``k``, the arrows).
        commands: command name (see :data:`COMMANDS`) -> its keys.
    """

    levels: tuple[Mapping[str, tuple[int, int]], ...]
    start_level: int = 0
    aliases: Mapping[str, str] = field(default_factory=dict)
    commands: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            _check(self.levels, self.aliases, self.commands)
        except _Problem as problem:
            raise ConfigError(f"key map: {problem}.") from None

    # -- construction -----------------------------------------------------

    @classmethod
    def default(cls) -> KeyMap:
        """The ROS teleop_twist_keyboard layout at the speeds of
        :data:`khepera.events.TELEOP_KEYS`, one level."""
        return cls(
            levels=(dict(TELEOP_KEYS),),
            aliases=dict(DEFAULT_ALIASES),
            commands=dict(DEFAULT_COMMANDS),
        )

    @classmethod
    def from_dict(cls, data: Any, source: str = "key map") -> KeyMap:
        """Validate decoded JSON; ``source`` names it in errors (a file name)."""
        try:
            return cls._from_dict(data)
        except _Problem as problem:
            raise ConfigError(f"{source}: {problem}.") from None

    @classmethod
    def _from_dict(cls, data: Any) -> KeyMap:
        if not isinstance(data, dict):
            raise _Problem("", f"the top level is {type(data).__name__}, not a JSON object")
        unknown = sorted(set(data) - _FIELDS, key=str)
        if unknown:
            raise _Problem(
                "", f"unknown field {unknown[0]!r} (known: {', '.join(sorted(_FIELDS))})"
            )
        if "format" in data and data["format"] != FORMAT:
            raise _Problem("format", f"{data['format']!r} is not {FORMAT!r}")
        if "version" in data and data["version"] != VERSION:
            raise _Problem(
                "version",
                f"{data['version']!r} is not supported (this program reads version {VERSION})",
            )
        default = cls.default()
        levels_data = data.get("levels", [dict(level) for level in default.levels])
        if not isinstance(levels_data, list) or not levels_data:
            raise _Problem("levels", "it must be a non-empty list of {key: [left, right]} objects")
        levels = []
        for index, level in enumerate(levels_data):
            place = f"levels[{index}]"
            if not isinstance(level, dict) or not level:
                raise _Problem(place, "it must be a non-empty {key: [left, right]} object")
            levels.append(
                {
                    _key(name, f"{place}, key {name!r}"): _pair(pair, f"{place}.{name}")
                    for name, pair in level.items()
                }
            )
        drive_keys = set(levels[0])
        if "aliases" in data:
            aliases_data = data["aliases"]
            if not isinstance(aliases_data, dict):
                raise _Problem("aliases", "it must be a {key: drive key} object")
        else:
            # The default aliases, for the drive keys this map has.
            aliases_data = {
                k: v for k, v in DEFAULT_ALIASES.items() if v in drive_keys and k not in drive_keys
            }
        aliases = {
            _key(name, f"aliases, key {name!r}"): target for name, target in aliases_data.items()
        }
        commands_data = data.get("commands", {})
        if not isinstance(commands_data, dict):
            raise _Problem("commands", "it must be a {command: [keys]} object")
        # Defaults for the commands the file does not bind, less the keys the
        # file drives with (a WASD map takes "s" from "skill").
        taken = set(drive_keys) | set(aliases)
        commands = {
            name: tuple(k for k in keys if k not in taken)
            for name, keys in DEFAULT_COMMANDS.items()
        }
        for name, keys in commands_data.items():
            if name not in COMMANDS:
                raise _Problem(
                    "commands", f"unknown command {name!r} (known: {', '.join(COMMANDS)})"
                )
            if isinstance(keys, str):
                keys = [keys]
            if not isinstance(keys, list):
                raise _Problem(f"commands.{name}", f"{keys!r} is not a list of key names")
            commands[name] = tuple(_key(k, f"commands.{name}") for k in keys)
        start = data.get("start_level", 0)
        if not is_int(start) or not 0 <= start < len(levels):
            raise _Problem("start_level", f"{start!r} is not a level number 0..{len(levels) - 1}")
        _check(levels, aliases, commands)
        return cls(levels=tuple(levels), start_level=start, aliases=aliases, commands=commands)

    @classmethod
    def load(cls, path: str | os.PathLike) -> KeyMap:
        """Read a key-map file (JSON)."""
        name = os.fspath(path)
        try:
            with open(path, "rb") as file:
                raw = file.read()
        except OSError as error:
            raise ConfigError(
                f"key map {name}: cannot read it ({error.strerror or error})."
            ) from None
        try:
            data = json.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as error:
            raise ConfigError(f"key map {name}: byte {error.start} is not UTF-8 text.") from None
        except json.JSONDecodeError as error:
            raise ConfigError(
                f"key map {name}: line {error.lineno}, column {error.colno}: "
                f"not valid JSON ({error.msg})."
            ) from None
        except RecursionError:
            raise ConfigError(f"key map {name}: nested too deeply to be a key map.") from None
        return cls.from_dict(data, source=f"key map {name}")

    def to_dict(self) -> dict:
        """The JSON form (what :meth:`from_dict` reads; saved in recordings)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "levels": [{k: list(v) for k, v in level.items()} for level in self.levels],
            "start_level": self.start_level,
            "aliases": dict(self.aliases),
            "commands": {k: list(v) for k, v in self.commands.items()},
        }

    # -- lookups --------------------------------------------------------------

    def action_set(self) -> ActionSet:
        """The action alphabet of this map: every level's pairs and the stop
        pair (0, 0), in order of first appearance."""
        pairs: list[tuple[int, int]] = []
        for level in self.levels:
            for pair in level.values():
                if pair not in pairs:
                    pairs.append(pair)
        if STOP not in pairs:
            pairs.append(STOP)
        return ActionSet(pairs)

    def drive_key(self, key: str) -> str | None:
        """The drive key ``key`` acts as (itself or its alias target), or None."""
        if key in self.levels[0]:
            return key
        return self.aliases.get(key)

    def command(self, key: str) -> str | None:
        for name, keys in self.commands.items():
            if key in keys:
                return name
        return None

    def speed(self, drive_key: str, level: int) -> tuple[int, int]:
        return self.levels[level][drive_key]

    def help_lines(self, level: int | None = None) -> list[str]:
        """The map as a few lines of text, for the screen: the drive grid at
        ``level`` (default the start level), the aliases, the commands."""
        level = self.start_level if level is None else level
        speeds = self.levels[level]
        lines = []
        drive_keys = set(speeds)
        for row in LAYOUT:
            cells = [f"{k} {speeds[k][0]:+d},{speeds[k][1]:+d}" if k in speeds else "" for k in row]
            if any(cells):
                lines.append("  ".join(f"{c:<9}" for c in cells).rstrip())
        extra = sorted(drive_keys - {k for row in LAYOUT for k in row})
        if extra:
            lines.append("  ".join(f"{k} {speeds[k][0]:+d},{speeds[k][1]:+d}" for k in extra))
        if self.aliases:
            lines.append(
                ", ".join(f"{describe_key(a)}={describe_key(t)}" for a, t in self.aliases.items())
            )
        for name, keys in self.commands.items():
            if keys:
                lines.append(f"{'/'.join(describe_key(k) for k in keys)}: {COMMANDS[name]}")
        lines.append("1-9: toggle skill marks")
        return lines


__all__ = ["KeyMap", "COMMANDS", "DEFAULT_COMMANDS", "DEFAULT_ALIASES", "MARK_KEYS", "STOP"]
