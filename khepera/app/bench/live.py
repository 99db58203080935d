"""``khepera bench live``: the per-stage cost of learning live plus
recognition, at libraries of 10k, 100k and 1M events.

The live model (:class:`khepera.app.live.LiveLearner`: three skill
libraries, the session library H, PSLH's profile kept exact, PSLE, PSLH and
the Bayes filter running on the stream) is first grown to the size, in
events learned by H, from the seeded robot-like Markov source of ``bench
psl`` (skills marked in stretches of 300 stages in turn, a new run every
3000 stages). Then each of the next ``--stages`` stages is timed alone
(CPU time of this process, ``process_time_ns``, and the wall clock beside
it; the cyclic GC on as in the program): recognition then learning, the
work ``teleop --learn`` adds to a stage. CPU time is the cost of the work;
on a shared machine the wall clock adds whatever the scheduler takes away
(slices of 4 ms and more while other jobs run), which is reported apart as
``wall_p99_us`` and ``wall_max_us``.
The same stages are timed again learning only and recognizing only (a
stage the robot drove itself), on copies grown alike. Reported per size:
``p50_us``, ``p99_us``, ``max_us`` (microseconds), whether any stage took
longer than the 100 ms stage period (an overrun of the 10 Hz loop: the
loop's own exchange with the robot, about 20 ms at 38400 baud, comes on
top), and the time to build the saved model's dict (``to_dict``, paid once
per save, not per stage).

These machines are shared and noisy: quote ratios measured in one run.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import resource
import sys
import time
from typing import TYPE_CHECKING, Any

from khepera.app.bench.psl import MarkovSource
from khepera.app.options import Subparsers

if TYPE_CHECKING:
    from khepera.app.live import LiveLearner

SIZES = (10_000, 100_000, 1_000_000)
QUICK_SIZES = (2_000, 10_000)
SKILLS = ("load", "corridor", "unload")
STRETCH = 300  # stages per marked stretch
RUN = 3000  # stages per run (a new recording file)
PERIOD_US = 100_000


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "live",
        help="per-stage cost of learning live plus recognition",
        description=__doc__.split("\n\n")[1].replace("\n", " "),
    )
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"sizes {', '.join(map(str, QUICK_SIZES))} (a first look, tests)",
    )
    parser.add_argument(
        "--sizes",
        default=None,
        help=f"comma-separated library sizes in events (default {','.join(map(str, SIZES))})",
    )
    parser.add_argument(
        "--stages", type=int, default=2000, help="stages timed per size and mode (default 2000)"
    )
    parser.add_argument("--seed", type=int, default=1, help="seed of the source (default 1)")
    parser.set_defaults(func=run)


def _marks(stage: int) -> frozenset[str]:
    return frozenset({SKILLS[(stage // STRETCH) % len(SKILLS)]})


def grow(size: int, seed: int) -> tuple[LiveLearner, MarkovSource, float]:
    """A live learner grown to ``size`` events in H, and its source."""
    from khepera.app.live import LiveLearner
    from khepera.events import Discretizer

    learner = LiveLearner(Discretizer(), SKILLS)
    source = MarkovSource(seed)
    stream = source.events(size)
    began = time.perf_counter()
    for k in range(0, len(stream), 2):
        stage = k // 2
        if stage % RUN == 0:
            learner.new_demonstration()
        learner._learn(stream[k], stream[k + 1], _marks(stage))
    return learner, source, time.perf_counter() - began


def _percentile(values: list[int], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))
    return ordered[index] / 1000.0


def _time(learner, events, first_stage: int, mode: str) -> tuple[list[int], list[int]]:
    """(CPU ns, wall ns) per stage: ``mode`` "both" (recognize + learn),
    "learn", "recognize"."""
    took = []
    walls = []
    clock = time.process_time_ns
    wall = time.perf_counter_ns
    for i in range(0, len(events), 2):
        u, y = events[i], events[i + 1]
        marks = _marks(first_stage + i // 2)
        began_wall = wall()
        began = clock()
        if mode == "both":
            learner.events(u, y, marks)
        elif mode == "learn":
            learner._learn(u, y, marks)
        else:
            learner.events(u, y, marks, autonomous=True)
        took.append(clock() - began)
        walls.append(wall() - began_wall)
    return took, walls


def measure(size: int, stages: int, seed: int) -> dict[str, Any]:
    result: dict[str, Any] = {"events": size}
    for mode in ("both", "learn", "recognize"):
        learner, source, build_s = grow(size, seed)
        if mode == "both":
            result["build_s"] = round(build_s, 2)
            result["hypotheses_h"] = len(learner.library)
            result["hypotheses_skills"] = sum(len(lib) for lib in learner.libraries.values())
        events = source.events(2 * stages)
        gc.collect()
        took, walls = _time(learner, events, size // 2, mode)
        prefix = "" if mode == "both" else f"{mode}_"
        result[f"{prefix}p50_us"] = round(_percentile(took, 0.50), 1)
        result[f"{prefix}p99_us"] = round(_percentile(took, 0.99), 1)
        result[f"{prefix}max_us"] = round(max(took) / 1000.0, 1)
        if mode == "both":
            result["wall_p99_us"] = round(_percentile(walls, 0.99), 1)
            result["wall_max_us"] = round(max(walls) / 1000.0, 1)
            result["overruns_10hz"] = sum(1 for t in walls if t / 1000.0 > PERIOD_US)
            began = time.perf_counter()
            learner.to_dict()
            result["to_dict_s"] = round(time.perf_counter() - began, 2)
        del learner, source
        gc.collect()
    return result


def run(args: argparse.Namespace) -> int:
    if args.sizes:
        try:
            sizes = tuple(int(s) for s in args.sizes.split(","))
        except ValueError:
            sizes = ()
        if not sizes or min(sizes) < 100:
            from khepera.errors import ConfigError

            raise ConfigError(
                f"--sizes {args.sizes!r}: give sizes of at least 100 events, comma-separated."
            )
    else:
        sizes = QUICK_SIZES if args.quick else SIZES
    if args.stages < 10:
        from khepera.errors import ConfigError

        raise ConfigError(f"--stages {args.stages}: time at least 10 stages.")
    rows = []
    for size in sizes:
        rows.append(measure(size, args.stages, args.seed))
        if not args.json:
            r = rows[-1]
            print(
                f"{size:>9} events: recognize+learn p50 {r['p50_us']:8.1f} us  p99 "
                f"{r['p99_us']:8.1f} us  max {r['max_us']:9.1f} us  (learn p50 "
                f"{r['learn_p50_us']:.1f}, recognize p50 {r['recognize_p50_us']:.1f}); "
                f"overruns {r['overruns_10hz']}; H {r['hypotheses_h']} hyps; "
                f"to_dict {r['to_dict_s']} s",
                flush=True,
            )
    report = {
        "benchmark": "live",
        "stages_timed": args.stages,
        "seed": args.seed,
        "python": platform.python_version(),
        "sizes": rows,
        "max_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "note": "p50_us, p99_us, max_us: CPU microseconds per stage (recognize + learn; "
        "learn_ and recognize_ alone); wall_: the wall clock, with the "
        "scheduler's share on a shared machine; the stage period is 100000 us",
    }
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        print()
    return 0
