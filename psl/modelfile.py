"""Saving and loading PSL libraries: versioned JSON, gzip optional, never pickle.

A model file from someone else must not run code, so the format is plain
JSON, and everything read is checked before it becomes a library. Layout
(version 1)::

    {"format": "psl-library", "version": 1,
     "counting": "paper", "max_length": null, "clock": 10,
     "fields": ["id", "body", "head", "hits", "misses", "updated"],
     "hypotheses": [[0, ["A"], "B", 2, 0, 6], ...]}

Hypotheses are listed in creation order (``id`` is the index). Events are
JSON integers and strings as themselves, and tuples as ``{"tuple": [...]}``
(nested as deep as needed): int, str and tuples of them round-trip exactly;
saving any other event is refused. The learner's history is not saved: a
loaded library starts a new sequence.

The same bytes come out of save, load, save: keys in a fixed order, no
whitespace, ASCII only, and gzip with no name and a zero time stamp.

A file from someone else may be hostile. It is read in bounded memory:
:func:`read_bounded` reads at most :data:`MAX_FILE_BYTES`, and
:func:`gunzip_bounded` decompresses in pieces and stops, with one sentence,
at :data:`MAX_DECOMPRESSED_BYTES` (256 MiB) or as soon as the output grows
past :data:`MAX_RATIO` times the compressed bytes read (once past 1 MiB): a
model compresses about 8 to 1, a gzip bomb about 1000 to 1, so a bomb is
refused after a few MiB. ``khepera.app.recognition`` reads its model files
with the same two functions.

This module is the file format only: it turns a library's *state* (plain
data, :meth:`psl.learner.PSL.state`) into bytes and back, and checks what it
reads is well formed (types, ranges, ids, stamps). It does not import the
learner: :meth:`PSL.from_state` builds the library from a state and checks a
library's invariants (no repeated body and head), and ``PSL.save``,
``PSL.load``, ``PSL.to_dict`` and ``PSL.from_dict`` call this module. The
functions that write take a library or its state.
"""

from __future__ import annotations

import gzip
import json
import os
import zlib
from collections.abc import Hashable, Mapping
from typing import Any, Protocol, cast

from psl.errors import ModelFormatError


class _HasState(Protocol):
    """A library, as far as this module is concerned (it does not import the learner)."""

    def state(self) -> dict[str, Any]: ...


#: What the functions that write take: a library or its state.
Library = _HasState | Mapping[str, Any]
#: A path as ``open`` takes it.
PathArg = str | os.PathLike[str]

FORMAT = "psl-library"
VERSION = 1
FIELDS = ["id", "body", "head", "hits", "misses", "updated"]
_GZIP_MAGIC = b"\x1f\x8b"

#: The most a file (compressed or not) may hold, bytes.
MAX_FILE_BYTES = 256 * 2**20
#: The most a compressed file may decompress to, bytes.
MAX_DECOMPRESSED_BYTES = 256 * 2**20
#: Decompressed bytes per compressed byte beyond which a file is a bomb (a
#: model's JSON compresses about 8 to 1; deflate can reach about 1032 to 1).
MAX_RATIO = 100
#: Output below this size is never refused for its ratio (a small, very
#: regular file compresses well and costs nothing).
_RATIO_FLOOR = 2**20
#: Compressed bytes fed per step, and decompressed bytes taken per step.
_IN_PIECE = 2**16
_OUT_PIECE = 2**20


def encode_event(event: object, where: str) -> Any:
    """An event as JSON: int and str as themselves, a tuple as ``{"tuple": [...]}``."""
    kind = type(event)
    if kind is str or kind is int:
        return event
    if kind is tuple:
        return {"tuple": [encode_event(item, where) for item in cast(tuple[object, ...], event)]}
    raise TypeError(
        f"cannot save {where}: event {event!r} is a {kind.__name__}, and only "
        "int, str and tuples of them round-trip through a PSL library file"
    )


def decode_event(value: Any, source: str, where: str) -> Hashable:
    kind = type(value)
    if kind is str or kind is int:
        event: Hashable = value
        return event
    if kind is dict and len(value) == 1 and type(value.get("tuple")) is list:
        return tuple(decode_event(item, source, where) for item in value["tuple"])
    raise ModelFormatError(
        source,
        f'{where}: {_short(value)} is not an event (an integer, a string or {{"tuple": [...]}})',
    )


def _short(value: object) -> str:
    text = json.dumps(value) if _jsonable(value) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _jsonable(value: object) -> bool:
    try:
        json.dumps(value)
    except (TypeError, ValueError, RecursionError):
        return False
    return True


def _state(library: Library) -> Mapping[str, Any]:
    """A library's state: ``library.state()`` for a library, else ``library``."""
    state = getattr(library, "state", None)
    if callable(state):
        made: dict[str, Any] = state()
        return made
    return cast(Mapping[str, Any], library)


def library_to_dict(library: Library) -> dict[str, Any]:
    """The file's JSON object for a library (or its state)."""
    state = _state(library)
    hypotheses = []
    for id_, (body, head, hits, misses, updated) in enumerate(state["hypotheses"]):
        where = f"hypothesis {id_}"
        hypotheses.append(
            [
                id_,
                [encode_event(e, where) for e in body],
                encode_event(head, where),
                hits,
                misses,
                updated,
            ]
        )
    return {
        "format": FORMAT,
        "version": VERSION,
        "counting": state["counting"],
        "max_length": state["max_length"],
        "clock": state["clock"],
        "fields": list(FIELDS),
        "hypotheses": hypotheses,
    }


#: Counts and stamps are kept as signed 64-bit integers.
_COUNT_LIMIT = 2**63


def _count(value: Any, source: str, where: str, minimum: int) -> int:
    if type(value) is not int or not minimum <= value < _COUNT_LIMIT:
        raise ModelFormatError(
            source, f"{where} must be an integer from {minimum} to 2**63 - 1, got {_short(value)}"
        )
    return value


def library_from_dict(data: Any, source: str) -> dict[str, Any]:
    """The state (as :meth:`PSL.state` gives it) a file's JSON object holds,
    checked; ModelFormatError naming ``source`` when it is not well formed."""
    try:
        return _from_dict(data, source)
    except RecursionError:
        raise ModelFormatError(source, "events are nested too deeply to read") from None


def _from_dict(data: Any, source: str) -> dict[str, Any]:
    if type(data) is not dict:
        raise ModelFormatError(source, f"a PSL library is a JSON object, got {type(data).__name__}")
    if data.get("format") != FORMAT:
        raise ModelFormatError(
            source,
            f"not a PSL library (format is {_short(data.get('format'))}, expected {FORMAT!r})",
        )
    version = data.get("version")
    if version != VERSION or type(version) is not int:
        raise ModelFormatError(
            source,
            f"PSL library version {_short(version)} is not supported "
            f"(this program reads version {VERSION})",
        )
    expected = {"format", "version", "counting", "max_length", "clock", "fields", "hypotheses"}
    if set(data) != expected:
        extra = sorted(set(data) - expected)
        missing = sorted(expected - set(data))
        raise ModelFormatError(source, f"unexpected keys {extra} or missing keys {missing}")
    counting = data["counting"]
    if type(counting) is not str:  # which names are policies is the learner's to say
        raise ModelFormatError(source, f"counting must be a policy's name, got {_short(counting)}")
    max_length = data["max_length"]
    if max_length is not None:
        max_length = _count(max_length, source, "max_length", 1)
    clock = _count(data["clock"], source, "clock", 0)
    if data["fields"] != FIELDS:
        raise ModelFormatError(source, f"fields must be {FIELDS}, got {_short(data['fields'])}")
    rows = data["hypotheses"]
    if type(rows) is not list:
        raise ModelFormatError(source, f"hypotheses must be a list, got {type(rows).__name__}")
    # The library's invariants (max_length, unique stamps, stamps within the
    # clock, no repeated body and head) are PSL.from_state's to check.
    hypotheses = []
    for index, row in enumerate(rows):
        where = f"hypothesis {index}"
        if type(row) is not list or len(row) != len(FIELDS):
            raise ModelFormatError(
                source,
                f"{where} must be a list of {len(FIELDS)} fields {FIELDS}, got {_short(row)}",
            )
        id_, body, head, hits, misses, updated = row
        if type(id_) is not int or id_ != index:
            raise ModelFormatError(
                source, f"{where} has id {_short(id_)}; ids must count from 0 in creation order"
            )
        if type(body) is not list or not body:
            raise ModelFormatError(
                source, f"{where}: body must be a non-empty list of events, got {_short(body)}"
            )
        body = tuple(decode_event(event, source, f"{where} body") for event in body)
        head = decode_event(head, source, f"{where} head")
        hits = _count(hits, source, f"{where} hits", 1)
        misses = _count(misses, source, f"{where} misses", 0)
        updated = _count(updated, source, f"{where} updated", 1)
        hypotheses.append((body, head, hits, misses, updated))
    return {
        "counting": counting,
        "max_length": max_length,
        "clock": clock,
        "hypotheses": hypotheses,
    }


def dumps(library: Library) -> bytes:
    """The file bytes of a library or its state (uncompressed JSON)."""
    return json.dumps(
        library_to_dict(library), ensure_ascii=True, allow_nan=False, separators=(",", ":")
    ).encode("ascii")


def save(library: Library, path: PathArg) -> None:
    """Write a library (or its state) to ``path``, gzip-compressed when the
    name ends in ``.gz``."""
    data = dumps(library)
    if os.fspath(path).endswith(".gz"):
        # No name and a zero time stamp: the same library gives the same bytes.
        data = gzip.compress(data, mtime=0)
    with open(path, "wb") as file:
        file.write(data)


def _mib(count: int) -> str:
    return f"{count / 2**20:g} MiB"


def gunzip_bounded(
    raw: bytes, source: str, limit: int = MAX_DECOMPRESSED_BYTES, ratio: int = MAX_RATIO
) -> bytes:
    """``raw`` (one or more gzip members) decompressed, in pieces, never
    holding more than ``limit`` bytes of output (plus one piece, 1 MiB).

    ModelFormatError naming ``source`` when the data is not gzip, is
    truncated, decompresses to more than ``limit`` bytes, or grows past
    ``ratio`` times the compressed bytes read so far (once past 1 MiB).
    """
    pieces: list[bytes] = []
    produced = 0
    offset = 0  # compressed bytes handed to the decompressor so far
    size = len(raw)
    while True:
        inflater = zlib.decompressobj(wbits=31)  # 31: a gzip container
        pending = b""
        while not inflater.eof:
            if not pending:
                if offset >= size:
                    raise ModelFormatError(
                        source,
                        "not a readable gzip file (corrupt or "
                        "truncated: it ends before the end of its "
                        "compressed stream)",
                    )
                pending = raw[offset : offset + _IN_PIECE]
                offset += len(pending)
            try:
                piece = inflater.decompress(pending, _OUT_PIECE)
            except zlib.error as error:
                raise ModelFormatError(
                    source, f"not a readable gzip file (corrupt or truncated: {error})"
                ) from None
            pending = inflater.unconsumed_tail
            produced += len(piece)
            read = offset - len(pending)
            if produced > limit:
                raise ModelFormatError(
                    source,
                    f"decompresses to more than {_mib(limit)}, the "
                    "most a model file may hold; refused",
                )
            if produced > _RATIO_FLOOR and produced > ratio * read:
                raise ModelFormatError(
                    source,
                    f"decompresses more than {ratio} times its "
                    "compressed size, as a gzip bomb does; refused",
                )
            pieces.append(piece)
        rest = inflater.unused_data + pending + raw[offset:]
        if not rest.strip(b"\x00"):
            return b"".join(pieces)
        if rest[:2] != _GZIP_MAGIC:
            raise ModelFormatError(
                source, "not a readable gzip file (data follows its compressed stream)"
            )
        # Another member: start over on what follows.
        raw, size, offset = rest, len(rest), 0


def read_bounded(path: PathArg, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of the file at ``path``, refused (ModelFormatError) when it
    holds more than ``limit``; OSError as ``open`` raises it."""
    with open(path, "rb") as file:
        raw = file.read(limit + 1)
    if len(raw) > limit:
        raise ModelFormatError(
            os.fspath(path),
            f"holds more than {_mib(limit)}, the most a model file may hold; refused",
        )
    return raw


def loads(raw: bytes, source: str) -> dict[str, Any]:
    """The checked state of a library from file bytes (JSON, or
    gzip-compressed JSON, told by its magic, decompressed within
    :data:`MAX_DECOMPRESSED_BYTES`); :meth:`PSL.from_state` makes it a
    library."""
    if raw[:2] == _GZIP_MAGIC:
        raw = gunzip_bounded(raw, source)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ModelFormatError(source, f"not UTF-8 text (byte {error.start} is invalid)") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ModelFormatError(
            source,
            f"not valid JSON (line {error.lineno}, column "
            f"{error.colno}: {error.msg}); truncated or corrupt?",
        ) from None
    except (ValueError, RecursionError) as error:
        raise ModelFormatError(source, f"not readable JSON ({error})") from None
    return library_from_dict(data, source)


def load(path: PathArg) -> dict[str, Any]:
    """The checked state of the library file at ``path``."""
    return loads(read_bounded(path), os.fspath(path))
