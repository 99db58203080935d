"""``khepera learn --teacher --lessons N|paper``: N lessons of each skill (or
the paper's amounts) and the whole task, then the robot alone; the model
equals the one ``bench control`` trains on the same demonstrations, and so
do the robot's successes (virtual time).

``learn --lessons 1`` through the command line against ``bench control``'s
curve is in test_learn_lessons_model.py, ``bench control --curve`` in
test_control_curve.py: files of their own, so they run beside these."""

from __future__ import annotations

import pytest

from khepera.app import dataset
from khepera.app.bench.control import first_demonstrations
from khepera.app.cli import main
from khepera.app.commands.learn import lesson_recipe, run_lesson_set
from khepera.app.tasks import get_task


def test_lessons_of_a_recipe_give_the_benchmarks_model_and_successes(reuse_control_training):
    """What learn teaches from a recipe and what bench control trains on the
    same recipe are one model, so the robot does the same on the same world
    (bench control's side is made once per run, tests/conftest.py). Learn's
    recording and training reuse that fixture's when it records the same set
    (seed, recipe, noise, style, task) and trains on the same runs with the
    same options (``reuse_control_training``); any other call records or
    trains anew, and then the model differs. The robot's runs are made here."""
    bench = reuse_control_training
    taught, report = run_lesson_set(bench.seed, bench.recipe, bench.test_seeds)
    assert taught.to_dict() == bench.model.to_dict()
    controllers = bench.result["controllers"]
    assert report["task"] == controllers["gated"]["task"]
    assert report["teacher"] == controllers["teacher"]["task"]
    assert report["flat"] == controllers["flat"]["task"]
    assert report["task"]["runs"] == 1 and report["teacher"]["successes"] == 1


class _Recorded(Exception):
    """Raised by the spy in place of recording: the call is all the test needs."""


def _recipe_of(monkeypatch, argv: list[str]) -> tuple[int, dataset.Recipe, float, str]:
    """The dataset seed, recipe, noise and teacher style ``khepera ARGV`` records."""
    calls = []

    def spy(outdir, seed=0, *, recipe=dataset.FULL, noise=1.0, style="steady", **_):
        calls.append((seed, recipe, noise, style))
        raise _Recorded

    monkeypatch.setattr(dataset, "record_dataset", spy)
    with pytest.raises(_Recorded):
        main(argv)
    (call,) = calls
    return call


def test_lessons_paper_teaches_the_set_bench_control_trains_on(monkeypatch, tmp_path):
    learn = _recipe_of(
        monkeypatch,
        ["learn", "--teacher", "--lessons", "paper", "--seed", "5", "-o", str(tmp_path / "m.json")],
    )
    bench = _recipe_of(monkeypatch, ["bench", "control", "--train-seed", "5", "--seeds", "100-109"])
    assert learn == bench == (5, dataset.FULL_TRAINING, 1.0, "steady")
    paper = dataset.FULL_TRAINING
    assert (paper.load_runs, paper.corridor_minutes, paper.unload_runs, paper.task_runs) == (
        7,
        8.7,
        9,
        1,
    )
    assert paper.test_runs == 0 and not paper.short and paper.corridor_runs is None
    assert lesson_recipe(None) == paper


def test_lessons_paper_of_another_task_is_its_own_full_set_without_test_runs():
    """``--lessons paper`` of a task is that task's recipe less its test runs,
    not ltu's, and ``--lessons N`` is N of each of its skills."""
    lamp = get_task("lamp")
    paper = lesson_recipe(None, lamp)
    assert paper == dataset.training_recipe(lamp) != dataset.FULL_TRAINING
    assert paper.test_runs == 0 and lamp.recipe.test_runs > 0
    assert paper.skill_runs() == lamp.recipe.skill_runs()
    assert paper.validation_runs == lamp.recipe.validation_runs
    two = lesson_recipe(2, lamp)
    assert [(r.skill, r.runs) for r in two.skill_runs()] == [(s, 2) for s in lamp.skills]
    assert (two.task_runs, two.validation_runs, two.test_runs) == (1, 3, 0)


def test_first_demonstrations_are_the_first_of_each_skill_in_order():
    demos = {"load": ["l0", "l1", "l2"], "corridor": ["c0", "c1"], None: ["t0"]}
    assert first_demonstrations(demos, 2) == {
        "load": ["l0", "l1"],
        "corridor": ["c0", "c1"],
        None: ["t0"],
    }
    assert first_demonstrations(demos, None) == demos


@pytest.mark.parametrize("lessons", ["0", "-1", "two", ""])
def test_bad_lessons_are_refused_in_one_sentence(tmp_path, capsys, lessons):
    assert main(["learn", "--teacher", "--lessons", lessons, "-o", str(tmp_path / "m.json")]) != 0
    err = capsys.readouterr().err
    assert "--lessons" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.json").exists()


@pytest.mark.parametrize("option", [["--test-seeds", "300-301"], ["--jobs", "2"]])
def test_options_of_the_lessons_are_refused_without_them(tmp_path, capsys, option):
    assert main(["learn", "--teacher", *option, "-o", str(tmp_path / "m.json")]) != 0
    err = capsys.readouterr().err
    assert f"{option[0]} goes with --lessons" in err and "Traceback" not in err
    assert not (tmp_path / "m.json").exists()
