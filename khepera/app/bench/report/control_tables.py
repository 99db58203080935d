"""The results page's control tables (``bench control``, its ablation and curve)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any


if TYPE_CHECKING:
    pass
from khepera.app.bench.report.common import (
    _Malformed,
    _f,
    _generic,
    _get,
    _markdown,
    _provenance,
    _span,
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
    for key, label, default in (
        ("train_noise", "training noise", 1.0),
        ("test_noise", "test noise", 1.0),
        ("noise", "noise", 1.0),
        ("style", "teacher style", "steady"),  # the scripted teacher's default person
    ):
        if data.get(key) not in (None, default, "default"):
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
    tasks = {data.get("task") for _, data in files}
    judged = (
        "loaded, carried, set down in the corner and pushed 7-16 cm, within 3x the teacher's "
        "time (docs/control.md)"
        if tasks <= {None, "ltu"}
        else "by the task's judge, each criterion with its physical reading in docs/tasks.md"
    )
    parts = [
        f"Success judged from the simulator's ground truth in virtual time: {judged}. Each "
        "cell: successes / runs.\n"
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
    # An ablation's "without" is its table, not a setting; the noise and style are.
    setting = _control_setting({k: v for k, v in data.items() if k != "without"})
    parts = [
        f"### Ablation, test seeds {span}, training set {data.get('train_seed')}"
        + (f", {setting}" if setting else "")
        + "\n",
        _provenance([(name, data)], f"test {span}; training {data.get('train_seed')}"),
        (
            'Successes / runs with every rule on and with each rule off in turn; "=": the '
            "rule does not act in that controller.\n"
        ),
    ]
    teacher = data.get("teacher")
    if isinstance(teacher, dict) and teacher:
        _check_cells(name, {"teacher": teacher}, "ablation")
        parts.append(f"{_CONTROL_LABELS['teacher']} (the baseline; it sets the budgets):\n")
        parts.append(
            _markdown(
                ["rules"] + list(teacher),
                [["none"] + [f"{c['successes']}/{c['runs']}" for c in teacher.values()]],
            )
        )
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
