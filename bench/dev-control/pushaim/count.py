"""Count, per run, the stages rule aim-past turned (development tool):
python count.py MODEL TASK SCENARIO A-B"""

import math
import sys

from khepera.app.bench.control import BUDGET_FACTOR, run_one
from khepera.app.recognition.model import RecognitionModel

model = RecognitionModel.load(sys.argv[1])
task, scenario = sys.argv[2], sys.argv[3]
a, b = (int(x) for x in sys.argv[4].split("-"))


class W:
    def __init__(s, world, c, judge):
        s.c = c
        s.aimed = 0

    def on_stage(s, stage):
        s.aimed = max(s.aimed, s.c.driver.state.aimed)

    def close(s):
        pass


for seed in range(a, b + 1):
    t = run_one(scenario, seed, "teacher", task=task)
    box = []

    def watch(w, c, j):
        box.append(W(w, c, j))
        return box[-1]

    o = run_one(
        scenario,
        seed,
        "gated",
        model,
        int(math.ceil(BUDGET_FACTOR * t.stages)),
        watch=watch,
        task=task,
    )
    print(seed, "ok" if o.success else o.ended, "aimed", box[-1].aimed, flush=True)
