"""Hostile model files are refused in bounded memory, in one sentence.

A gzip bomb (1 GiB of zeros in a file of about 1 MB) given to ``khepera
drive`` or ``khepera evaluate`` is refused with one sentence naming the file
and what is wrong, a non-zero exit, no traceback, and a peak resident memory
under 200 MB (the child's, as its parent process measures it). A PSL library
file gets the same treatment from ``PSL.load``; a normal model still loads.
"""

from __future__ import annotations

import gzip
import json
import subprocess
import sys
import zlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

import psl.modelfile
from khepera.app.live import LiveLearner
from khepera.app.recognition import RecognitionModel
from khepera.events import Discretizer
from khepera.stage import Stage
from psl.errors import ModelFormatError

#: Peak resident memory a refusal may cost, kilobytes (ru_maxrss units on Linux).
PEAK_LIMIT_KB = 200 * 1024

#: Runs argv[1:] as a child and prints its exit code, its peak RSS (kB) and
#: its stderr as JSON: the wrapper's only child is the one measured.
MEASURE = """
import json, resource, subprocess, sys
done = subprocess.run(sys.argv[1:], capture_output=True, text=True)
peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(json.dumps({"code": done.returncode, "peak_kb": peak, "err": done.stderr}))
"""


def measured(*argv: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", MEASURE, *argv],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    return json.loads(done.stdout)


@pytest.fixture(scope="module")
def bomb(tmp_path_factory):
    """1 GiB of zeros as 16 gzip members of 64 MiB each (about 1 MB of file):
    one member is compressed once and written 16 times, a valid gzip file
    (RFC 1952 allows any number of members) made in a fraction of the time
    that compressing 1 GiB takes."""
    path = tmp_path_factory.mktemp("hostile") / "model.json.gz"
    compressor = zlib.compressobj(9, zlib.DEFLATED, 31)
    zeros = bytes(2**20)
    member = b"".join(compressor.compress(zeros) for _ in range(64)) + compressor.flush()
    with open(path, "wb") as file:
        for _ in range(16):
            file.write(member)
    assert path.stat().st_size < 2 * 2**20
    # What it holds, counted in pieces (never in memory at once): 1 GiB.
    inflater, pending, total = zlib.decompressobj(31), member, 0
    while pending:
        total += len(inflater.decompress(pending, 2**20))
        pending = inflater.unconsumed_tail
    assert inflater.eof and 16 * total == 2**30
    return path


@pytest.mark.parametrize("command", [["drive"], ["evaluate", "--json"]])
def test_a_gzip_bomb_model_is_refused_in_one_sentence_and_bounded_memory(bomb, command, tmp_path):
    argv = [sys.executable, "-m", "khepera", *command, str(bomb)]
    if command[0] == "evaluate":
        argv.append(str(tmp_path))
    result = measured(*argv)
    err = result["err"].strip()
    assert result["code"] != 0
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1
    assert str(bomb) in err and "gzip bomb" in err
    assert result["peak_kb"] < PEAK_LIMIT_KB, result


def test_a_gzip_bomb_psl_library_is_refused_in_bounded_memory(bomb):
    program = (
        "import sys\nfrom psl.learner import PSL\nfrom psl.errors import ModelFormatError\n"
        "try:\n    PSL.load(sys.argv[1])\nexcept ModelFormatError as error:\n"
        "    sys.exit(str(error))\n"
    )
    result = measured(sys.executable, "-c", program, str(bomb))
    assert result["code"] != 0
    assert result["err"].strip() == (
        f"{bomb}: decompresses more than {psl.modelfile.MAX_RATIO} "
        "times its compressed size, as a gzip bomb does; refused"
    )
    assert result["peak_kb"] < PEAK_LIMIT_KB, result


def test_a_file_over_the_decompressed_limit_is_refused_even_at_a_modest_ratio():
    # Random bytes barely compress: the ratio check cannot catch it, the limit does.
    payload = bytes(range(256)) * 64
    raw = gzip.compress(payload)
    with pytest.raises(ModelFormatError, match=r"^x\.gz: decompresses to more than .* MiB"):
        psl.modelfile.gunzip_bounded(raw, "x.gz", limit=len(payload) - 1)
    assert psl.modelfile.gunzip_bounded(raw, "x.gz", limit=len(payload)) == payload


@given(st.lists(st.binary(max_size=3000), min_size=1, max_size=3))
def test_bounded_gunzip_gives_what_gzip_gives(members):
    raw = b"".join(gzip.compress(member) for member in members)
    assert psl.modelfile.gunzip_bounded(raw, "m.gz") == gzip.decompress(raw)


@given(st.binary(max_size=400), st.integers(0, 400))
def test_a_truncated_or_corrupt_gzip_is_refused_with_model_format_error(payload, cut):
    raw = gzip.compress(payload)[:cut]
    if len(raw) < 2:
        raw = b"\x1f\x8b" + raw
    try:
        result = psl.modelfile.gunzip_bounded(raw, "c.gz")
    except ModelFormatError as error:
        assert str(error).startswith("c.gz: ")
    else:
        assert result == payload


def test_a_file_larger_than_the_file_limit_is_refused(tmp_path):
    path = tmp_path / "big.json"
    path.write_bytes(b" " * 1001)
    with pytest.raises(ModelFormatError, match=r"big\.json: holds more than"):
        psl.modelfile.read_bounded(path, limit=1000)
    assert psl.modelfile.read_bounded(path, limit=1001) == b" " * 1001


def test_a_normal_gzip_model_still_loads(tmp_path):
    discretizer = Discretizer()
    actions = list(discretizer.actions)
    learner = LiveLearner(discretizer, ["load", "unload"])
    for k in range(60):
        skill = "load" if k < 30 else "unload"
        proximity = tuple(
            (900 if (k // 3) % 2 else 0) if i < 2 else 300 * (k % 3) for i in range(8)
        )
        learner.stage(
            Stage(
                k=k,
                t=k / 10,
                action=actions[k % 3 if k < 30 else 3],
                proximity=proximity,
                marks=frozenset([skill]),
            )
        )
    model = learner.model()
    path = tmp_path / "model.json.gz"
    model.save(path)
    loaded = RecognitionModel.load(path)
    assert loaded.to_dict() == model.to_dict()
    assert set(loaded.recognizers) == {"psle", "pslh", "bayes"}
