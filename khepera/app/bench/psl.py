"""``khepera bench psl``: PSL learning and prediction throughput, memory.

Streams come from a seeded variable-order Markov source shaped like the
robot's event sequence: actions (``"u:L,R"``, ten of them) and observations
(``"y:"`` and eight digits 0-2, a few hundred of them) interleaved
``u, y, u, y, ...``. The action depends on the last observation, and for
some observations on the action before too (a second-order context); the
observation depends on the last observation and action, and mostly stays
near the last one, as a robot's sensors do. Same seed, same stream.

Measured per stream size, in CPU seconds of this process (one core):
learning (``learn_one`` on the whole stream, one sequence; the best of three
runs up to 128k events, and once more with the cyclic GC off, to show its
share) and prediction (a tracker over the learned library: ``predict``
then ``push`` per event, on a fresh stream of the same source) in events/s,
the fast learner and the literal oracle side by side (the oracle at the
smallest size only: it scans H every step), then, apart and untimed, the
peak memory under tracemalloc and bytes per hypothesis.

These machines are shared and noisy: quote ratios measured in one run.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import random
import sys
import time
import tracemalloc
from collections.abc import Callable, Sequence
from typing import Any

import psl
from khepera.app.options import Subparsers
from psl import oracle

ACTIONS = (
    "u:5,5",
    "u:0,0",
    "u:-5,-5",
    "u:-5,5",
    "u:5,-5",
    "u:2,5",
    "u:5,2",
    "u:-2,-5",
    "u:-5,-2",
    "u:3,3",
)
OBSERVATIONS = 300
SIZES = (16_000, 128_000, 1_000_000)
QUICK_SIZES = (4_000, 16_000)


class MarkovSource:
    """A seeded variable-order Markov source over robot-like event symbols.

    Tables are drawn on first use from the same generator as the events, so
    the stream is a pure function of the seed.
    """

    def __init__(self, seed: int = 1, observations: int = OBSERVATIONS):
        self._rng = random.Random(seed)
        rng = self._rng
        seen: set[str] = set()
        while len(seen) < observations:
            # Mostly far, some medium, few close: a corridor seen by 8 sensors.
            seen.add("y:" + "".join(rng.choices("012", weights=(6, 3, 1), k=8)))
        self.observations = sorted(seen)
        self.actions = list(ACTIONS)
        # A third of the observations make the action depend on the action before.
        self._second_order = {y for y in self.observations if rng.random() < 0.33}
        self._policy: dict = {}
        self._dynamics: dict = {}
        self._state = (self.observations[0], self.actions[0])

    def _action_table(self, context):
        table = self._policy.get(context)
        if table is None:
            table = self._rng.sample(self.actions, 3)
            self._policy[context] = table
        return table

    def _observation_table(self, context):
        table = self._dynamics.get(context)
        if table is None:
            rng = self._rng
            index = self.observations.index(context[0])
            near = [
                self.observations[(index + rng.randint(-25, 25)) % len(self.observations)]
                for _ in range(2)
            ]
            table = [context[0]] + near
            rng.shuffle(table)
            self._dynamics[context] = table
        return table

    def events(self, count: int) -> list[str]:
        """The next ``count`` events, ``u, y, u, y, ...``; a second call goes on from the first."""
        rng = self._rng
        random_ = rng.random
        observation, action = self._state
        out: list[str] = []
        append = out.append
        while len(out) < count:
            context = (action, observation) if observation in self._second_order else observation
            table = self._action_table(context)
            r = random_()
            action = table[0] if r < 0.85 else table[1] if r < 0.97 else table[2]
            append(action)
            table = self._observation_table((observation, action))
            r = random_()
            observation = table[0] if r < 0.8 else table[1] if r < 0.95 else table[2]
            append(observation)
        self._state = (observation, action)
        del out[count:]
        return out


#: CPU time of this process: the learner is single-threaded, so this is the
#: time on one core, and it is less disturbed by other work on the machine
#: than the wall clock (cache and memory contention still show).
_clock = time.process_time


def _learn(model, stream, collect: bool = True) -> float:
    """CPU seconds to learn ``stream`` as one sequence (optionally with the cyclic GC off)."""
    learn_one = model.learn_one
    gc.collect()
    if not collect:
        gc.disable()
    try:
        began = _clock()
        for event in stream:
            learn_one(event)
        return _clock() - began
    finally:
        gc.enable()


def _predict_fast(model, stream) -> tuple[float, float]:
    """Seconds to predict then push every event through a tracker; the hit rate."""
    tracker = model.tracker()
    predict, push = tracker.predict, tracker.push
    right = 0
    gc.collect()
    began = _clock()
    for event in stream:
        if predict() == event:
            right += 1
        push(event)
    return _clock() - began, right / len(stream)


def _predict_oracle(model, stream) -> tuple[float, float]:
    library = model.library
    right = 0
    began = _clock()
    for i, event in enumerate(stream):
        if oracle.predict(library, stream[:i]) == event:
            right += 1
    return _clock() - began, right / len(stream)


def _memory(stream, counting: str) -> dict:
    """Peak and retained traced memory of learning ``stream`` (untimed)."""
    gc.collect()
    tracemalloc.start()
    model = psl.PSL(counting=counting)
    for event in stream:
        model.learn_one(event)
    current, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "peak_bytes": peak,
        "retained_bytes": current,
        "bytes_per_hypothesis": round(current / max(1, len(model)), 1),
    }


def measure(
    sizes: Sequence[int],
    seed: int,
    counting: str,
    oracle_size: int,
    repeats: int,
    memory: bool,
    say: Callable[[str], None] = lambda text: None,
) -> dict[str, Any]:
    results = []
    for size in sizes:
        source = MarkovSource(seed)
        stream = source.events(size)
        # More of the same source, never learned: what a recognizer would see.
        held_out = source.events(min(size, 128_000))
        best: float | None = None
        for _ in range(repeats if size <= 128_000 else 1):
            model = psl.PSL(counting=counting)
            seconds = _learn(model, stream)
            best = seconds if best is None else min(best, seconds)
        assert best is not None  # repeats >= 1
        no_gc_seconds = _learn(psl.PSL(counting=counting), stream, collect=False)
        predict_seconds, hit_rate = _predict_fast(model, held_out)
        row = {
            "events": size,
            "hypotheses": len(model),
            "longest_body": max(model.counts_by_length(), default=0),
            "learn_events_per_s": round(size / best),
            "learn_us_per_event": round(best / size * 1e6, 3),
            "learn_events_per_s_gc_off": round(size / no_gc_seconds),
            "predict_events_per_s": round(len(held_out) / predict_seconds),
            "held_out_hit_rate": round(hit_rate, 4),
        }
        say(
            f"  {size:>9} events: {row['hypotheses']} hypotheses, learn "
            f"{row['learn_events_per_s']:,} ev/s ({row['learn_events_per_s_gc_off']:,} with the "
            f"GC off), predict {row['predict_events_per_s']:,} ev/s"
        )
        if size == oracle_size:
            reference = oracle.PSL(counting=counting)
            oracle_seconds = _learn(reference, stream)
            row["oracle_learn_events_per_s"] = round(size / oracle_seconds)
            row["learn_speedup_over_oracle"] = round(oracle_seconds / best, 1)
            sample = held_out[:2000]
            oracle_predict, _ = _predict_oracle(reference, sample)
            fast_predict, _ = _predict_fast(model, sample)
            row["oracle_predict_events_per_s"] = round(len(sample) / oracle_predict)
            row["predict_speedup_over_oracle"] = round(oracle_predict / fast_predict, 1)
            say(
                f"  {size:>9} events: oracle learn {row['oracle_learn_events_per_s']:,} ev/s "
                f"({row['learn_speedup_over_oracle']}x slower)"
            )
        if memory:
            row.update(_memory(stream, counting))
            say(
                f"  {size:>9} events: peak {row['peak_bytes'] / 1e6:.1f} MB, "
                f"{row['bytes_per_hypothesis']} bytes per hypothesis"
            )
        results.append(row)
    first, last = results[0], results[-1]
    return {
        "benchmark": "psl",
        "python": platform.python_version(),
        "machine": platform.machine(),
        "seed": seed,
        "counting": counting,
        "source": {"actions": len(ACTIONS), "observations": OBSERVATIONS},
        "sizes": results,
        "cost_ratio_largest_to_smallest": round(
            last["learn_us_per_event"] / first["learn_us_per_event"], 2
        ),
    }


def run(args: argparse.Namespace) -> int:
    sizes = QUICK_SIZES if args.quick else SIZES
    say = (lambda text: None) if args.json else (lambda text: print(text, flush=True))
    say(f"psl bench: counting={args.counting}, seed={args.seed}, sizes={list(sizes)}")
    report = measure(
        sizes,
        args.seed,
        args.counting,
        oracle_size=sizes[0],
        repeats=1 if args.quick else 3,
        memory=not args.no_memory,
        say=say,
    )
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        say(
            f"per-event learning cost, {sizes[-1]} vs {sizes[0]} events: "
            f"{report['cost_ratio_largest_to_smallest']}x"
        )
    return 0


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "psl",
        help="PSL learning/prediction throughput and memory",
        description=(
            "PSL learning and prediction in events/s on deterministic streams of "
            "16k, 128k and 1M events from a seeded variable-order Markov source, "
            "the trie learner against the literal oracle (at 16k), and memory."
        ),
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--quick", action="store_true", help="a short run (4k and 16k events)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the source (default 1)")
    parser.add_argument(
        "--counting",
        choices=psl.COUNTING_POLICIES,
        default="paper",
        help="counting policy of the learner (default paper)",
    )
    parser.add_argument(
        "--no-memory", action="store_true", help="skip the (slow, untimed) tracemalloc pass"
    )
    parser.set_defaults(func=run)


if __name__ == "__main__":  # pragma: no cover
    main_parser = argparse.ArgumentParser(prog="bench.psl")
    register(main_parser.add_subparsers(dest="bench"))
    arguments = main_parser.parse_args(["psl", *sys.argv[1:]])
    sys.exit(arguments.func(arguments))
