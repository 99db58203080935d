"""Mine, from training set T's demonstrations (re-recorded), per skill the longest
run of forward stages with an unchanged view, and the views of the final stops
(development look, not part of the package): python mine.py MODEL T"""

import sys
import tempfile
from collections import Counter

from khepera.app import dataset
from khepera.app.recognition import RecognitionModel, split_for_training
from khepera.app.tasks import get_task
from khepera.recording import load_demonstrations

model = RecognitionModel.load(sys.argv[1])
seed = int(sys.argv[2])
task = get_task("lamp")
with tempfile.TemporaryDirectory() as tmp:
    dataset.record_dataset(tmp, seed, recipe=dataset.training_recipe(task), noise=1.0, task=task)
    train_files, _ = split_for_training([tmp])
    demos = load_demonstrations(train_files)
disc = model.discretizer
for skill, runs in demos.items():
    best, where, runs_len = 0, None, []
    for k, run in enumerate(runs or []):
        run_best, cur = 0, 0
        ys = [disc.stage_events(s)[1] for s in run.stages]
        for i in range(1, len(run.stages)):
            a = tuple(int(v) for v in run.stages[i].action)
            if a[0] > 0 and a[1] > 0 and ys[i] == ys[i - 1]:
                cur += 1
            else:
                cur = 0
            if cur > run_best:
                run_best = cur
                if cur > best:
                    best, where = cur, (k, i, ys[i])
        runs_len.append(run_best)
    print(skill, "longest forward unchanged-view run", best, where, sorted(runs_len)[-8:])

print("-- views at each demonstration's last forward stage, and the stages after it")
for skill, runs in demos.items():
    ends = []
    for run in runs or []:
        ys = [disc.stage_events(s)[1] for s in run.stages]
        acts = [tuple(int(v) for v in s.action) for s in run.stages]
        last = max((i for i, a in enumerate(acts) if a[0] > 0 and a[1] > 0), default=None)
        if last is None:
            continue
        # first stage at which the other part read each value, before the end
        ends.append(
            (
                ys[last],
                Counter(y[10:] for y in ys[: last + 1]).most_common(3),
                [a for a in acts[last + 1 : last + 60 : 6]],
            )
        )
    print(skill)
    for e in ends:
        print("  ", e)
