"""The PSL benchmark's source and report (its figures are never asserted: no timing here)."""

from __future__ import annotations

import json

from khepera.app.bench.psl import ACTIONS, MarkovSource, measure
from khepera.app import cli


def test_the_source_is_deterministic_and_shaped_like_the_robot_stream():
    stream = MarkovSource(seed=3).events(4000)
    assert stream == MarkovSource(seed=3).events(4000)
    assert stream != MarkovSource(seed=4).events(4000)
    assert all(e.startswith("u:") for e in stream[0::2])
    assert all(e.startswith("y:") and len(e) == 10 for e in stream[1::2])
    assert set(stream[0::2]) <= set(ACTIONS)
    assert len(set(stream[1::2])) > 50


def test_a_second_draw_continues_the_stream():
    source = MarkovSource(seed=3)
    first = source.events(100)
    assert first + source.events(100) == MarkovSource(seed=3).events(200)


def test_the_report_compares_the_learner_with_the_oracle_at_the_smallest_size():
    report = measure((300, 600), seed=1, counting="paper", oracle_size=300, repeats=1, memory=True)
    json.dumps(report)
    small, large = report["sizes"]
    assert small["events"] == 300 and large["events"] == 600
    assert "learn_speedup_over_oracle" in small and "learn_speedup_over_oracle" not in large
    assert 0 < small["hypotheses"] <= large["hypotheses"]
    assert large["bytes_per_hypothesis"] > 0


def test_khepera_bench_lists_psl(capsys):
    parser = cli.build_parser()
    args = parser.parse_args(["bench", "psl", "--quick", "--json"])
    assert args.quick and args.json and callable(args.func)
