"""The laps task through the shipped commands, in virtual time: record its
quick set, train on it, drive the model in the corridor arena judged by the
laps judge, benchmark a skill, learn it live from the scripted teacher."""

from __future__ import annotations

import json

import pytest

from khepera.app.cli import main
from khepera.app.recognition import RecognitionModel

SKILLS = ["straight", "turn_left", "turn_right", "turn_around"]


@pytest.fixture(scope="module")
def laps_model(tmp_path_factory):
    """A model trained on the laps task's quick set (record-teacher, train),
    without its test run: no test here reads one, and a laps whole-task
    run (twice round the block, ~4 min) is a third of the set's stages."""
    where = tmp_path_factory.mktemp("laps")
    argv = ["record-teacher", "--task", "laps", "--quick", "--seed", "2", str(where / "set")]
    assert main([*argv, "--test-runs", "0"]) == 0
    manifest = json.loads((where / "set" / "manifest.json").read_text())
    assert manifest["task"] == "laps" and manifest["skills"] == SKILLS
    assert manifest["arena"] == "corridor" and manifest["timeouts"] == 0
    # --test-runs 0: the quick recipe's other runs, none of its test run.
    assert manifest["recipe"]["test_runs"] == 0 and manifest["counts"]["test"] == 0
    assert manifest["counts"]["train/task"] == manifest["counts"]["validation"] == 1
    # The recognizers bench control trains (the gate's and the thresholds'
    # choosers): the others are not looked at here. At the recordings' own
    # thresholds: choosing them (every candidate pair trained) is
    # test_recognition_cli.py's, and no test here looks at them.
    methods = ["--methods", "pslh,psle,bayes", "--thresholds", "fixed"]
    assert main(["train", str(where / "set"), "-o", str(where / "m.json"), *methods]) == 0
    return where / "m.json"


def test_train_makes_a_laps_model_with_a_control_library_per_skill(laps_model):
    model = RecognitionModel.load(laps_model)
    assert sorted(model.skills) == sorted(SKILLS)
    assert model.training["task"] == "laps"
    order = model.training["control"]["order"]
    # The whole-task run's phases: a lap of straights and turns, the turn-around, a lap back.
    assert order.count("turn_around") == 1 and order[0] == "straight"
    assert order.count("turn_left") == order.count("turn_right") == 8


def test_drive_takes_the_corridor_arena_and_the_laps_judge_from_the_model(laps_model, capsys):
    capsys.readouterr()
    assert main(["drive", str(laps_model), "--no-hud", "--seed", "101", "--stages", "60"]) == 0
    out = capsys.readouterr()
    text = out.out + out.err
    assert "arena=corridor" in text and "task done: no" in text


def test_recognize_shows_the_laps_teacher_in_the_corridor_from_the_model(laps_model, capsys):
    # Without --port, the simulated robot in the model's task's arena, driven
    # by that task's teacher (it was the ltu arena and teacher for any model).
    capsys.readouterr()
    argv = ["recognize", str(laps_model), "--driver", "teacher", "--stages", "150", "--no-hud"]
    assert main(argv) == 0
    out = capsys.readouterr()
    assert "arena=corridor" in out.err
    lambdas = next(line for line in out.out.splitlines() if line.strip().startswith("pslh "))
    assert all(skill in lambdas for skill in SKILLS)
    # The teacher's marks are laps skills: the error against them is a number.
    assert "mean error of pslh against the teacher's marks" in out.out


def test_bench_control_runs_a_laps_skill_with_its_teacher_and_judge(laps_model, capsys):
    capsys.readouterr()
    argv = ["bench", "control", "--model", str(laps_model), "--seeds", "100-100"]
    argv += ["--scenarios", "turn_around", "--controllers", "teacher,per_skill", "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["task"] == "laps"
    teacher = summary["controllers"]["teacher"]["turn_around"]
    assert teacher["success_rate"] == 1.0 and teacher["runs"] == 1


def test_learn_teacher_teaches_each_laps_skill_and_judges_the_whole_task(tmp_path, capsys):
    argv = ["learn", "--teacher", "--task", "laps", "--seed", "5", "-o", str(tmp_path / "m.json")]
    assert main([*argv, "--takeover", "3", "--task-seconds", "10", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [lesson["skill"] for lesson in report["lessons"]] == SKILLS
    assert all(lesson["taught_stages"] > 20 for lesson in report["lessons"])
    # Ten seconds cannot take the robot round the block twice: the judge says no.
    assert report["task"]["alone_stages"] == 100 and report["task"]["task_done"] is False
    assert sorted(RecognitionModel.load(tmp_path / "m.json").skills) == sorted(SKILLS)
