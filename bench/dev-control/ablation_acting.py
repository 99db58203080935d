"""The rule-off runs of the JSON ``ablation-b95cb66-*-acting.json`` here
(issue 22): every rule on against each named rule off, on one saved model,
the gated controller only, every scenario of the task.

A rule-off run is made only for the (scenario, seed) units where the
all-on run shows that the rule acted: its counter in the driver's state
(``spin-cap``: ``spins_capped``; ``spin-hold``: ``spins_held``;
``clear-unseen``: ``steered``, the stages ``keep-clear`` steered, which it
hides) or, for ``spot-turn``, a stage at which its phase end
differed from the one without it and the phase had reached it. Elsewhere
the rule changed no action, and the rule-off run is the all-on run (the
runs are deterministic); ``--check N`` runs N such units anyway and
stops if one differs (``checked_not_acting`` in the JSON).

Run from the repository with the code measured first on the path::

    git archive b95cb66 khepera psl fakes teleop | tar -x -C /tmp/code
    PYTHONPATH=/tmp/code .venv/bin/python bench/dev-control/ablation_acting.py \\
        laps MODEL steady 1900-1904 all spot-turn,spin-cap,spin-hold OUT.json --check 2

MODEL: ``khepera bench control --save-model`` (or ``runs.train`` and
``model.save``) of the training set named in the file name. Each unit also
runs the scripted teacher, whose duration sets the budget (3 x), as
``khepera bench control`` does. (The JSON here came from a copy of this
script that also wrote the commit into it; the runs are the same.)
"""

import json
import math
import sys
import time

from khepera.app.bench.control import runs
from khepera.app.bench.control.runs import BUDGET_FACTOR, run_one
from khepera.app.bench.control.summary import summarize
from khepera.app.control import gated as gated_mod
from khepera.app.recognition import RecognitionModel
from khepera.app.tasks import get_task

ACTED: dict[str, int] = {}


def _counting_outcome(original):
    def outcome_of(judge, controller):
        s = controller.driver.state if hasattr(controller, "driver") else None
        if s is not None:
            ACTED["spin-cap"] = s.spins_capped
            ACTED["spin-hold"] = s.spins_held
            ACTED["clear-unseen"] = s.steered if controller.driver.clear_unseen else 0
        return original(judge, controller)

    return outcome_of


def _counting_window_end(original):
    def window_end(self, phase, demonstrated):
        value = original(self, phase, demonstrated)
        if getattr(self, "spot_turn", False):
            self.spot_turn = False
            try:
                other = original(self, phase, demonstrated)
            finally:
                self.spot_turn = True
            if value != other and value <= self.phase_moving < other:
                ACTED["spot-turn"] = ACTED.get("spot-turn", 0) + 1
        return value

    return window_end


def _as_dict(o):
    return dict(
        success=o.success,
        stages=o.stages,
        completed_at=o.completed_at,
        contacts=o.contacts,
        stuck=o.stuck,
        fallbacks=o.fallbacks,
        ended=o.ended,
    )


def main(argv):
    task, model_path, style, seed_range, scenario_names, rule_names, out_path = argv[:7]
    check = int(argv[argv.index("--check") + 1]) if "--check" in argv else 0
    first, last = map(int, seed_range.split("-"))
    seeds = list(range(first, last + 1))
    names = get_task(task).scenario_names
    scenarios = names if scenario_names == "all" else scenario_names.split(",")
    rules = rule_names.split(",")
    model = RecognitionModel.load(model_path)
    runs._outcome_of = _counting_outcome(runs._outcome_of)
    gated_mod.GatedController._window_end = _counting_window_end(
        gated_mod.GatedController._window_end
    )
    common = dict(noise=1.0, style=style, task=task)
    per: dict = {"teacher": {}, "all_on": {}, **{r: {} for r in rules}}
    acted: dict = {r: {} for r in rules}
    units, checked = [], []
    for scenario in scenarios:
        for seed in seeds:
            teacher = run_one(scenario, seed, "teacher", **common)
            budget = int(math.ceil(BUDGET_FACTOR * teacher.stages))
            ACTED.clear()
            on = run_one(scenario, seed, "gated", model, budget, **common)
            counts = {r: ACTED.get(r, 0) for r in rules}
            per["teacher"].setdefault(scenario, []).append(teacher)
            per["all_on"].setdefault(scenario, []).append(on)
            row = dict(scenario=scenario, seed=seed, budget=budget, all_on=_as_dict(on))
            row.update(counts=counts, without={})
            for r in rules:
                off = on
                unchecked = len(checked) < check and r not in [c["rule"] for c in checked]
                if counts[r] > 0 or unchecked:
                    off = run_one(
                        scenario, seed, "gated", model, budget, without=frozenset({r}), **common
                    )
                    row["without"][r] = _as_dict(off)
                    if counts[r] > 0:
                        acted[r].setdefault(scenario, []).append(seed)
                    else:
                        same = _as_dict(off) == _as_dict(on)
                        checked.append(dict(scenario=scenario, seed=seed, rule=r, same=same))
                        assert same, f"{r} did not act but changed {scenario} seed {seed}"
                per[r].setdefault(scenario, []).append(off)
            units.append(row)
            print(scenario, seed, on.ended, counts, time.strftime("%H:%M:%S"), file=sys.stderr)
    result = {
        "benchmark": "control-ablation",
        "how": "bench/dev-control/ablation_acting.py",
        "task": task,
        "style": style,
        "seeds": [first, last],
        "scenarios": scenarios,
        "model": model_path.rsplit("/", 1)[-1],
        "budget_factor": BUDGET_FACTOR,
        "controller": "gated",
        "teacher": {sc: summarize(v) for sc, v in per["teacher"].items()},
        "all_on": {sc: summarize(v) for sc, v in per["all_on"].items()},
        "without": {r: {sc: summarize(v) for sc, v in per[r].items()} for r in rules},
        "acted_on": acted,
        "checked_not_acting": checked,
        "units": units,
    }
    with open(out_path, "w") as out:
        json.dump(result, out, indent=1)


if __name__ == "__main__":
    main(sys.argv[1:])
