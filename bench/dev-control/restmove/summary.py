"""Per set, gated find and whole-task successes with and without rule rest-move,
and the seeds gained and lost (run from the worktree's root)."""

import json
import os
import re

D = "bench/dev-control/restmove"
SCENARIOS = ("find_cylinder", "task")


def seeds(tag, t):
    out = {}
    for line in open(f"{D}/lamp-{tag}-t{t}.err"):
        m = re.match(r"bench control: (\w+) seed (\d+): .*gated (\w+)", line)
        if m:
            out[(m[1], int(m[2]))] = m[3] == "ok"
    return out


def gated(tag, t, scenario):
    return json.load(open(f"{D}/lamp-{tag}-t{t}.json"))["controllers"]["gated"][scenario]


totals = {sc: [0, 0, 0, 0, 0] for sc in SCENARIOS}
for t in range(90, 100):
    if not all(os.path.exists(f"{D}/lamp-{tag}-t{t}.json") for tag in ("on", "off")):
        continue
    on, off, row = seeds("on", t), seeds("off", t), []
    for sc in SCENARIOS:
        a, b = gated("on", t, sc), gated("off", t, sc)
        gained = [s for (c, s), ok in on.items() if c == sc and ok and not off[(c, s)]]
        lost = [s for (c, s), ok in on.items() if c == sc and not ok and off[(c, s)]]
        row.append(
            f"{sc} on {a['successes']}/{a['runs']} off {b['successes']}/{b['runs']} "
            f"gained {gained} lost {lost} fb {a['fallback_rate']:.3f}/{b['fallback_rate']:.3f}"
        )
        k = totals[sc]
        for i, n in enumerate((a["successes"], b["successes"], a["runs"], len(gained), len(lost))):
            k[i] += n
    print(t, " | ".join(row))
for sc, k in totals.items():
    print(sc, "on", k[0], "off", k[1], "of", k[2], "gained", k[3], "lost", k[4])
