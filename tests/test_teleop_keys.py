"""Key decoding (any chunking of the terminal's bytes), key names, scripts."""

from __future__ import annotations

import pytest
from hypothesis import given, strategies as st

from teleop.keys import KEY_BYTES, KeyDecoder, ScriptedKeys, describe_key, is_key_name, key_bytes

PRINTABLE = [chr(c) for c in range(0x21, 0x7F)] + ["é", "ö"]
# ESC is left out of the stream: a lone Esc is only told apart from a
# sequence's start by time (flush), tested on its own below.
NAMED = sorted(name for name in KEY_BYTES if name != "esc")
keys_strategy = st.lists(st.sampled_from(PRINTABLE + NAMED), max_size=30)


def decode_in_chunks(data: bytes, cuts: list[int]) -> list[str]:
    decoder = KeyDecoder()
    keys: list[str] = []
    start = 0
    for cut in sorted(set(c % (len(data) + 1) for c in cuts)) + [len(data)]:
        keys += decoder.feed(data[start:cut])
        start = cut
    return keys + decoder.flush()


@given(keys_strategy, st.lists(st.integers(min_value=0, max_value=500), max_size=10))
def test_any_chunking_of_typed_keys_decodes_to_the_same_keys(keys, cuts):
    data = b"".join(key_bytes(k) for k in keys)
    assert decode_in_chunks(data, cuts) == keys


@pytest.mark.parametrize(
    "data, keys",
    [
        (b"\x1b[A\x1b[B\x1b[C\x1b[D", ["up", "down", "right", "left"]),
        (b"\x1bOA\x1bOD", ["up", "left"]),  # application cursor mode
        (b"\x1b[1;5A", ["up"]),  # Ctrl+Up: the modifier is ignored
        (b"\x1b[5~\x1b[6~\x1b[3~", ["pgup", "pgdn", "delete"]),
        (b"\x03", ["ctrl-c"]),
        (b" \r\t\x7f", ["space", "enter", "tab", "backspace"]),
        (b"\x1b[99z", ["unknown"]),
        (b"\x1bi", ["esc", "i"]),  # Alt+i: Esc, then i
    ],
)
def test_terminal_sequences(data, keys):
    decoder = KeyDecoder()
    assert decoder.feed(data) + decoder.flush() == keys


def test_a_lone_escape_waits_for_the_rest_of_a_sequence_then_is_the_esc_key():
    decoder = KeyDecoder()
    assert decoder.feed(b"\x1b") == []
    assert decoder.pending
    assert decoder.feed(b"[") == []
    assert decoder.feed(b"A") == ["up"]
    assert decoder.feed(b"\x1b") == []
    assert decoder.flush() == ["esc"]
    assert not decoder.pending


def test_key_names():
    assert is_key_name("i") and is_key_name(",") and is_key_name("ctrl-c") and is_key_name("up")
    assert not is_key_name(" ") and not is_key_name("ctrl-m") and not is_key_name("Up")
    assert not is_key_name("unknown") and not is_key_name(5)
    assert describe_key("ctrl-c") == "Ctrl-C" and describe_key("space") == "Space"


def test_scripted_keys_by_poll_number():
    keys = ScriptedKeys.at_stages({0: "i", 2: ["r", "1"]})
    assert [keys.poll(0) for _ in range(4)] == [["i"], [], ["r", "1"], []]
    assert keys.exhausted


def test_scripted_keys_by_clock_time():
    class Clock:
        t = 0.0

        def now(self):
            return self.t

    clock = Clock()
    keys = ScriptedKeys([(0.5, "i"), (0.2, "k")], clock=clock)
    assert keys.poll(0) == []
    clock.t = 0.6
    assert keys.poll(0) == ["k", "i"]


def test_a_script_with_a_bad_key_name_is_refused_at_once():
    with pytest.raises(ValueError, match="entry 1: 'Up' is not a key name"):
        ScriptedKeys([(0, "i"), (1, "Up")])
