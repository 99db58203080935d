"""Bad input wherever a person gives it: command-line arguments, port names
and URLs, recordings, model files, key maps and arena files (cut short, of
another version, of wrong types, huge, nested too deep). Each must end in
one sentence that names the thing and the problem, and a non-zero exit;
never a traceback.

A representative set runs ``python -m khepera`` in a subprocess, as a
person would; the rest calls :func:`khepera.app.cli.main` in-process (an
uncaught exception there fails the test just the same, only faster).
"""

from __future__ import annotations

import gzip
import json
import subprocess
import sys

import pytest

from khepera.app.cli import main
from khepera.recording import Recorder
from khepera.stage import Stage
from teleop.keymap import KeyMap

#: Any worker may run any of these tests (tests/conftest.py).
SPREAD_OVER_WORKERS = True


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    """A folder of bad files, by name."""
    folder = tmp_path_factory.mktemp("bad")
    good = folder / "good.jsonl"
    with Recorder(good, port="sim://", rate_hz=10.0) as recorder:
        for k in range(3):
            recorder.on_stage(Stage(k=k, t=0.1 * k, action=(5, 5), proximity=(1,) * 8))
    lines = good.read_bytes().splitlines(keepends=True)
    header = json.loads(lines[0])
    files = {
        "cut_header.jsonl": lines[0][:40],
        "wrong_version.jsonl": json.dumps({**header, "version": 99}).encode() + b"\n",
        "wrong_types.jsonl": lines[0] + b'{"k": "zero", "t": 0, "action": [5, 5], '
        b'"proximity": [1, 1, 1, 1, 1, 1, 1, 1], "marks": []}\n' + lines[1],
        "out_of_range.jsonl": lines[0] + lines[1].replace(b"[1,1,1", b"[1,5000,1"),
        "binary.jsonl": bytes(range(256)) * 64,
        "long_line.jsonl": b'{"format": "' + b"x" * (2 << 20) + b'"}\n',
        "deep.json": b"[" * 100_000 + b"]" * 100_000,
        "model_wrong_version.json": json.dumps(
            {"format": "khepera-recognition-model", "version": 99}
        ).encode(),
        "model_wrong_types.json": json.dumps(
            {"format": "khepera-recognition-model", "version": 1, "skills": 7}
        ).encode(),
        "model_cut.json.gz": gzip.compress(b'{"format": "khepera-recognition-model", "ver')[:-6],
        "keys_cut.json": json.dumps(KeyMap.default().to_dict()).encode()[:50],
        "keys_wrong_types.json": b'{"format": "khepera-keymap", "version": 1, "levels": 5}',
        "arena_wrong_types.json": b'{"walls": "north"}',
        "arena_cut.json": b'{"format": "khepera-arena", "version": 1, "walls": [[0, 0], [1',
    }
    for name, data in files.items():
        (folder / name).write_bytes(data)
    (folder / "a_dir.jsonl").mkdir()
    return folder


def _one_sentence(text: str) -> str:
    assert "Traceback" not in text
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return lines[0]


def _argparse_error(text: str) -> str:
    # argparse prints its usage, then one "error:" line naming the argument.
    assert "Traceback" not in text
    errors = [line for line in text.strip().splitlines() if ": error: " in line]
    assert len(errors) == 1, text
    return errors[0]


# -- as a person runs it: subprocesses ------------------------------------------------

# One case per kind of thing a person hands over (a recording, a model, a
# port, a key map, an arena); each process start costs about 0.4 s of CPU,
# so the other cases run in-process below (test_cli_driver.py runs
# ``sensors --port /dev/ttyNOPE`` as a subprocess too).
SUBPROCESS_CASES = [
    (["inspect", "{bad}/cut_header.jsonl"], "cut off"),
    (["recognize", "{bad}/model_cut.json.gz", "--no-hud", "--stages", "2"], "corrupt or truncated"),
    (["sensors", "--port", "sim://?bogus=1"], "'bogus' is unknown"),
    (["teleop", "--keymap", "{bad}/keys_cut.json"], "not valid JSON"),
    (["sim", "--pty", "--arena", "{bad}/arena_wrong_types.json"], "arena"),
]


@pytest.mark.parametrize(
    "argv,words",
    SUBPROCESS_CASES,
    ids=[" ".join(c[0][:2]) + f" {i}" for i, c in enumerate(SUBPROCESS_CASES)],
)
def test_a_person_gets_one_sentence_and_a_failure_exit(bad, argv, words):
    argv = [a.format(bad=bad) for a in argv]
    done = subprocess.run(
        [sys.executable, "-m", "khepera", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    assert done.returncode == 1
    sentence = _one_sentence(done.stderr)
    assert sentence.startswith(f"khepera {argv[0]}: ") and words in sentence


def test_a_bad_argument_is_a_usage_error_naming_it():
    done = subprocess.run(
        [sys.executable, "-m", "khepera", "bench", "faults", "--stages", "x"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "--stages: 'x' is not a whole number" in _argparse_error(done.stderr)


# -- the rest, in-process ------------------------------------------------------------------

IN_PROCESS_CASES = [
    (["inspect", "{bad}/wrong_version.jsonl"], "version 99"),
    (["replay", "{bad}/binary.jsonl"], "binary.jsonl, line 1"),
    (["train", "{bad}/long_line.jsonl", "-o", "{bad}/out.json"], "longer than"),
    (["recognize", "{bad}/deep.json", "--no-hud", "--stages", "2"], "deep.json"),
    (["sensors", "--port", "/dev/ttyNOPE"], "no such port"),
    (["sensors", "--port", "sim://?faults=drop=2"], "between 0 and 1"),
    (["inspect", "{bad}/wrong_types.jsonl"], "line 2"),
    (["inspect", "{bad}/out_of_range.jsonl"], "5000"),
    (["inspect", "{bad}/a_dir.jsonl"], "is a directory"),
    (["inspect", "{bad}/missing.jsonl"], "missing.jsonl"),
    (["inspect", "{bad}/deep.json"], "deep.json"),
    (["replay", "{bad}/wrong_version.jsonl"], "version 99"),
    (["train", "{bad}/binary.jsonl", "-o", "{bad}/out.json"], "binary.jsonl"),
    (["train", "{bad}/missing", "-o", "{bad}/out.json"], "missing"),
    (
        ["recognize", "{bad}/model_wrong_version.json", "--no-hud", "--stages", "2"],
        "model_wrong_version.json",
    ),
    (
        ["recognize", "{bad}/model_wrong_types.json", "--no-hud", "--stages", "2"],
        "model_wrong_types.json",
    ),
    (["recognize", "{bad}/binary.jsonl", "--no-hud", "--stages", "2"], "binary.jsonl"),
    (["evaluate", "{bad}/model_wrong_types.json", "{bad}/good.jsonl"], "model_wrong_types"),
    (["drive", "{bad}/model_cut.json.gz", "--stages", "2"], "model_cut.json.gz"),
    (["teleop", "--keymap", "{bad}/keys_wrong_types.json"], "levels"),
    (["teleop", "--keymap", "{bad}/binary.jsonl"], "binary.jsonl"),
    (["teleop", "--model", "{bad}/model_wrong_types.json"], "model_wrong_types"),
    (["sim", "--pty", "--arena", "{bad}/arena_cut.json"], "not valid JSON"),
    (["sim", "--pty", "--arena", "{bad}/deep.json"], "nested too deeply"),
    (["sim", "--pty", "--arena", "nowhere"], "neither a built-in arena"),
    (["sim", "--pty", "--faults", "stall=x"], "stall=x"),
    (["sensors", "--port", "sim://?arena={bad}/deep.json"], "nested too deeply"),
    (["sensors", "--port", "sim://?seed=-1"], "seed"),
    (["sensors", "--port", "sim://?realtime=2"], "realtime"),
    (["sensors", "--port", "sim://host/path"], "takes no host or path"),
    (["sensors", "--port", ""], "no such port"),
    (["sensors", "--port", "socket://127.0.0.1:1"], "cannot open socket://127.0.0.1:1"),
    (["sensors", "--port", "nope://x"], "nope://x"),
    (["sensors", "--port", "loop://"], "no reply to B from loop://"),
    (["probe", "--port", "/dev/ttyNOPE"], "no such port"),
    (["record-teacher", "{bad}/good.jsonl"], "is a file"),
]


@pytest.mark.parametrize(
    "argv,words",
    IN_PROCESS_CASES,
    ids=[" ".join(c[0][:2]) + f" {i}" for i, c in enumerate(IN_PROCESS_CASES)],
)
def test_bad_input_is_one_sentence_naming_it(bad, capsys, argv, words):
    argv = [a.format(bad=bad) for a in argv]
    assert main(argv) == 1
    sentence = _one_sentence(capsys.readouterr().err)
    assert sentence.startswith(f"khepera {argv[0]}: ") and words in sentence


def test_a_key_map_nested_too_deeply_is_one_sentence(bad, capsys):
    assert main(["teleop", "--keymap", str(bad / "deep.json")]) == 1
    _one_sentence(capsys.readouterr().err)


@pytest.mark.parametrize(
    "argv,words",
    [
        (["sensors", "--baud", "1234"], "--baud: invalid choice: 1234"),
        (["sim", "--pty", "--seed", "-3"], "--seed: '-3' is not an integer >= 0"),
        (["bench", "faults", "--stages", "0"], "--stages: '0' must be >= 1"),
        (["bench", "faults", "--retries", "-1"], "--retries: '-1' must be >= 0"),
        (["record-teacher", "out", "--test-runs", "-1"], "--test-runs: '-1' must be >= 0"),
        (["train", "-o"], "-o/--output: expected one argument"),
    ],
)
def test_bad_arguments_are_usage_errors_naming_the_argument(capsys, argv, words):
    with pytest.raises(SystemExit) as caught:
        main(argv)
    assert caught.value.code == 2
    assert words in _argparse_error(capsys.readouterr().err)
