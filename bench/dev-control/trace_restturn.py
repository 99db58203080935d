"""Trace a gated run of rule ``rest-turn`` (issue 23, development):

    SC=scenario TASK=lamp .venv/bin/python bench/dev-control/trace_restturn.py MODEL SEED NOISE EVERY [WITHOUT]

prints, every EVERY stages and at every stage the rule remembers a spin or
a deadlock is on: stage, pose, the first light's bearing from the world
(deg, + = left of the robot's axis; read from the simulator, for the
analysis only), phase, skill, action, the observation symbol (of the stage
before: the watcher sees a stage before the driver does), deadlock, the
rule's state (spin, its stages, way, stages turned, stages changed) and the
cylinders. From /work/runs/s13/trace/tr2.py."""

import sys
import math
import os
from khepera.app.bench.control import run_one, BUDGET_FACTOR
from khepera.app.recognition.model import RecognitionModel

SC = os.environ.get("SC", "task")
model = RecognitionModel.load(sys.argv[1])
seed = int(sys.argv[2])
noise = float(sys.argv[3])
every = int(sys.argv[4]) if len(sys.argv) > 4 else 20
without = frozenset(sys.argv[5].split(",")) if len(sys.argv) > 5 and sys.argv[5] else frozenset()
TASK = os.environ.get("TASK", "lamp")
t = run_one(SC, seed, "teacher", noise=noise, task=TASK)
budget = int(math.ceil(BUDGET_FACTOR * t.stages))


class W:
    def __init__(s, world, c, judge):
        s.world, s.c, s.j, s.k = world, c, judge, 0

    def on_stage(s, stage):
        s.k += 1
        w = s.world()
        c = s.c
        st = c.driver.state
        tb = st.rest_turn
        L = w.arena.lights[0]
        b = math.degrees(math.atan2(L.y - w.pose.y, L.x - w.pose.x) - w.pose.theta)
        b = (b + 180) % 360 - 180
        cyl = [(round(q.x), round(q.y)) for q in w.cylinders]
        if s.k % every == 0 or st.in_deadlock or tb.spin is not None or tb.acted:
            print(
                s.k,
                f"x={w.pose.x:.0f} y={w.pose.y:.0f} th={math.degrees(w.pose.theta):.1f} lamp={b:+.1f}",
                c.phase,
                c.driving,
                "act",
                stage.action,
                st.observation,
                "dl",
                st.in_deadlock,
                "tb",
                tb.spin,
                tb.run,
                tb.way,
                tb.taps,
                tb.acted,
                "cyl",
                cyl,
                flush=True,
            )

    def close(s):
        pass


o = run_one(
    SC,
    seed,
    "gated",
    model,
    budget,
    noise=noise,
    watch=lambda w, c, j: W(w, c, j),
    without=without,
    task=TASK,
)
print(o)
