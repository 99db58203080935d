"""Trace a gated lamp run stage by stage (development tool, reads the simulator's world
for the analysis only): SC=scenario python trace.py MODEL SEED NOISE EVERY [WITHOUT]

Prints per stage: pose, the cylinder's bearing off the robot's axis (deg, + left), the
lamp's bearing off the axis, the lamp's bearing from the cylinder against the contact
normal (deg: how far the push points off the lamp), the robot's distance from the
lamp-cylinder line (mm, + left of the line looking at the lamp), phase, driving skill,
the observation symbol, the action, rule counters, IR 1-4."""

import math
import os
import sys

from khepera.app.bench.control import BUDGET_FACTOR, run_one
from khepera.app.recognition.model import RecognitionModel

SC = os.environ.get("SC", "task")
model = RecognitionModel.load(sys.argv[1])
seed, noise = int(sys.argv[2]), float(sys.argv[3])
every = int(sys.argv[4]) if len(sys.argv) > 4 else 20
without = frozenset(sys.argv[5].split(",")) if len(sys.argv) > 5 and sys.argv[5] else frozenset()
t = run_one(SC, seed, "teacher", noise=noise, task="lamp")
budget = int(math.ceil(BUDGET_FACTOR * t.stages))


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


class W:
    def __init__(s, world, c, judge):
        s.world, s.c, s.j, s.k = world, c, judge, 0

    def on_stage(s, stage):
        s.k += 1
        w = s.world()
        c = s.c
        st = c.driver.state
        x, y, th = w.pose
        free = [q for q in w.cylinders if not q.carried]
        cy = min(free, key=lambda q: math.hypot(q.x - x, q.y - y))
        lx, ly = w.arena.lights[0].x, w.arena.lights[0].y
        cb = math.degrees(wrap(math.atan2(cy.y - y, cy.x - x) - th))
        lb = math.degrees(wrap(math.atan2(ly - y, lx - x) - th))
        normal = math.atan2(cy.y - y, cy.x - x)
        err = math.degrees(wrap(math.atan2(ly - cy.y, lx - cy.x) - normal))
        # signed distance of the robot from the line lamp->cylinder (+: left looking at the lamp)
        ux, uy = (lx - cy.x), (ly - cy.y)
        n = math.hypot(ux, uy)
        off = ((x - cy.x) * (-uy) + (y - cy.y) * ux) / n
        gap = math.hypot(cy.x - x, cy.y - y)
        near = gap < 130
        if s.k % every == 0 or (near and os.environ.get("NEAR", "1") == "1") or st.in_deadlock:
            ir = list(stage.proximity)
            print(
                s.k,
                f"x={x:.0f} y={y:.0f} th={math.degrees(th):.0f} cyl={cb:+.0f} lamp={lb:+.0f}",
                f"err={err:+.0f} off={off:+.0f} gap={gap:.0f} c2l={math.hypot(lx - cy.x, ly - cy.y):.0f}",
                c.phase,
                c.driving,
                st.observation,
                "act",
                tuple(stage.action),
                f"ka={st.kept_ahead} fa={st.faced} aim={getattr(st, 'aimed', 0)}:{getattr(st, 'aiming', 0)} dl={int(st.in_deadlock)}",
                "ir",
                ir[1:5],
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
    task="lamp",
)
print(o)
