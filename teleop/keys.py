"""Key names, the terminal's byte stream decoded into them, and key sources.

A key is named by a string: a printable character is itself (``"i"``,
``","``, ``"L"``, ``"1"``); the others have names: ``"space"``, ``"enter"``,
``"tab"``, ``"backspace"``, ``"esc"``, ``"up"``, ``"down"``, ``"left"``,
``"right"``, ``"home"``, ``"end"``, ``"pgup"``, ``"pgdn"``, ``"insert"``,
``"delete"``, ``"ctrl-a"`` .. ``"ctrl-z"`` (less ``ctrl-h``, ``ctrl-i``,
``ctrl-j``, ``ctrl-m``, which terminals send as backspace, tab and enter).
An escape sequence this decoder does not know is ``"unknown"``.

:class:`KeyDecoder` is sans-I/O: bytes in (any chunking), key names out.
:class:`KeySource` is what the app reads keys from; :class:`ScriptedKeys`
plays a script (tests, demos), :class:`teleop.terminal.TerminalKeys` reads a
real terminal.

>>> KeyDecoder().feed(b"i\\x1b[A ,\\x03")
['i', 'up', 'space', ',', 'ctrl-c']
"""

from __future__ import annotations

import string
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from khepera.clock import Clock

ESC = 0x1B

#: Named keys that are one byte (besides the ctrl-letters).
_SINGLE_BYTE = {
    0x20: "space",
    0x0D: "enter",
    0x0A: "enter",
    0x09: "tab",
    0x7F: "backspace",
    0x08: "backspace",
}
#: The final byte of ``ESC [`` or ``ESC O`` sequences without parameters.
_FINAL = {"A": "up", "B": "down", "C": "right", "D": "left", "H": "home", "F": "end"}
#: ``ESC [ n ~`` sequences (vt220 and xterm, rxvt).
_TILDE = {
    "1": "home",
    "7": "home",
    "2": "insert",
    "3": "delete",
    "4": "end",
    "8": "end",
    "5": "pgup",
    "6": "pgdn",
}

NAMED_KEYS = frozenset(
    {"space", "enter", "tab", "backspace", "esc", "unknown", "insert", "delete", "pgup", "pgdn"}
    | set(_FINAL.values())
    | {f"ctrl-{c}" for c in string.ascii_lowercase if c not in "hijm"}
)

#: What each named key sends on a usual terminal (xterm, tmux), for tests and
#: scripts that type into a real terminal.
KEY_BYTES = {
    "space": b" ",
    "enter": b"\r",
    "tab": b"\t",
    "backspace": b"\x7f",
    "esc": b"\x1b",
    "up": b"\x1b[A",
    "down": b"\x1b[B",
    "right": b"\x1b[C",
    "left": b"\x1b[D",
    "home": b"\x1b[H",
    "end": b"\x1b[F",
    "insert": b"\x1b[2~",
    "delete": b"\x1b[3~",
    "pgup": b"\x1b[5~",
    "pgdn": b"\x1b[6~",
    **{f"ctrl-{c}": bytes([ord(c) - 0x60]) for c in string.ascii_lowercase if c not in "hijm"},
}


def is_key_name(name: object) -> bool:
    """Whether ``name`` names a key: one printable character (not a space:
    that is ``"space"``) or one of :data:`NAMED_KEYS`."""
    if not isinstance(name, str):
        return False
    if len(name) == 1:
        return name.isprintable() and not name.isspace()
    return name in NAMED_KEYS and name != "unknown"


def key_bytes(name: str) -> bytes:
    """The bytes a terminal sends for the key ``name`` (UTF-8 for characters)."""
    if len(name) == 1:
        return name.encode("utf-8")
    try:
        return KEY_BYTES[name]
    except KeyError:
        raise ValueError(f"{name!r} is not a key name") from None


def _utf8_length(first: int) -> int:
    """Bytes of the UTF-8 sequence that starts with ``first`` (1 if invalid)."""
    if first >= 0xF0:
        return 4 if first < 0xF8 else 1
    if first >= 0xE0:
        return 3
    if first >= 0xC0:
        return 2
    return 1


class KeyDecoder:
    """Terminal bytes to key names, across any chunking.

    A lone ESC is ambiguous (the Esc key, or the start of an arrow key's
    sequence whose rest has not arrived): :meth:`feed` keeps it pending, and
    the caller calls :meth:`flush` when no more bytes came within a short
    wait, which turns what is pending into keys.
    """

    def __init__(self) -> None:
        self._pending = bytearray()

    @property
    def pending(self) -> bool:
        """Whether an incomplete sequence waits for more bytes."""
        return bool(self._pending)

    def feed(self, data: bytes) -> list[str]:
        """The keys completed by ``data``."""
        self._pending += data
        keys: list[str] = []
        while self._pending:
            taken = self._take(final=False)
            if taken is None:
                break
            length, key = taken
            del self._pending[:length]
            if key is not None:
                keys.append(key)
        return keys

    def flush(self) -> list[str]:
        """End of a burst: whatever is pending becomes keys (a lone ESC is
        the Esc key; a cut sequence is ``"esc"`` and then its characters)."""
        keys: list[str] = []
        while self._pending:
            taken = self._take(final=True)
            assert taken is not None  # final: nothing waits for more bytes
            length, key = taken
            del self._pending[:length]
            if key is not None:
                keys.append(key)
        return keys

    def _take(self, final: bool) -> tuple[int, str | None] | None:
        """(bytes consumed, key or None) at the start of the buffer, or None
        when more bytes are needed."""
        buf = self._pending
        first = buf[0]
        if first == ESC:
            return self._escape(final)
        if first in _SINGLE_BYTE:
            return 1, _SINGLE_BYTE[first]
        if first < 0x20:
            return 1, f"ctrl-{chr(first + 0x60)}" if 1 <= first <= 26 else "unknown"
        if first < 0x80:
            return 1, chr(first)
        length = _utf8_length(first)
        if len(buf) < length:
            return (1, "unknown") if final else None
        try:
            char = bytes(buf[:length]).decode("utf-8")
        except UnicodeDecodeError:
            return 1, "unknown"
        return length, char if is_key_name(char) else "unknown"

    def _escape(self, final: bool) -> tuple[int, str | None] | None:
        buf = self._pending
        if len(buf) == 1:
            return (1, "esc") if final else None
        introducer = chr(buf[1])
        if introducer == "O":  # SS3: arrows in application cursor mode
            if len(buf) < 3:
                return (1, "esc") if final else None
            return 3, _FINAL.get(chr(buf[2]), "unknown")
        if introducer != "[":
            return 1, "esc"  # Esc followed by a key: two keys (Alt+key on most terminals)
        # CSI: parameter bytes 0x30-0x3F, intermediates 0x20-0x2F, final 0x40-0x7E.
        for end in range(2, len(buf)):
            byte = buf[end]
            if 0x40 <= byte <= 0x7E:
                params = bytes(buf[2:end]).decode("ascii", "replace")
                final_char = chr(byte)
                if final_char == "~":
                    return end + 1, _TILDE.get(params.split(";")[0], "unknown")
                if final_char in _FINAL:
                    # "1;5A" is Ctrl+Up and so on: the modifier is ignored.
                    return end + 1, _FINAL[final_char]
                return end + 1, "unknown"
            if not 0x20 <= byte <= 0x3F:
                return end, "unknown"  # a broken sequence: drop it, keep the byte
        return (1, "esc") if final else None


class KeySource(Protocol):
    """Where the app reads keys from.

    ``poll(timeout)`` waits at most ``timeout`` seconds (0: do not wait) and
    returns the keys pressed since the last poll, oldest first, possibly
    none. ``close()`` releases what the source holds.
    """

    def poll(self, timeout: float) -> list[str]: ...

    def close(self) -> None: ...


class ScriptedKeys:
    """Keys from a script: ``[(when, key), ...]``.

    Without ``clock``, ``when`` is a poll number: the app polls once per
    stage, before it chooses the stage's action, so ``(3, "i")`` is pressed
    at stage 3 and drives from stage 3 on. With ``clock`` (anything with
    ``now()``, seconds), ``when`` is a time on that clock and a poll returns
    every key whose time has come. Keys at the same ``when`` come in script
    order. A key name that is not one is a ValueError at once.
    """

    def __init__(self, script: Iterable[tuple[float, str]], clock: Clock | None = None):
        entries = list(script)
        for index, entry in enumerate(entries):
            if not (isinstance(entry, (tuple, list)) and len(entry) == 2):
                raise ValueError(f"key script entry {index}: {entry!r} is not (when, key).")
            if not is_key_name(entry[1]):
                raise ValueError(f"key script entry {index}: {entry[1]!r} is not a key name.")
        self._script = sorted(((float(w), i, k) for i, (w, k) in enumerate(entries)))
        self._next = 0
        self._clock = clock
        self.polls = 0
        self.closed = False

    @classmethod
    def at_stages(cls, keys_by_stage: dict[int, str | Sequence[str]]) -> ScriptedKeys:
        """``{stage: key or [keys]}`` as a script of poll numbers."""
        script = []
        for stage, keys in keys_by_stage.items():
            for key in [keys] if isinstance(keys, str) else keys:
                script.append((stage, key))
        return cls(script)

    @property
    def exhausted(self) -> bool:
        return self._next >= len(self._script)

    def poll(self, timeout: float) -> list[str]:
        now = self._clock.now() if self._clock is not None else self.polls
        self.polls += 1
        keys = []
        while self._next < len(self._script) and self._script[self._next][0] <= now:
            keys.append(self._script[self._next][2])
            self._next += 1
        return keys

    def close(self) -> None:
        self.closed = True


def describe_key(name: str) -> str:
    """How a key is written on screen: ``Ctrl-C``, ``Up``, ``Space``, ``i``."""
    if len(name) == 1:
        return name
    if name.startswith("ctrl-"):
        return "Ctrl-" + name[5:].upper()
    return {"pgup": "PgUp", "pgdn": "PgDn", "esc": "Esc"}.get(name, name.capitalize())


__all__ = [
    "KeyDecoder",
    "KeySource",
    "ScriptedKeys",
    "NAMED_KEYS",
    "KEY_BYTES",
    "is_key_name",
    "key_bytes",
    "describe_key",
]
