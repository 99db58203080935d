"""``khepera bench control --curve``: one model per amount of
demonstrations from one recorded set, each benchmarked, the teacher's runs
and budgets shared by the rows; bad curves refused. On the smallest recipe
that trains a whole controller and one test seed; the model and benchmark
the last row must equal, and the recorded set and models the curve
trains, are made once per run (tests/conftest.py, ``small_control_bench``,
``reuse_control_training``). Budgets are one teacher's run, not three
(``SHORT_BUDGET_FACTOR``): a row's cells must equal the benchmark's, and a
failed run takes its whole budget."""

from __future__ import annotations

import json

import pytest

from khepera.app import dataset
from khepera.app.bench.control.ablation import print_curve
from khepera.app.cli import main


def test_a_bad_curve_is_refused_in_one_sentence(capsys):
    for curve in ("0", "two", ","):
        assert main(["bench", "control", "--curve", curve, "--seeds", "300-300"]) != 0
        err = capsys.readouterr().err
        assert "--curve" in err and "Traceback" not in err


@pytest.mark.parametrize("curve", ["all", "1,all"])
def test_a_curve_with_all_runs_and_the_report_renders_it(
    monkeypatch, tmp_path, capsys, curve, reuse_control_training
):
    """``--curve all`` once raised TypeError (the one model of 'all' was
    zipped over as if a list); on the smallest recipe and one test seed.
    The set's recording and the models of its amounts are
    ``small_control_bench``'s (made by the same calls, once per run): what
    is run here is the curve itself, its benchmarks and the report."""
    small = reuse_control_training
    assert small.test_seeds == [300]
    monkeypatch.setattr(dataset, "training_recipe", lambda task: small.recipe)
    argv = ["bench", "control", "--train-seed", str(small.seed), "--seeds", "300-300"]
    argv += ["--curve", curve]
    argv += ["--controllers", "teacher,flat,gated", "--scenarios", "task"]
    assert main(argv + ["--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    amounts = [1, None] if curve == "1,all" else [None]
    assert [row["per_skill"] for row in result["curve"]] == amounts
    for row in result["curve"]:
        assert set(row["controllers"]) == {"teacher", "flat", "gated"}
        assert row["controllers"]["teacher"]["task"]["successes"] == 1
    # Later rows reuse the first row's teacher runs and budgets: the same as
    # bench control's model of the whole set benchmarked alone.
    assert result["curve"][-1]["controllers"] == small.result["controllers"]
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "control-curve.json").write_text(json.dumps(result))
    page = tmp_path / "results.md"
    assert main(["bench", "report", str(tmp_path / "results"), "-o", str(page)]) == 0
    text = page.read_text()
    assert "Learning curve, test seeds 300-300" in text and "| all | 1/1 |" in text
    capsys.readouterr()
    print_curve(result, ("teacher", "flat", "gated"), ("task",))  # the plain table
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:2] == ["per", "skill"] and "teacher task" in lines[0]
    assert [line.split()[0] for line in lines[1:]] == [str(a or "all") for a in amounts]
