"""``khepera bench live`` runs and reports its keys (figures are never
asserted: they go to the README from a run by hand)."""

from __future__ import annotations

import json

from khepera.app.cli import main


def test_bench_live_reports_p50_and_p99_per_library_size(capsys):
    assert main(["bench", "live", "--sizes", "400,800", "--stages", "20", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [row["events"] for row in report["sizes"]] == [400, 800]
    for row in report["sizes"]:
        for key in (
            "p50_us",
            "p99_us",
            "max_us",
            "learn_p50_us",
            "recognize_p99_us",
            "wall_p99_us",
            "overruns_10hz",
            "hypotheses_h",
            "to_dict_s",
        ):
            assert key in row
        assert 0 < row["p50_us"] <= row["p99_us"] <= row["max_us"]
        assert row["hypotheses_h"] > 0


def test_bench_live_refuses_sizes_it_cannot_use(capsys):
    assert main(["bench", "live", "--sizes", "ten"]) == 1
    assert "give sizes of at least 100 events" in capsys.readouterr().err
