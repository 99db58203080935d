"""The demonstration-set recipe and ``khepera record-teacher``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import MappingProxyType

import pytest

from khepera.errors import ConfigError

from khepera.app.dataset import FULL, PAPER_MINUTES, QUICK, record_dataset, run_seed
from khepera.app.cli import main
from khepera.recording import load_demonstrations, open_recording

from conftest import TEACHER_SET_SEED

#: Any worker may run any of these tests (tests/conftest.py).
SPREAD_OVER_WORKERS = True


@pytest.fixture(scope="module")
def quick_set(teacher_set) -> tuple[Path, dict, list]:
    """The quick recipe of seed TEACHER_SET_SEED as ``record_dataset``
    recorded it (once per test run, tests/conftest.py): the folder, the
    returned manifest, the progress calls."""
    return teacher_set


def _lines_without_start(path: Path) -> list:
    lines = path.read_text("ascii").splitlines()
    header = json.loads(lines[0])
    header.pop("start")
    return [header, *lines[1:]]


def test_quick_set_has_the_layout_and_headers(quick_set):
    outdir, manifest, _ = quick_set
    expected = {
        "train/load": QUICK.load_runs,
        "train/unload": QUICK.unload_runs,
        "train/task": QUICK.task_runs,
        "validation": QUICK.validation_runs,
        "test": QUICK.test_runs,
    }
    for folder, count in expected.items():
        files = sorted((outdir / folder).glob("*.jsonl"))
        assert [f.name for f in files] == [f"{i:02d}.jsonl" for i in range(count)]
        assert manifest["counts"][folder] == count
    assert manifest["counts"]["train/corridor"] == len(
        list((outdir / "train/corridor").glob("*.jsonl"))
    )
    on_disk = json.loads((outdir / "manifest.json").read_text())
    assert on_disk == manifest and on_disk["seed"] == TEACHER_SET_SEED
    assert on_disk["recipe_version"] >= 1
    groups = load_demonstrations(sorted((outdir / "train").rglob("*.jsonl")))
    assert set(groups) == {"load", "corridor", "unload", None}
    for folder in ("validation", "test"):
        for path in (outdir / folder).glob("*.jsonl"):
            recording = open_recording(path)
            assert recording.skill is None and not recording.truncated
            marks = set().union(*(stage.marks for stage in recording.stages))
            assert marks == {"load", "corridor", "unload"}


def test_manifest_durations_add_up_from_the_files(quick_set):
    outdir, manifest, _ = quick_set
    for run in manifest["runs"]:
        recording = open_recording(outdir / run["file"])
        assert len(recording.stages) == run["stages"]
        assert run["duration_s"] == pytest.approx(run["stages"] / recording.header.rate_hz)
    seeds = [run["seed"] for run in manifest["runs"]]
    assert len(set(seeds)) == len(seeds), "two runs of one set share a world"


def test_progress_ends_complete(quick_set):
    _, manifest, calls = quick_set
    assert len(calls) == len(manifest["runs"]) + 1
    done, total, label = calls[-1]
    assert label == "done" and done == total > 0
    assert all(0 <= d <= t for d, t, _ in calls)


def test_run_seeds_differ_between_splits_and_datasets():
    assert run_seed(0, "train", "task", 0) != run_seed(0, "test", "task", 0)
    assert run_seed(0, "test", "task", 0) != run_seed(1, "test", "task", 0)
    assert run_seed(5, "test", "task", 3) == run_seed(5, "test", "task", 3)


def test_full_recipe_matches_the_papers_training_minutes(tmp_path):
    """Section V: load 2.6 min, corridor 8.7 min, unload 4.6 min (within 25 %)."""
    training = dataclasses.replace(FULL, task_runs=0, validation_runs=0, test_runs=0)
    manifest = record_dataset(tmp_path / "full", seed=0, recipe=training)
    assert manifest["counts"]["train/load"] == 7
    assert manifest["counts"]["train/unload"] == 9
    for skill, paper in PAPER_MINUTES.items():
        minutes = manifest["minutes"][f"train/{skill}"]
        assert abs(minutes - paper) <= 0.25 * paper, (skill, minutes, paper)
    assert manifest["timeouts"] == 0
    directions = {
        run["direction"] for run in manifest["runs"] if run["demonstration"] == "corridor"
    }
    assert directions == {"up", "down"}


def test_record_teacher_refuses_a_non_empty_directory(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["record-teacher", str(tmp_path), "--quick"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "not empty" in err and str(tmp_path) in err and "--force" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_record_teacher_quick_is_the_same_set_for_the_same_seed(tmp_path, capsys, quick_set):
    """The command records what ``record_dataset`` does for the seed; with
    ``--test-runs 1`` (of the quick recipe's two) the same runs, the first
    test run included, and only the last test run left out."""
    reference, _, _ = quick_set
    assert QUICK.test_runs == 2
    outdir = tmp_path / "cli"
    argv = ["record-teacher", str(outdir), "--quick", "--seed", str(TEACHER_SET_SEED)]
    assert main([*argv, "--test-runs", "1"]) == 0
    out = capsys.readouterr().out
    for row in ("train/load", "train/corridor", "train/unload", "test"):
        assert row in out
    files = sorted(p.relative_to(outdir) for p in outdir.rglob("*.jsonl"))
    expected = sorted(p.relative_to(reference) for p in reference.rglob("*.jsonl"))
    assert files == [f for f in expected if f != Path("test/01.jsonl")]
    for relative in files:
        assert _lines_without_start(outdir / relative) == _lines_without_start(reference / relative)
    manifest = json.loads((outdir / "manifest.json").read_text())
    assert manifest["recipe"]["test_runs"] == manifest["counts"]["test"] == 1


def test_record_teacher_force_replaces_a_previous_set_and_keeps_other_files(
    tmp_path, capsys, monkeypatch
):
    # What --force does to the folder, not the recipe: the ltu task's quick
    # recipe cut to one load run and one test run (the whole quick set: 5 s).
    from khepera.app.tasks import registry

    tiny = dataclasses.replace(
        QUICK,
        load_runs=1,
        corridor_minutes=0.05,
        unload_runs=0,
        task_runs=0,
        validation_runs=0,
        test_runs=1,
    )
    ltu = dataclasses.replace(registry.TASKS["ltu"], quick=tiny)
    monkeypatch.setattr(registry, "TASKS", MappingProxyType({**registry.TASKS, "ltu": ltu}))
    outdir = tmp_path / "set"
    outdir.mkdir()
    (outdir / "notes.txt").write_text("mine")
    stale = outdir / "test" / "07.jsonl"
    stale.parent.mkdir()
    stale.write_text("old")
    assert main(["record-teacher", str(outdir), "--quick", "--seed", "1", "--force"]) == 0
    assert (outdir / "notes.txt").read_text() == "mine"
    assert not stale.exists()
    manifest = json.loads((outdir / "manifest.json").read_text())
    assert manifest["seed"] == 1
    test_runs = sorted(p.name for p in (outdir / "test").glob("*.jsonl"))
    assert test_runs == [f"{i:02d}.jsonl" for i in range(tiny.test_runs)]
    # Another seed records other runs.
    assert manifest["runs"][0]["seed"] != run_seed(0, "train", "load", 0)


def test_noise_is_an_option_recorded_in_the_manifest_and_the_headers(tmp_path):
    from khepera.app.dataset import Recipe, run_demonstration

    tiny = Recipe(
        load_runs=1,
        corridor_minutes=0.05,
        unload_runs=0,
        task_runs=0,
        validation_runs=0,
        test_runs=0,
        short=True,
    )
    manifest = record_dataset(tmp_path / "quiet", seed=3, recipe=tiny, noise=0)
    assert manifest["noise"] == 0.0
    header = json.loads(
        (tmp_path / "quiet" / "train" / "load" / "00.jsonl").read_text("ascii").splitlines()[0]
    )
    assert header["metadata"]["noise"] == 0.0
    assert "noise=0.0" in header["port"]
    # The noise reaches the sensors: the same run, noiseless and noisy, reads
    # the same world differently.
    quiet = run_demonstration("load", 3, short=True, keep_stages=True, noise=0)
    loud = run_demonstration("load", 3, short=True, keep_stages=True, noise=3)
    assert [s.proximity for s in quiet.stages[:20]] != [s.proximity for s in loud.stages[:20]]
    with pytest.raises(ConfigError, match="noise"):
        record_dataset(tmp_path / "bad", seed=3, recipe=tiny, noise=-1)
