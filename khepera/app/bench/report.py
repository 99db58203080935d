"""``khepera bench report DIR``: the results page (``docs/results.md``) from
the benchmarks' JSON files, and ``khepera bench run-all DIR`` that makes them.

Every ``*.json`` file in DIR must be the ``--json`` output of one benchmark
(``bench recognition``, ``control``, ``psl``, ``sim``, ``loop``, ``faults``,
``live``); each table on the page names the command that made it (the
file's ``meta`` block), its seeds and its commit. The page depends on the
files only, so ``--check`` can regenerate it and compare.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from khepera.errors import ConfigError

if TYPE_CHECKING:
    import argparse

    from khepera.app.options import Subparsers

BENCHMARKS = ("recognition", "control", "control-ablation", "psl", "sim", "loop", "faults", "live")
DEFAULT_OUTPUT = "docs/results.md"
#: Significance level of the "below majority" and "below PSLH" counts.
ALPHA = 0.01
#: The paper's names of the methods, and ours.
LABELS = {
    "aann": "AANN-Comparison",
    "s": "S-Comparison",
    "psle": "PSLE-Comparison",
    "pslh": "PSLH-Comparison",
    "bayes": "Bayes filter (ours)",
    "pslh-filter": "**PSLH filter (ours)**",
    "majority": "majority skill (baseline)",
    "uniform": "uniform (baseline)",
}
BASELINES = ("majority", "uniform")

#: The benchmarks ``run-all`` runs: (file name, arguments after ``khepera bench``).
#: The seeds are the ones the tables of docs/results.md use.
RUNS = (
    [(f"recognition-{seed}", ["recognition", "--seed", str(seed)]) for seed in range(2100, 2108)]
    + [
        (f"recognition-fixed-{seed}", ["recognition", "--seed", str(seed), "--thresholds", "fixed"])
        for seed in range(2100, 2108)
    ]
    + [
        (
            f"recognition-noise{noise}-{seed}",
            ["recognition", "--seed", str(seed), "--noise", str(noise)],
        )
        for noise in (0, 3)
        for seed in range(2100, 2108)
    ]
    + [("psl", ["psl"]), ("sim", ["sim"]), ("faults", ["faults"]), ("live", ["live"])]
    + [
        (f"control-train-{train}", ["control", "--seeds", "9000-9019", "--train-seed", str(train)])
        for train in (0, 3, 4)
    ]
)
#: The same, small: a check that every benchmark and the report run.
QUICK_RUNS = [
    ("recognition-quick-2100", ["recognition", "--seed", "2100", "--quick"]),
    ("psl-quick", ["psl", "--quick", "--no-memory"]),
    ("sim-quick", ["sim", "--seconds", "5", "--repeat", "1", "--no-realtime"]),
    ("control-quick", ["control", "--seeds", "100-100", "--scenarios", "load"]),
]

REGENERATE = """\
## How to regenerate this page

The JSON files are in `bench/results/`, one per benchmark run; this page is
made from them alone:

```sh
khepera bench run-all bench/results      # runs every benchmark below (hours on a busy machine)
khepera bench report bench/results       # writes docs/results.md
khepera bench report bench/results --check   # exit 1 if docs/results.md is stale
```

`khepera bench run-all bench/results --only control` runs only the control
benchmarks (`--only` takes benchmark names, comma-separated); any single
`khepera bench NAME ... --json > bench/results/FILE.json` adds or replaces
one table. Every benchmark's JSON carries a `meta` block with the command as
typed, the commit (`git describe`) and the date.
"""


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "report",
        help="write docs/results.md from the benchmarks' JSON files",
        description="Write the results page from the benchmarks' JSON files in DIR.",
    )
    parser.add_argument("dir", metavar="DIR", help="folder of benchmark JSON files")
    parser.add_argument(
        "-o",
        "--output",
        default=DEFAULT_OUTPUT,
        metavar="FILE",
        help=f"the page to write (default {DEFAULT_OUTPUT})",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if FILE differs from the regenerated page",
    )
    parser.set_defaults(func=run_report)
    runner = subparsers.add_parser(
        "run-all",
        help="run every benchmark the results page shows, JSON into DIR",
        description="Run every benchmark docs/results.md shows, with its seeds, each "
        "writing DIR/NAME.json.",
    )
    runner.add_argument("dir", metavar="DIR", help="folder for the JSON files (made if missing)")
    runner.add_argument(
        "--quick",
        action="store_true",
        help="small runs of each benchmark (a smoke test, not results)",
    )
    runner.add_argument(
        "--only",
        default=None,
        metavar="NAMES",
        help=f"comma-separated subset of {','.join(BENCHMARKS)}",
    )
    runner.set_defaults(func=run_all)


# --- reading ------------------------------------------------------------------------


def load(folder: str | Path) -> list[tuple[str, dict]]:
    """Every ``*.json`` file in ``folder`` by name, each checked to be one
    benchmark's output; refuses a folder without any in one sentence."""
    path = Path(folder)
    if not path.is_dir():
        raise ConfigError(f"{folder}: not a folder of benchmark JSON files.")
    files = sorted(path.glob("*.json"))
    if not files:
        raise ConfigError(f"{folder}: no benchmark JSON files (*.json) in it.")
    loaded = []
    for file in files:
        try:
            data = json.loads(file.read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError) as error:
            raise ConfigError(f"{file}: not valid JSON ({error}).") from None
        if not isinstance(data, dict) or data.get("benchmark") not in BENCHMARKS:
            raise ConfigError(
                f'{file}: not the JSON of a benchmark (no "benchmark" key '
                f"naming one of {', '.join(BENCHMARKS)})."
            )
        loaded.append((file.name, data))
    return loaded


def render(results: list[tuple[str, dict]]) -> str:
    """The results page for ``results`` (name, data) pairs, as Markdown."""
    by_kind: dict[str, list[tuple[str, dict]]] = {kind: [] for kind in BENCHMARKS}
    for name, data in results:
        kind = "control" if data["benchmark"] == "control-ablation" else data["benchmark"]
        by_kind[kind].append((name, data))
    parts = [
        "# Measured results\n",
        (
            "Every table here is generated by `khepera bench report bench/results` from the "
            "benchmarks' JSON files in `bench/results/`; do not edit it by hand. Each table "
            "names the command that made it, its seeds and the commit it ran on. Timings come "
            "from shared, noisy machines: compare figures from one run only.\n"
        ),
    ]
    sections = {
        "recognition": ("Recognition", _recognition),
        "control": ("Control: does PSL do the task?", _control),
        "psl": ("PSL learning and prediction", _psl),
        "sim": ("The simulator's speed", _sim),
        "loop": ("The sensor-motor loop on the line", _loop),
        "faults": ("The driver under line faults", _faults),
        "live": ("Learning live: cost per stage", _live),
    }
    for kind in BENCHMARKS:
        files = by_kind[kind]
        if not files:
            continue
        title, section = sections[kind]
        parts.append(f"## {title}\n")
        parts.append(_guarded(section, files))
    parts.append(REGENERATE)
    return "\n".join(part.rstrip("\n") + "\n" for part in parts)


def _guarded(section, files: list[tuple[str, dict]]) -> str:
    """``section(files)``, a missing or mistyped field refused naming the file."""
    try:
        return section(files)
    except _Malformed as problem:
        raise ConfigError(str(problem)) from None


class _Malformed(Exception):
    pass


def _get(data: dict, *keys: str, name: str) -> Any:
    value: Any = data
    for key in keys:
        if not isinstance(value, dict) or key not in value:
            raise _Malformed(
                f"{name}: the {data.get('benchmark', 'benchmark')} JSON has no {'.'.join(keys)!r}."
            )
        value = value[key]
    return value


def _number(data: dict, *keys: str, name: str) -> float:
    value = _get(data, *keys, name=name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Malformed(f"{name}: {'.'.join(keys)!r} is {value!r}, not a number.")
    return value


def _provenance(files: Iterable[tuple[str, dict]], seeds: str | None = None) -> str:
    """Which commands, seeds and commits made a table."""
    files = list(files)
    commands = [
        (data.get("meta") or {}).get("command") or f"(not recorded; file {name})"
        for name, data in files
    ]
    commits = sorted({str((data.get("meta") or {}).get("commit", "unknown")) for _, data in files})
    dates = sorted({str((data.get("meta") or {}).get("date", ""))[:10] for _, data in files} - {""})
    lines = []
    if len(commands) == 1:
        lines.append(f"Command: `{commands[0]}`.")
    else:
        lines.append("Commands: " + ", ".join(f"`{c}`" for c in commands) + ".")
    if seeds:
        lines.append(f"Seeds: {seeds}.")
    reported = [(data.get("meta") or {}).get("load_average") for _, data in files]
    loads = [load for load in reported if isinstance(load, (int, float))]
    lines.append(
        "Commit: "
        + ", ".join(f"`{c}`" for c in commits)
        + (f"; run {', '.join(dates)}" if dates else "")
        + (
            f", load average {min(loads):g}"
            + (f"-{max(loads):g}" if max(loads) > min(loads) else "")
            + " at the end"
            if loads
            else ""
        )
        + "."
    )
    lines.append("Files: " + ", ".join(f"`{name}`" for name, _ in files) + ".")
    return " ".join(lines) + "\n"


def _markdown(head: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def seed_list(seeds: Iterable[int]) -> str:
    """``2100-2103, 2105``: sorted seeds with runs of consecutive ones joined."""
    ordered = sorted(set(seeds))
    spans: list[list[int]] = []
    for seed in ordered:
        if spans and seed == spans[-1][1] + 1:
            spans[-1][1] = seed
        else:
            spans.append([seed, seed])
    return ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in spans)


def _p(value: float | None) -> str:
    if value is None:
        return "undefined"
    return f"{value:.3g}" if value >= 1e-3 else f"{value:.1e}"


def _f(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


# --- recognition ------------------------------------------------------------------


def _methods(data: dict) -> list[str]:
    """The method and baseline names of a recognition JSON, baselines last."""
    names = [
        key
        for key, value in data.items()
        if isinstance(value, dict) and "mean_error" in value and "per_demonstration" in value
    ]
    return [n for n in names if not data[n].get("baseline")] + [
        n for n in names if data[n].get("baseline")
    ]


def _below(test: dict | None, method: str) -> bool:
    """Whether a paired test says ``method`` has the lower error at p < ALPHA."""
    if not test or test.get("p_value") is None or test["p_value"] >= ALPHA:
        return False
    difference = test["mean_difference"]
    return difference < 0 if test["first"] == method else difference > 0


def _test_between(data: dict, a: str, b: str) -> dict | None:
    for test in data.get("tests", []):
        if {test.get("first"), test.get("second")} == {a, b}:
            return test
    return None


def _condition(data: dict) -> tuple:
    thresholds = "chosen" if data.get("thresholds_chosen") else tuple(data.get("thresholds", ()))
    return (data.get("arena", "ltu"), data.get("noise", 1.0), thresholds, data.get("test_runs"))


def _condition_text(condition: tuple) -> str:
    arena, noise, thresholds, runs = condition
    how = (
        "thresholds chosen on the validation runs"
        if thresholds == "chosen"
        else f"fixed thresholds (raw {', '.join(str(t) for t in thresholds)})"
    )
    noise_text = {0: "no sensor noise", 1: "the simulator's default sensor noise"}.get(
        noise, f"{noise:g} times the default sensor noise"
    )
    return f"arena {arena}, {noise_text}, {how}, {runs} test runs per seed"


def _recognition(files: list[tuple[str, dict]]) -> str:
    for name, data in files:
        for key in ("seed", "tests"):
            _get(data, key, name=name)
        if "majority" not in data or "uniform" not in data:
            raise _Malformed(f"{name}: the recognition JSON has no majority and uniform baselines.")
        for method in _methods(data):
            _number(data, method, "mean_error", name=name)
    groups: dict[tuple, list[tuple[str, dict]]] = {}
    for name, data in files:
        groups.setdefault(_condition(data), []).append((name, data))
    parts = [
        (
            "Mean recognition error |lambda - lambda'| over the test runs of each dataset seed, on "
            "the simulated robot; every run records the teacher's demonstrations, the validation "
            "and the test runs anew for its seed. The trivial baselines stand beside the methods: "
            "**majority** always answers the skill with the most training stages, **uniform** "
            '1/3 each; a method that does not beat majority carries no information. "Below '
            f'majority" and "below PSLH" count the seeds where the method\'s error is lower with '
            f"p < {ALPHA:g} (paired two-sided t-test over the test runs).\n"
        )
    ]
    for condition in sorted(groups, key=lambda c: (str(c[2]) != "chosen", c[1] != 1, c[1], str(c))):
        members = sorted(groups[condition], key=lambda item: item[1]["seed"])
        seeds = [data["seed"] for _, data in members]
        parts.append(
            f"### {_condition_text(condition)[0].upper()}{_condition_text(condition)[1:]}\n"
        )
        if len(members) > 1:
            parts.append(_provenance(members, seed_list(seeds)))
            parts.append(_recognition_aggregate(members))
        for name, data in members:
            parts.append(f"#### Seed {data['seed']}\n")
            parts.append(_provenance([(name, data)], str(data["seed"])))
            parts.append(_recognition_table(data))
    return "\n".join(parts)


def _recognition_aggregate(members: list[tuple[str, dict]]) -> str:
    methods = _methods(members[0][1])
    paper = members[0][1].get("paper", {})
    rows = []
    for method in methods:
        errors = [data[method]["mean_error"] for _, data in members if method in data]
        if not errors:
            continue
        baseline = method in BASELINES
        below_majority = sum(
            _below(data[method].get("vs_majority"), method) for _, data in members if method in data
        )
        below_pslh = sum(
            _below(_test_between(data, method, "pslh"), method)
            for _, data in members
            if method in data
        )
        of = len(errors)
        rows.append(
            [
                LABELS.get(method, method),
                _f(paper.get(method, {}).get("mean_error")),
                f"{statistics.mean(errors):.3f}",
                f"{min(errors):.3f}-{max(errors):.3f}",
                ", ".join(f"{e:.3f}" for e in errors),
                "-" if baseline else f"{below_majority} of {of}",
                "-" if baseline or method == "pslh" else f"{below_pslh} of {of}",
            ]
        )
    table = _markdown(
        [
            "method",
            "paper",
            "mean",
            "min-max",
            "per seed",
            f"below majority, p < {ALPHA:g}",
            f"below PSLH, p < {ALPHA:g}",
        ],
        rows,
    )
    notes = []
    if all(data.get("thresholds_chosen") for _, data in members):
        notes.append(
            "Thresholds chosen (medium / close, mm): "
            + ", ".join(
                f"{data['seed']}: {'/'.join(f'{t:.0f}' for t in data.get('thresholds_mm', []))}"
                for _, data in members
            )
            + "."
        )
    if all("psle" in (data.get("choices") or {}) for _, data in members):
        notes.append(
            "PSLE's cap (events; None: no cap) / nu (stages): "
            + ", ".join(
                f"{data['seed']}: {data['choices']['psle'].get('max_length')}/"
                f"{data['choices']['psle'].get('nu_stages')}"
                for _, data in members
            )
            + "."
        )
    costs = {
        method: [
            data[method]["us_per_stage"]
            for _, data in members
            if isinstance((data.get(method) or {}).get("us_per_stage"), (int, float))
        ]
        for method in methods
        if method not in BASELINES
    }
    if any(costs.values()):
        notes.append(
            "Per-stage cost, median over the seeds (process CPU microseconds, three "
            "skills): "
            + ", ".join(
                f"{LABELS.get(m, m).strip('*')} {statistics.median(c):.1f}"
                for m, c in costs.items()
                if c
            )
            + "."
        )
    return table + ("\n" + "\n".join(notes) + "\n" if notes else "")


def _recognition_table(data: dict) -> str:
    methods = _methods(data)
    skills = list(data[methods[0]]["per_skill"])
    rows = []
    for method in methods:
        entry = data[method]
        label = LABELS.get(method, method)
        if method == "majority" and entry.get("skill"):
            label = f"majority skill ({entry['skill']}, baseline)"
        test = entry.get("vs_majority")
        versus = f"{test['mean_difference']:+.3f}, p = {_p(test.get('p_value'))}" if test else ""
        us = entry.get("us_per_stage")
        rows.append(
            [label, _f(entry["mean_error"]), _f(entry["variance"])]
            + [_f(entry["per_skill"].get(skill)) for skill in skills]
            + [
                _f(entry.get("nu_stages")) if entry.get("nu_stages") is not None else "",
                versus,
                "" if us is None else f"{us:.1f}",
            ]
        )
    thresholds = data.get("thresholds", [])
    distances = data.get("thresholds_mm", [])
    how = "chosen on the validation runs" if data.get("thresholds_chosen") else "fixed"
    cap = (data.get("choices") or {}).get("psle", {}).get("max_length", "-")
    head = (
        f"Thresholds medium {', close '.join(str(t) for t in thresholds)} (about "
        f"{' and '.join(f'{d:.0f}' for d in distances)} mm, {how}); PSLE's cap {cap}; "
        f"noise {data.get('noise', 1.0):g}.\n\n"
    )
    return head + _markdown(
        ["method", "mean err", "variance"]
        + [f"err {s}" for s in skills]
        + ["nu", "vs majority: diff, p", "us/stage"],
        rows,
    )


# --- control ----------------------------------------------------------------------

_CONTROL_LABELS = {
    "teacher": "scripted teacher",
    "flat": "flat PSL, one library",
    "per_skill": "each skill's own library",
    "gated": "gated (`drive --gated`)",
    "gated_oracle": "switched by the true region (oracle)",
}
_CONTROL_KEYS = {
    "benchmark",
    "seeds",
    "budget_factor",
    "hands",
    "controllers",
    "train_seed",
    "meta",
    "without",
    "train_noise",
    "test_noise",
    "noise",
    "style",
}


def _check_cells(name: str, cells: Any, where: str) -> None:
    """``cells`` must be {controller: {scenario: summary with successes and runs}}."""
    if not isinstance(cells, dict):
        raise _Malformed(f"{name}: {where} is not an object.")
    for kind, per in cells.items():
        if not isinstance(per, dict):
            raise _Malformed(f"{name}: {where}.{kind} is not an object.")
        for scenario, cell in per.items():
            for key in ("successes", "runs"):
                value = cell.get(key) if isinstance(cell, dict) else None
                if isinstance(value, bool) or not isinstance(value, int):
                    raise _Malformed(
                        f"{name}: {where}.{kind}.{scenario}.{key} is {value!r}, not a count."
                    )


def _control_setting(data: dict) -> str:
    """What besides the seeds sets a control run apart: rules off, noise, style."""
    words = []
    if data.get("without"):
        words.append("without " + ", ".join(str(w) for w in data["without"]))
    for key, label in (
        ("train_noise", "training noise"),
        ("test_noise", "test noise"),
        ("noise", "noise"),
        ("style", "teacher style"),
    ):
        if data.get(key) not in (None, 1, 1.0, "default"):
            words.append(f"{label} {data[key]}")
    if data.get("hands") is False:
        words.append("no hands")
    return ", ".join(words)


def _control(files: list[tuple[str, dict]]) -> str:
    plain, curves, ablations = [], [], []
    for name, data in files:
        if data["benchmark"] == "control-ablation":
            _check_cells(name, _get(data, "all_on", name=name), "all_on")
            for rule, off in _get(data, "without", name=name).items():
                _check_cells(name, (off or {}).get("controllers"), f"without.{rule}.controllers")
            ablations.append((name, data))
        elif "curve" in data and "controllers" not in data:
            rows = data["curve"]
            if not isinstance(rows, list) or not rows:
                raise _Malformed(f"{name}: the control JSON's 'curve' is not a list of runs.")
            for k, row in enumerate(rows):
                _check_cells(name, (row or {}).get("controllers"), f"curve[{k}].controllers")
            curves.append((name, data))
        else:
            _check_cells(name, _get(data, "controllers", name=name), "controllers")
            plain.append((name, data))
    parts = [
        (
            "Success judged from the simulator's ground truth in virtual time: loaded, "
            "carried, set down in the corner and pushed 7-16 cm, within 3x the teacher's "
            "time (docs/control.md). Each cell: successes / runs.\n"
        )
    ]
    groups: dict[tuple, list[tuple[str, dict]]] = {}
    for name, data in plain:
        groups.setdefault((tuple(data.get("seeds", [])), _control_setting(data)), []).append(
            (name, data)
        )
    for (seeds, setting), members in groups.items():
        parts.append(_control_group(seeds, setting, members))
    for name, data in curves:
        parts.append(_control_curve(name, data))
    for name, data in ablations:
        parts.append(_control_ablation(name, data))
    return "\n".join(parts)


def _span(seeds: Any) -> str:
    return f"{seeds[0]}-{seeds[-1]}" if isinstance(seeds, (list, tuple)) and seeds else "none"


def _control_group(seeds: tuple, setting: str, members: list[tuple[str, dict]]) -> str:
    members.sort(
        key=lambda item: (item[1].get("train_seed") is None, item[1].get("train_seed") or 0)
    )
    span = _span(seeds)
    trains = [data.get("train_seed") for _, data in members]
    names = " / ".join("a given model" if t is None else str(t) for t in trains)
    parts = [
        f"### Test seeds {span}, training set{'s' if len(trains) > 1 else ''} {names}"
        + (f", {setting}" if setting else "")
        + "\n",
        _provenance(members, f"test {span}; training " + ", ".join(str(t) for t in trains)),
    ]
    scenarios: list[str] = []
    kinds: list[str] = []
    for _, data in members:
        for kind, per in data["controllers"].items():
            kinds += [kind] if kind not in kinds else []
            scenarios += [s for s in per if s not in scenarios]
    rows = []
    for kind in kinds:
        row = [_CONTROL_LABELS.get(kind, kind)]
        for scenario in scenarios:
            cells = []
            for _, data in members:
                result = data["controllers"].get(kind, {}).get(scenario)
                cells.append(f"{result['successes']}/{result['runs']}" if result else "-")
            row.append(" / ".join(cells) if any(c != "-" for c in cells) else "-")
        rows.append(row)
    parts.append(_markdown(["controller"] + scenarios, rows))
    detail = []
    for kind in kinds:
        for scenario in scenarios:
            results = [data["controllers"].get(kind, {}).get(scenario) for _, data in members]
            if not any(results):
                continue
            detail.append(
                [_CONTROL_LABELS.get(kind, kind), scenario]
                + [
                    " / ".join("-" if c is None else _f(c.get(key), 2) for c in results)
                    for key in (
                        "median_time_s",
                        "wall_contacts_per_run",
                        "stuck_episodes_per_run",
                        "fallback_rate",
                    )
                ]
            )
    parts.append(
        "Per run" + (" (training sets in the same order)" if len(members) > 1 else "") + ":\n"
    )
    parts.append(
        _markdown(
            [
                "controller",
                "scenario",
                "median time s",
                "wall contacts",
                "stuck episodes",
                "fallback rate",
            ],
            detail,
        )
    )
    for name, data in members:
        extra = {k: v for k, v in data.items() if k not in _CONTROL_KEYS}
        for key, value in extra.items():
            parts.append(f"#### {key.replace('_', ' ').capitalize()} ({name})\n")
            parts.append(_generic(value))
    return "\n".join(parts)


def _control_curve(name: str, data: dict) -> str:
    """A learning curve: successes by the number of demonstrations per skill."""
    rows = data["curve"]
    columns: list[tuple[str, str]] = []
    for row in rows:
        for kind, per in row["controllers"].items():
            columns += [(kind, s) for s in per if (kind, s) not in columns]
    setting = _control_setting(data)
    parts = [
        f"### Learning curve, test seeds {_span(rows[0].get('seeds'))}, training set "
        f"{data.get('train_seed')}" + (f", {setting}" if setting else "") + "\n",
        _provenance(
            [(name, data)], f"test {_span(rows[0].get('seeds'))}; training {data.get('train_seed')}"
        ),
    ]
    table = []
    for row in rows:
        amount = row.get("per_skill")
        cells = []
        for kind, scenario in columns:
            cell = row["controllers"].get(kind, {}).get(scenario)
            cells.append(f"{cell['successes']}/{cell['runs']}" if cell else "-")
        table.append(["all" if amount is None else amount] + cells)
    parts.append(
        _markdown(
            ["demonstrations per skill"]
            + [f"{_CONTROL_LABELS.get(k, k)}, {s}" for k, s in columns],
            table,
        )
    )
    return "\n".join(parts)


def _control_ablation(name: str, data: dict) -> str:
    """Successes with every rule on and with each rule off in turn ("=": the
    rule does not act in that controller, so its cells are the all-on ones)."""
    all_on, without = data["all_on"], data["without"]
    span = _span(data.get("seeds"))
    parts = [
        f"### Ablation, test seeds {span}, training set {data.get('train_seed')}\n",
        _provenance([(name, data)], f"test {span}; training {data.get('train_seed')}"),
        (
            'Successes / runs with every rule on and with each rule off in turn; "=": the '
            "rule does not act in that controller.\n"
        ),
    ]
    for kind, per in all_on.items():
        scenarios = list(per)
        rows = [["all on"] + [f"{per[s]['successes']}/{per[s]['runs']}" for s in scenarios]]
        for rule, off in without.items():
            acting = kind in (off.get("acts_in") or [])
            cells = (off["controllers"].get(kind) or {}) if acting else {}
            rows.append(
                [rule]
                + [
                    f"{cells[s]['successes']}/{cells[s]['runs']}" if s in cells else "="
                    for s in scenarios
                ]
            )
        parts.append(f"{_CONTROL_LABELS.get(kind, kind)}:\n")
        parts.append(_markdown(["rules"] + scenarios, rows))
    if "buy_nothing" in data:
        parts.append(
            "Rules without which no scenario of any controller loses more than 1 run "
            "in 20: " + (", ".join(data["buy_nothing"]) or "none") + ".\n"
        )
    return "\n".join(parts)


def _generic(value: Any) -> str:
    """A table of any JSON value: a dict or list of flat objects as rows, the
    rest as key paths and values."""
    rows_source: list[tuple[str, dict]] | None = None
    if isinstance(value, dict) and value and all(isinstance(v, dict) for v in value.values()):
        rows_source = [(str(k), v) for k, v in value.items()]
    elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        rows_source = [(str(i), v) for i, v in enumerate(value)]
    if rows_source and all(
        not isinstance(x, (dict, list)) for _, v in rows_source for x in v.values()
    ):
        columns: list[str] = []
        for _, v in rows_source:
            columns += [c for c in v if c not in columns]
        return _markdown(
            [""] + columns, [[k] + [_f(v.get(c)) for c in columns] for k, v in rows_source]
        )
    flat: list[list[str]] = []

    def walk(prefix: str, item: Any) -> None:
        if isinstance(item, dict):
            for k, v in item.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(item, list) and any(isinstance(v, (dict, list)) for v in item):
            for i, v in enumerate(item):
                walk(f"{prefix}[{i}]", v)
        else:
            text = ", ".join(_f(v) for v in item) if isinstance(item, list) else _f(item)
            flat.append([prefix or "value", text])

    walk("", value)
    return _markdown(["key", "value"], flat)


# --- psl, sim, loop, faults, live ---------------------------------------------------


def _psl(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "PSL's learning and prediction throughput on deterministic streams from a seeded "
            "variable-order Markov source (events per second of one process), and memory.\n"
        )
    ]
    for name, data in files:
        sizes = _get(data, "sizes", name=name)
        if not isinstance(sizes, list) or not sizes:
            raise _Malformed(f"{name}: the psl JSON's 'sizes' is not a list of rows.")
        parts.append(
            _provenance([(name, data)], str(data.get("seed", "-")))
            + f"Counting policy {data.get('counting', '-')}, Python "
            f"{data.get('python', '-')}.\n"
        )
        rows = []
        for row in sizes:
            if not isinstance(row, dict):
                raise _Malformed(f"{name}: a row of the psl JSON's 'sizes' is not an object.")
            memory = row.get("peak_bytes")
            rows.append(
                [
                    f"{row.get('events', '-'):,}",
                    f"{row.get('hypotheses', 0):,}",
                    row.get("longest_body", "-"),
                    f"{row.get('learn_events_per_s', 0):,}",
                    row.get("learn_us_per_event", "-"),
                    f"{row.get('learn_events_per_s_gc_off', 0):,}",
                    f"{row.get('predict_events_per_s', 0):,}",
                    row.get("held_out_hit_rate", "-"),
                    "-" if memory is None else f"{memory / 1e6:.1f}",
                    row.get("bytes_per_hypothesis", "-"),
                ]
            )
        parts.append(
            _markdown(
                [
                    "events",
                    "hypotheses",
                    "longest body",
                    "learn ev/s",
                    "learn us/event",
                    "learn ev/s, GC off",
                    "predict ev/s",
                    "held-out hit rate",
                    "peak MB",
                    "bytes/hypothesis",
                ],
                rows,
            )
        )
        oracle = [
            row for row in sizes if isinstance(row, dict) and "learn_speedup_over_oracle" in row
        ]
        for row in oracle:
            parts.append(
                f"Against the literal oracle at {row['events']:,} events: learning "
                f"{row['learn_speedup_over_oracle']}x faster, prediction "
                f"{row.get('predict_speedup_over_oracle', '-')}x faster.\n"
            )
        if "cost_ratio_largest_to_smallest" in data:
            parts.append(
                f"Per-event learning cost, largest over smallest stream: "
                f"{data['cost_ratio_largest_to_smallest']}x.\n"
            )
    return "\n".join(parts)


def _sim(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "The simulated robot in virtual time: how many times faster than real time the "
            "10 Hz stage loop runs, with the world and without it (the wire and the firmware "
            "only), and the line timing of a burst at 9600 baud.\n"
        )
    ]
    for name, data in files:
        if "digest" in data and "realtime_factor" not in data:
            parts.append(_provenance([(name, data)]))
            parts.append(
                f"Behaviour digest `{data['digest']}` ({data.get('replies', '-')} replies).\n"
            )
            continue
        rows = [
            [
                "stage loop, real-time factor (wall)",
                f"{_number(data, 'realtime_factor', name=name):.0f}x",
                ", ".join(f"{r:.0f}" for r in data.get("realtime_factor_runs", [])),
            ],
            [
                "stage loop, real-time factor per CPU second",
                f"{_number(data, 'realtime_factor_cpu', name=name):.0f}x",
                "",
            ],
            [
                "stage loop without the world (wall)",
                f"{_number(data, 'realtime_factor_wire_only', name=name):.0f}x",
                ", ".join(f"{r:.0f}" for r in data.get("realtime_factor_wire_only_runs", [])),
            ],
        ]
        if "workload_realtime_factor_cpu" in data:
            rows.append(
                [
                    "driver's loop with controller and recognition, per CPU second",
                    (
                        f"{data['workload_realtime_factor_cpu']:.0f}x (goal "
                        f"{data.get('workload_goal', '-')}x)"
                    ),
                    ", ".join(
                        f"{r:.0f}" for r in data.get("workload_realtime_factor_cpu_runs", [])
                    ),
                ]
            )
            rows.append(
                [
                    "CPU per stage, with the world / without it",
                    (
                        f"{data.get('workload_cpu_us_per_stage', math.nan):.0f} / "
                        f"{data.get('workload_wire_only_cpu_us_per_stage', math.nan):.0f} us"
                    ),
                    "",
                ]
            )
        layers = data.get("workload_layers") or {}
        if layers:
            rows.append(
                [
                    "per stage: driver / line / firmware / world",
                    " / ".join(
                        f"{layers.get(k, math.nan):.0f}"
                        for k in (
                            "driver_us_per_stage",
                            "line_us_per_stage",
                            "firmware_us_per_stage",
                            "world_us_per_stage",
                        )
                    )
                    + " us",
                    "",
                ]
            )
        for key, label in (
            ("burst_virtual", "100 N at 9600 baud, virtual time"),
            ("burst_realtime", "100 N at 9600 baud, real time"),
        ):
            burst = data.get(key)
            if isinstance(burst, dict):
                rows.append(
                    [
                        label,
                        (
                            f"{burst.get('elapsed_s', math.nan):.3f} s (line bound "
                            f"{burst.get('line_bound_s', math.nan):.3f} s, ratio "
                            f"{burst.get('ratio', math.nan):.4f})"
                        ),
                        "",
                    ]
                )
        parts.append(
            _provenance([(name, data)]) + f"Python {data.get('python', '-')}, "
            f"{data.get('machine', '-')}; medians of the runs listed.\n"
        )
        parts.append(_markdown(["measure", "median", "runs"], rows))
    return "\n".join(parts)


def _loop(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "Stages per second of the sensor-motor loop (`D` + `N`) on the simulated robot "
            "in real time, against the line's bound at each baud rate.\n"
        )
    ]
    for name, data in files:
        results = _get(data, "results", name=name)
        rows = [
            [
                baud,
                r.get("bytes_per_stage"),
                r.get("critical_bytes"),
                r.get("stages_per_s"),
                r.get("bound_stages_per_s"),
                r.get("fraction_of_bound"),
                r.get("retries"),
            ]
            for baud, r in results.items()
        ]
        parts.append(_provenance([(name, data)]) + f"Latency {data.get('latency_s', '-')} s.\n")
        parts.append(
            _markdown(
                [
                    "baud",
                    "bytes/stage",
                    "critical bytes",
                    "stages/s",
                    "bound",
                    "fraction of bound",
                    "retries",
                ],
                rows,
            )
        )
    return "\n".join(parts)


def _faults(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "Every recorded value compared with what the simulated firmware answered before "
            'the wire\'s faults; "default" is what the driver does by itself (strict here), '
            '"no-strict" is `--no-strict`.\n'
        )
    ]
    for name, data in files:
        results = _get(data, "results", name=name)
        modes: list[str] = []
        for per in results.values():
            modes += [m for m in per if m != "spec" and m not in modes]
        rows = []
        for fault, per in results.items():
            row = [fault]
            for key in ("wrong_values", "stages_per_s", "lost_stages", "recovery_s"):
                row.append(" / ".join(_f(per[m].get(key), 2) if m in per else "-" for m in modes))
            rows.append(row)
        parts.append(
            _provenance([(name, data)], str(data.get("seed", "-")))
            + f"{data.get('stages', '-')} stages per fault and mode at "
            f"{data.get('rate_hz', '-')} Hz, readings "
            f"{', '.join(data.get('readings', []))}; cells: {' / '.join(modes)}.\n"
        )
        parts.append(
            _markdown(["fault", "wrong values", "stages/s", "lost stages", "recovery s"], rows)
        )
    return "\n".join(parts)


def _live(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "Cost per stage of recognition (PSLE, PSLH, Bayes, three skills) plus live "
            "learning, CPU microseconds of one process; the wall clock's p99 includes the "
            "scheduler's slices; the stage period is 100 ms.\n"
        )
    ]
    for name, data in files:
        sizes = _get(data, "sizes", name=name)
        rows = [
            [
                f"{r.get('events', 0):,}",
                f"{r.get('hypotheses_h', 0):,} / {r.get('hypotheses_skills', 0):,}",
                _f(r.get("p50_us"), 0),
                _f(r.get("p99_us"), 0),
                _f(r.get("max_us"), 0),
                f"{_f(r.get('learn_p50_us'), 0)} / {_f(r.get('learn_p99_us'), 0)}",
                f"{_f(r.get('recognize_p50_us'), 0)} / {_f(r.get('recognize_p99_us'), 0)}",
                f"{r.get('wall_p99_us', math.nan) / 1000:.1f} ms",
                r.get("overruns_10hz", "-"),
                f"{r.get('to_dict_s', '-')} s",
            ]
            for r in sizes
        ]
        parts.append(
            _provenance([(name, data)], str(data.get("seed", "-")))
            + f"{data.get('stages_timed', '-')} stages timed per size.\n"
        )
        parts.append(
            _markdown(
                [
                    "events in H",
                    "hypotheses (H / skills)",
                    "p50 us",
                    "p99 us",
                    "max us",
                    "learning alone p50 / p99",
                    "recognition alone p50 / p99",
                    "wall p99",
                    "overruns of 100 ms",
                    "save (`to_dict`)",
                ],
                rows,
            )
        )
    return "\n".join(parts)


# --- commands ---------------------------------------------------------------------


def run_report(args: argparse.Namespace) -> int:
    page = render(load(args.dir))
    output = Path(args.output)
    if args.check:
        with tempfile.TemporaryDirectory() as scratch:
            fresh = Path(scratch) / output.name
            fresh.write_text(page, encoding="utf-8")
            current = output.read_text(encoding="utf-8") if output.is_file() else None
            if current != fresh.read_text(encoding="utf-8"):
                print(
                    f"khepera bench report: {output} is not what {args.dir} makes; run "
                    f"`khepera bench report {args.dir} -o {output}` and commit it.",
                    file=sys.stderr,
                )
                return 1
        print(f"{output} matches {args.dir}.")
        return 0
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(page, encoding="utf-8")
    print(f"wrote {output} from {len(list(Path(args.dir).glob('*.json')))} JSON files.")
    return 0


def run_all(args: argparse.Namespace) -> int:
    runs = QUICK_RUNS if args.quick else RUNS
    if args.only:
        wanted = {name.strip() for name in args.only.split(",") if name.strip()}
        unknown = sorted(wanted - set(BENCHMARKS))
        if unknown or not wanted:
            raise ConfigError(
                f"--only takes benchmark names of {', '.join(BENCHMARKS)}, not {args.only!r}."
            )
        runs = [run for run in runs if run[1][0] in wanted]
    folder = Path(args.dir)
    folder.mkdir(parents=True, exist_ok=True)
    for name, arguments in runs:
        target = folder / f"{name}.json"
        print(f"khepera bench {' '.join(arguments)} --json > {target}", file=sys.stderr, flush=True)
        with open(target, "w", encoding="utf-8") as out:
            done = subprocess.run(
                [sys.executable, "-m", "khepera", "bench", *arguments, "--json"],
                stdout=out,
                check=False,
            )
        if done.returncode != 0:
            target.unlink(missing_ok=True)
            print(
                f"khepera bench run-all: `khepera bench {' '.join(arguments)}` failed "
                f"(exit {done.returncode}); the files before it are in {folder}.",
                file=sys.stderr,
            )
            return 1
    return 0
