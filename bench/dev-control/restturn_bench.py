"""Rule ``rest-turn`` on and off, side by side, on one saved model (issue 23,
development seeds): the gated controller, the scenarios named, each seed.

The run with the rule off is made only where the run with it on shows that
it acted (its counter ``state.rest_turn.acted``); elsewhere it changed no
action and the run without it is the same run (the runs are deterministic;
``--check N`` runs N such units anyway and stops if one differs).

    .venv/bin/python bench/dev-control/restturn_bench.py TASK MODEL SCENARIOS A-B OUT.json [--check N]

MODEL: ``khepera bench control --save-model`` of the training set named in
OUT's file name. Each unit also runs the scripted teacher, whose duration
sets the budget (3 x), as ``khepera bench control`` does.
"""

import json
import math
import os
import subprocess
import sys
import time

from khepera.app.bench.control.runs import BUDGET_FACTOR, run_one
from khepera.app.recognition import RecognitionModel

NAME = "rest-turn"


def _one(task, scenario, seed, model, budget, without=frozenset()):
    seen = {}

    def watch(world, controller, judge):
        seen["c"] = controller

        class _Quiet:
            def on_stage(self, stage):
                pass

            def close(self):
                pass

        return _Quiet()

    o = run_one(scenario, seed, "gated", model, budget, without=without, watch=watch, task=task)
    c = seen.get("c")
    acted = c.driver.state.rest_turn.acted if c is not None else 0
    return o, acted


def main(argv):
    task, model_path, scenarios, seeds, out = argv[:5]
    check = int(argv[argv.index("--check") + 1]) if "--check" in argv else 0
    a, b = (int(x) for x in seeds.split("-"))
    model = RecognitionModel.load(model_path)
    started = time.time()
    result = {
        "task": task,
        "model": model_path,
        "seeds": [a, b],
        "meta": {
            "commit": subprocess.run(
                ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
            ).stdout.strip(),
            "command": " ".join(["restturn_bench.py"] + argv),
            "load_average": round(os.getloadavg()[0], 1),
        },
        "scenarios": {},
    }
    for scenario in scenarios.split(","):
        rows = []
        for seed in range(a, b + 1):
            teacher = run_one(scenario, seed, "teacher", task=task)
            budget = int(math.ceil(BUDGET_FACTOR * teacher.stages))
            on, acted = _one(task, scenario, seed, model, budget)
            if acted or check > 0:
                off, _ = _one(task, scenario, seed, model, budget, frozenset({NAME}))
                if not acted:
                    check -= 1
                    if off.success != on.success or off.stages != on.stages:
                        raise SystemExit(
                            f"{scenario} {seed}: the rule did not act and the run differs"
                        )
            else:
                off = on
            rows.append(
                {
                    "seed": seed,
                    "acted": acted,
                    "with": on.success,
                    "without": off.success,
                    "stages_with": on.stages,
                    "stages_without": off.stages,
                }
            )
            print(
                scenario,
                seed,
                "acted",
                acted,
                "with",
                on.success,
                "without",
                off.success,
                flush=True,
            )
        result["scenarios"][scenario] = {
            "with": sum(r["with"] for r in rows),
            "without": sum(r["without"] for r in rows),
            "runs": len(rows),
            "acted_in": sum(1 for r in rows if r["acted"]),
            "per_seed": rows,
        }
    result["meta"]["wall_s"] = round(time.time() - started)
    with open(out, "w") as f:
        json.dump(result, f, indent=1)
    print(
        json.dumps(
            {
                k: {x: v[x] for x in ("with", "without", "runs", "acted_in")}
                for k, v in result["scenarios"].items()
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1:])
