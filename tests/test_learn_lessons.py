"""``khepera learn --teacher --lessons N``: N lessons of each skill and the
whole task, then the robot alone; the model equals the one ``bench control
--curve N`` trains on the same demonstrations (virtual time)."""

from __future__ import annotations

import json

from khepera.app.bench.control import benchmark, first_demonstrations, train
from khepera.app.cli import main
from khepera.app.recognition import RecognitionModel

SEED = 23


def test_the_lessons_model_is_the_benchmarks_model_of_the_same_demonstrations(tmp_path, capsys):
    path = tmp_path / "lessons.json"
    assert (
        main(
            [
                "learn",
                "--teacher",
                "--lessons",
                "1",
                "--seed",
                str(SEED),
                "-o",
                str(path),
                "--test-seeds",
                "300-300",
                "--json",
            ]
        )
        == 0
    )
    report = json.loads(capsys.readouterr().out)
    assert report["counts"]["train/load"] == report["counts"]["train/unload"] == 1
    assert report["counts"]["train/corridor"] == 1 and report["counts"]["train/task"] == 1
    taught = RecognitionModel.load(path)

    (batch,), seeds = train(SEED, per_skill=(1,))
    saved = tmp_path / "batch.json"
    batch.save(saved)
    assert RecognitionModel.load(saved).to_dict() == taught.to_dict()
    # ... so the robot does on the test world what the benchmark reports
    bench = benchmark([300], ("teacher", "gated"), ("task",), batch, seeds)
    assert bench["controllers"]["gated"]["task"] == report["task"]


def test_first_demonstrations_are_the_first_of_each_skill_in_order():
    demos = {"load": ["l0", "l1", "l2"], "corridor": ["c0", "c1"], None: ["t0"]}
    assert first_demonstrations(demos, 2) == {
        "load": ["l0", "l1"],
        "corridor": ["c0", "c1"],
        None: ["t0"],
    }
    assert first_demonstrations(demos, None) == demos


def test_lessons_below_one_are_refused_in_one_sentence(tmp_path, capsys):
    assert main(["learn", "--teacher", "--lessons", "0", "-o", str(tmp_path / "m.json")]) != 0
    err = capsys.readouterr().err
    assert "at least one lesson" in err and "Traceback" not in err


def test_a_bad_curve_is_refused_in_one_sentence(capsys):
    for curve in ("0", "two", ","):
        assert main(["bench", "control", "--curve", curve, "--seeds", "300-300"]) != 0
        err = capsys.readouterr().err
        assert "--curve" in err and "Traceback" not in err
