"""The report's shared parts: the benchmark names and runs, the loading and
checking of the JSON files, and the cell formats every table uses.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from khepera.errors import ConfigError

if TYPE_CHECKING:
    pass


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


#: ltu's held-out conditions: file-name suffix -> the arguments beyond every
#: scenario at the default noise ("": none).
HELDOUT_CONDITIONS = {
    "": [],
    "-noise0": ["--scenarios", "task", "--noise", "0"],
    "-noise3": ["--scenarios", "task", "--noise", "3"],
    "-testnoise3": ["--scenarios", "task", "--test-noise", "3"],
    "-casual": ["--scenarios", "task", "--style", "casual"],
}


def _heldout_conditions(
    seeds: str,
    trains: range,
    *,
    jobs: int,
    conditions: tuple[str, ...] = ("", "-noise3", "-testnoise3", "-casual"),
) -> list[tuple[str, list[str]]]:
    """ltu's held-out control runs on test seeds ``seeds`` ("A-B") for each
    training set in ``trains`` and each of ``conditions`` (names of
    :data:`HELDOUT_CONDITIONS`; by default every scenario at the default
    noise, and the whole task at noise 3, trained at 1 and tested at 3, and
    with the casual teacher)."""
    return [
        (
            f"control-heldout-{seeds.split('-')[0]}{name}-t{train}",
            ["control", "--seeds", seeds, "--train-seed", str(train)]
            + ["--controllers", "teacher,flat,gated", "--jobs", str(jobs)]
            + HELDOUT_CONDITIONS[name],
        )
        for name in conditions
        for train in trains
    ]


def _lamp_heldout(
    seeds: str, trains: range, without: tuple[tuple[str, str], ...]
) -> list[tuple[str, list[str]]]:
    """lamp's held-out control runs on test seeds ``seeds`` ("A-B") for each
    training set in ``trains``: every scenario with the teacher, flat PSL,
    per skill and gated, then the gated controller with each of ``without``'s
    rule lists off (``(file name suffix, "rule,rule")``; the same seed trains
    the same model, so these are the same models with the rules off)."""
    variants: list[tuple[str, str, list[str]]] = [("", "teacher,flat,per_skill,gated", [])] + [
        (suffix, "gated", ["--without", rules]) for suffix, rules in without
    ]
    return [
        (
            f"lamp-control-heldout-{seeds.split('-')[0]}{name}-t{train}",
            ["control", "--task", "lamp", "--train-seed", str(train), "--seeds", seeds]
            + ["--controllers", controllers, *extra, "--jobs", "1"],
        )
        for name, controllers, extra in variants
        for train in trains
    ]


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
    # Control held out for the controller of commit e1e6158: training sets 90-94 on test
    # seeds 2400-2419 (named before any run of them), all scenarios at the default noise,
    # the whole task at noise 0 and 3, trained at 1 and tested at 3, and the casual
    # teacher (docs/control.md, "Measured"). Development seeds since: rule turn-away was
    # built on them; the next held-out check is training sets 95-99 x test seeds 2500-2519.
    + [
        (
            f"control-heldout{name}-t{train}",
            ["control", "--seeds", "2400-2419", "--train-seed", str(train)]
            + ["--controllers", "teacher,flat,gated"]
            + ([] if not extra else ["--scenarios", "task", *extra]),
        )
        for name, extra in (
            ("", []),
            ("-noise0", ["--noise", "0"]),
            ("-noise3", ["--noise", "3"]),
            ("-testnoise3", ["--test-noise", "3"]),
            ("-casual", ["--style", "casual"]),
        )
        for train in range(90, 95)
    ]
    # Control held out for the controller of commit a0b6260 (rules turn-away, keep-ahead
    # and own-span among them): training sets 95-99 on test seeds 2500-2519, named before
    # any run of them; the whole task, the skills, the whole task at noise 3, trained at 1
    # and tested at 3, and the casual teacher (docs/control.md, "Measured").
    + [
        (
            f"control-heldout-2500{name}-t{train}",
            ["control", "--seeds", "2500-2519", "--train-seed", str(train)]
            + ["--controllers", "teacher,flat,gated", "--scenarios", *extra],
        )
        for name, extra in (
            ("", ["task"]),
            ("-skills", ["load,corridor_up,corridor_down,unload"]),
            ("-noise3", ["task", "--noise", "3"]),
            ("-testnoise3", ["task", "--test-noise", "3"]),
            ("-casual", ["task", "--style", "casual"]),
        )
        for train in range(95, 100)
    ]
    # Control held out for the controller of commit 2e5a96a (keep-clear within each skill's
    # side limit, keep-ahead's turn on the spot, slip-unseen): training sets 100-104 on test
    # seeds 2600-2619, named before any run of them; every scenario, the whole task at noise
    # 3, trained at 1 and tested at 3, and the casual teacher (docs/control.md, "Measured").
    + _heldout_conditions("2600-2619", range(100, 105), jobs=2)
    # lamp held out for the same controller: training sets 80-84 on test seeds 1900-1919.
    + [
        (
            f"lamp-control-heldout-1900-t{train}",
            ["control", "--task", "lamp", "--train-seed", str(train), "--seeds", "1900-1919"]
            + ["--controllers", "teacher,flat,per_skill,gated"],
        )
        for train in range(80, 85)
    ]
    # Held out for the controller of commit e3f81b6 (face-ahead, spot-turn), named before
    # any run of them: ltu training sets 105-109 on test seeds 2700-2719 and laps training
    # sets 80-82 on test seeds 1900-1919 (docs/control.md, docs/tasks.md).
    + _heldout_conditions("2700-2719", range(105, 110), jobs=1)
    + [
        (
            f"laps-control-heldout-1900-t{train}",
            ["control", "--task", "laps", "--train-seed", str(train), "--seeds", "1900-1919"]
            + ["--controllers", "teacher,flat,gated", "--jobs", "1"],
        )
        for train in range(80, 83)
    ]
    # Held out for the controller of commit 5b634da (clear-unseen, spin-cap, spin-hold),
    # named before any run of them: ltu training sets 110-114 on test seeds 2800-2819
    # (every scenario, and the whole task with the casual teacher), laps and lamp training
    # sets 85-89 on test seeds 2000-2019 (docs/control.md, docs/tasks.md).
    + _heldout_conditions("2800-2819", range(110, 115), jobs=1, conditions=("", "-casual"))
    + [
        (
            f"{task}-control-heldout-2000-t{train}",
            ["control", "--task", task, "--train-seed", str(train), "--seeds", "2000-2019"]
            + ["--controllers", controllers, "--jobs", "1"],
        )
        for task, controllers in (
            ("laps", "teacher,flat,gated"),
            ("lamp", "teacher,flat,per_skill,gated"),
        )
        for train in range(85, 90)
    ]
    # Held out for the controller of commit b95cb66 (the rules of 5b634da; the code between
    # them moves and types, no behaviour change), named before any run of them: ltu training
    # sets 115-119 on test seeds 2900-2919, every condition, noise 0 too (docs/control.md).
    + _heldout_conditions(
        "2900-2919", range(115, 120), jobs=1, conditions=tuple(HELDOUT_CONDITIONS)
    )
    # Held out for the controller of commit 014eeae (rest-turn, aim-past), named before any
    # run of them: lamp training sets 90-94 on test seeds 2100-2119, every scenario, and the
    # gated controller with both new rules off on the same models (training is
    # deterministic: the same seed trains the same model); ltu training sets 120-124 on
    # test seeds 3000-3019, the whole task (docs/tasks.md, docs/control.md).
    + _lamp_heldout(
        "2100-2119",
        range(90, 95),
        (
            ("-off", "rest-turn,aim-past"),
            ("-without-rest-turn", "rest-turn"),
            ("-without-aim-past", "aim-past"),
        ),
    )
    + [
        (
            f"control-heldout-3000-task-t{train}",
            ["control", "--seeds", "3000-3019", "--train-seed", str(train)]
            + ["--controllers", "teacher,flat,gated", "--scenarios", "task", "--jobs", "1"],
        )
        for train in range(120, 125)
    ]
    # Held out for the controller of commit a6a868d (end-cue), named before any run of
    # them: lamp training sets 95-99 on test seeds 2200-2219, every scenario, and the gated
    # controller without end-cue, and without the session's three rules, on the same models
    # (docs/tasks.md).
    + _lamp_heldout(
        "2200-2219",
        range(95, 100),
        (("-off", "rest-turn,aim-past,end-cue"), ("-without-end-cue", "end-cue")),
    )
    # The other tasks, held out: training sets 75-79 on test seeds 1800-1819 and the
    # recognition dataset seeds 2200-2207, named before any run (docs/tasks.md).
    + [
        (
            f"{task}-control-heldout-t{train}",
            ["control", "--task", task, "--train-seed", str(train), "--seeds", "1800-1819"]
            + ["--controllers", "teacher,flat,per_skill,gated", "--jobs", "2"],
        )
        for task in ("laps", "lamp")
        for train in range(75, 80)
    ]
    + [
        (
            "lamp-control-ablation-t70",
            ["control", "--task", "lamp", "--train-seed", "70", "--ablation"]
            + ["--seeds", "1700-1709", "--scenarios", "find_cylinder,push_to_lamp,task"]
            + ["--controllers", "gated", "--jobs", "2"],
        )
    ]
    + [
        (f"{task}-recognition-{seed}", ["recognition", "--task", task, "--seed", str(seed)])
        for task in ("laps", "lamp")
        for seed in range(2200, 2208)
    ]
    # How much teaching is enough, and what each rule buys: held-out training set 65 on
    # held-out test seeds 820-839, the teacher and flat PSL beside (docs/control.md).
    + [
        (
            "control-curve-t65",
            ["control", "--train-seed", "65", "--seeds", "820-839", "--curve", "1,2,4,all"]
            + ["--controllers", "teacher,flat,gated", "--scenarios", "task", "--jobs", "2"],
        ),
        (
            "control-ablation-t65",
            ["control", "--train-seed", "65", "--seeds", "820-839", "--ablation"]
            + ["--controllers", "teacher,flat,gated", "--scenarios", "task", "--jobs", "2"],
        ),
        # The same, run at three times the noise it was trained at: the rules about a
        # robot noisier than its demonstrations (robot-noise, rejudge-stop, settle) act here.
        (
            "control-ablation-testnoise3-t65",
            ["control", "--train-seed", "65", "--seeds", "820-839", "--test-noise", "3"]
            + ["--ablation", "--controllers", "teacher,flat,gated", "--scenarios", "task"]
            + ["--jobs", "2"],
        ),
    ]
    # What each rule buys on lamp and laps: training set 85 (held out on 5b634da,
    # development since), the whole task; lamp on test seeds 2000-2009 in two runs,
    # laps on 2000-2003 (docs/tasks.md).
    + [
        (
            f"{task}-control-ablation-t85-{seeds}",
            ["control", "--task", task, "--train-seed", "85", "--seeds", seeds, "--ablation"]
            + ["--controllers", "gated", "--scenarios", "task", "--jobs", "1"],
        )
        for task, seeds in (("lamp", "2000-2003"), ("lamp", "2004-2009"), ("laps", "2000-2003"))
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


def _span(seeds: Any) -> str:
    return f"{seeds[0]}-{seeds[-1]}" if isinstance(seeds, (list, tuple)) and seeds else "none"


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
