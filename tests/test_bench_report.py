"""``khepera bench report``: the results page from hand-made benchmark JSON
files, its refusals, ``--check``, and the ``meta`` block every benchmark's
``--json`` output gains."""

from __future__ import annotations

import argparse
import json

from hypothesis import given
from hypothesis import strategies as st

from khepera.app.bench.report import seed_list
from khepera.app.cli import build_parser, main
from khepera.app.commands.bench import with_meta

SKILLS = ("load", "corridor", "unload")


def _method(error: float, per_demo: list[float], **extra) -> dict:
    return {
        "mean_error": error,
        "variance": 0.04,
        "per_demonstration": per_demo,
        "per_skill": {s: error for s in SKILLS},
        **extra,
    }


def _test(first: str, second: str, difference: float, p: float) -> dict:
    return {
        "first": first,
        "second": second,
        "demonstrations": 3,
        "mean_difference": difference,
        "statistic": -5.0,
        "p_value": p,
    }


def recognition(seed: int, pslh: float, p_vs_majority: float, commit: str = "abc1234") -> dict:
    majority = 0.293
    return {
        "benchmark": "recognition",
        "seed": seed,
        "noise": 1.0,
        "arena": "ltu",
        "thresholds": [100, 150],
        "thresholds_mm": [80.0, 50.0],
        "thresholds_chosen": True,
        "test_runs": 3,
        "psle": _method(
            0.25,
            [0.25] * 3,
            us_per_stage=10.0,
            nu_stages=20,
            vs_majority=_test("psle", "majority", 0.25 - majority, 1e-4),
        ),
        "pslh": _method(
            pslh,
            [pslh] * 3,
            us_per_stage=11.0,
            nu_stages=5,
            vs_majority=_test("pslh", "majority", pslh - majority, p_vs_majority),
        ),
        "majority": _method(majority, [majority] * 3, baseline=True, skill="corridor"),
        "uniform": _method(0.432, [0.432] * 3, baseline=True),
        "tests": [_test("psle", "pslh", 0.25 - pslh, 0.5)],
        "baseline_tests": [],
        "choices": {"psle": {"max_length": 1, "nu_stages": 20}},
        "paper": {"pslh": {"mean_error": 0.147}},
        "meta": {
            "command": f"khepera bench recognition --seed {seed} --json",
            "commit": commit,
            "date": "2026-12-23T12:00:00+00:00",
        },
    }


def control() -> dict:
    summary = {
        "successes": 18,
        "runs": 20,
        "median_time_s": 79.0,
        "wall_contacts_per_run": 0.5,
        "stuck_episodes_per_run": 0.0,
        "fallback_rate": 0.12,
    }
    return {
        "benchmark": "control",
        "seeds": [9000, 9019],
        "budget_factor": 3.0,
        "hands": True,
        "train_seed": 0,
        "controllers": {"gated": {"task": summary}},
        "ablation": {"no approach libraries": {"successes": 3, "runs": 20}},
        "meta": {
            "command": "khepera bench control --seeds 9000-9019 --json",
            "commit": "def5678",
            "date": "2026-12-23T13:00:00+00:00",
        },
    }


def write(folder, name: str, data) -> None:
    (folder / name).write_text(data if isinstance(data, str) else json.dumps(data))


def report(folder, output, *extra) -> int:
    return main(["bench", "report", str(folder), "-o", str(output), *extra])


def test_the_page_has_every_table_with_its_command_seeds_commit_and_baselines(tmp_path):
    write(tmp_path, "recognition-2100.json", recognition(2100, 0.187, 1e-6))
    write(tmp_path, "recognition-2101.json", recognition(2101, 0.190, 0.03))
    write(tmp_path, "control-train-0.json", control())
    page_path = tmp_path / "results.md"
    assert report(tmp_path, page_path) == 0
    page = page_path.read_text()
    assert "`khepera bench recognition --seed 2100 --json`" in page
    assert "`khepera bench recognition --seed 2101 --json`" in page
    assert "`khepera bench control --seeds 9000-9019 --json`" in page
    assert "`abc1234`" in page and "`def5678`" in page
    assert "Seeds: 2100-2101." in page
    rows = [line for line in page.splitlines() if line.startswith("| ")]
    # Both baselines beside the methods in the aggregate and in each seed's table.
    assert sum(row.startswith("| majority skill") for row in rows) == 3
    assert sum(row.startswith("| uniform (baseline)") for row in rows) == 3
    aggregate = next(row for row in rows if row.startswith("| PSLH-Comparison | 0.147"))
    # Mean over the seeds, and the seeds below majority at p < 0.01: 2100 only.
    assert "| 0.189 | 0.187-0.190 | 0.187, 0.190 | 1 of 2 |" in aggregate
    psle = next(row for row in rows if row.startswith("| PSLE-Comparison | - |"))
    assert "| 2 of 2 | 0 of 2 |" in psle
    assert any(row.startswith("| gated") and "18/20" in row for row in rows)
    # A key the report does not know is still shown, as a table of its own.
    assert "Ablation" in page and any("no approach libraries" in row for row in rows)


def test_a_malformed_file_is_refused_in_one_sentence_naming_it(tmp_path, capsys):
    write(tmp_path, "recognition-2100.json", recognition(2100, 0.187, 1e-6))
    write(tmp_path, "broken.json", '{"benchmark": "recognition", "seed": ')
    assert report(tmp_path, tmp_path / "out.md") == 1
    err = capsys.readouterr().err.strip()
    assert "broken.json" in err and "not valid JSON" in err
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out.md").exists()


def test_a_benchmark_json_missing_its_fields_is_refused_naming_the_file(tmp_path, capsys):
    data = recognition(2100, 0.187, 1e-6)
    del data["uniform"]
    write(tmp_path, "recognition-2100.json", data)
    write(tmp_path, "notes.json", ["not", "a", "benchmark"])
    assert report(tmp_path, tmp_path / "out.md") == 1
    assert "notes.json" in capsys.readouterr().err
    (tmp_path / "notes.json").unlink()
    assert report(tmp_path, tmp_path / "out.md") == 1
    err = capsys.readouterr().err
    assert "recognition-2100.json" in err and "baselines" in err


def test_check_passes_on_the_generated_page_and_fails_on_a_stale_one(tmp_path, capsys):
    write(tmp_path, "recognition-2100.json", recognition(2100, 0.187, 1e-6))
    page = tmp_path / "results.md"
    assert report(tmp_path, page) == 0
    assert report(tmp_path, page, "--check") == 0
    write(tmp_path, "recognition-2101.json", recognition(2101, 0.190, 0.03))
    capsys.readouterr()
    before = page.read_text()
    assert report(tmp_path, page, "--check") == 1
    err = capsys.readouterr().err.strip()
    assert str(page) in err and len(err.splitlines()) == 1
    assert page.read_text() == before  # --check writes nothing
    assert report(tmp_path, tmp_path / "missing.md", "--check") == 1


def test_every_benchmark_json_gains_the_command_as_typed_and_the_commit(capsys):
    args = build_parser().parse_args(["bench", "loop", "--seconds", "0.5", "--json"])
    assert args.bench_argv == ["loop", "--seconds", "0.5", "--json"]

    def bench(namespace: argparse.Namespace) -> int:
        print(json.dumps({"results": {"9600": {"stages_per_s": 20.0}}}))
        return 0

    assert with_meta(bench)(args) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["benchmark"] == "loop"
    assert printed["meta"]["command"] == "khepera bench loop --seconds 0.5 --json"
    assert printed["meta"]["commit"]  # git describe, or "unknown" outside a checkout
    assert printed["meta"]["date"].endswith("+00:00")
    assert "load_average" in printed["meta"]  # timings depend on it
    assert printed["results"] == {"9600": {"stages_per_s": 20.0}}


@given(st.sets(st.integers(min_value=0, max_value=60), min_size=1))
def test_seed_lists_name_every_seed_and_no_other(seeds):
    named: set[int] = set()
    for part in seed_list(seeds).split(", "):
        first, _, last = part.partition("-")
        named |= set(range(int(first), int(last or first) + 1))
    assert named == seeds


def test_run_all_refuses_an_unknown_benchmark_in_one_sentence(tmp_path, capsys):
    assert main(["bench", "run-all", str(tmp_path / "out"), "--only", "recognition,speed"]) == 1
    err = capsys.readouterr().err.strip()
    assert "--only" in err and "'recognition,speed'" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_control_learning_curves_and_ablations_get_tables_of_their_own(tmp_path):
    cell = {"successes": 7, "runs": 20}
    curve = {
        "benchmark": "control",
        "train_seed": 0,
        "train_noise": 1.0,
        "test_noise": 3.0,
        "style": "steady",
        "curve": [
            {
                "seeds": [9000, 9019],
                "per_skill": amount,
                "controllers": {"gated": {"task": {"successes": n, "runs": 20}}},
            }
            for amount, n in ((1, 2), (None, 18))
        ],
        "meta": {"command": "khepera bench control --curve 1,all --json", "commit": "c1"},
    }
    ablation = {
        "benchmark": "control-ablation",
        "seeds": [200, 219],
        "train_seed": 1,
        "all_on": {"gated": {"task": {"successes": 18, "runs": 20}}, "flat": {"task": cell}},
        "without": {
            "approach": {
                "acts_in": ["gated"],
                "controllers": {"gated": {"task": cell}, "flat": {"task": cell}},
            }
        },
        "teacher": {"task": {"successes": 20, "runs": 20}},
        "buy_nothing": [],
        "meta": {"command": "khepera bench control --ablation --json", "commit": "c2"},
    }
    write(tmp_path, "control-curve.json", curve)
    write(tmp_path, "control-ablation.json", ablation)
    write(
        tmp_path,
        "control-ablation-noisy.json",
        {**ablation, "test_noise": 3.0, "seeds": [300, 319]},
    )
    assert report(tmp_path, tmp_path / "out.md") == 0
    page = (tmp_path / "out.md").read_text()
    assert "`khepera bench control --curve 1,all --json`" in page and "test noise 3.0" in page
    assert "teacher style" not in page  # the default person is not a setting worth a word
    assert "| 1 | 2/20 |" in page and "| all | 18/20 |" in page
    assert "`khepera bench control --ablation --json`" in page
    assert "| approach | 7/20 |" in page  # gated without the approach libraries
    assert "| approach | = |" in page  # the rule does not act in flat
    assert "scripted teacher (the baseline" in page and "| none | 20/20 |" in page
    # Each ablation's title says its setting, so two of them are told apart (the rules
    # it switched off are its table, not its setting).
    assert "### Ablation, test seeds 200-219, training set 1\n" in page
    assert "### Ablation, test seeds 300-319, training set 1, test noise 3.0\n" in page
    (tmp_path / "control-ablation-noisy.json").unlink()
    del ablation["all_on"]["gated"]["task"]["runs"]
    write(tmp_path, "control-ablation.json", ablation)
    assert report(tmp_path, tmp_path / "out.md") == 1
