"""``khepera demo --quick``, the README's main command, end to end in
virtual time: it records the teacher's quick set, trains every recognizer
twice (thresholds chosen, then fixed), recognizes a run live and prints
both tables beside the paper's, keeping the model with ``--out``.

A file of its own (it records and trains its own set), so that it runs
beside test_recognition_cli.py."""

from __future__ import annotations

from pathlib import Path

from khepera.app import plots
from khepera.app.cli import main


def test_demo_runs_the_main_job_end_to_end(tmp_path, capsys, monkeypatch, smallest_quick_set):
    # The whole path on the smallest set (tests/conftest.py); the quick set
    # itself is recorded and trained by test_recognition_cli.py's fixtures.
    # The figures are an extra the demo never fails for, and are drawn and
    # checked by evaluate --plot (test_recognition_cli.py): here only that
    # the demo asks for them, of its model's first test run, in --out.
    asked = []

    def figures(model, recording, traces, outdir: Path) -> list[Path]:
        asked.append((model, recording, traces, outdir))
        return [outdir / "figure3-template.png"]

    monkeypatch.setattr(plots, "plot_figures", figures)
    assert main(["demo", "--quick", "--speed", "0", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Recognition error over" in out and "paper" in out
    # Two tables (thresholds chosen, then fixed), each with the baselines.
    assert out.count("Recognition error over") == 2 and out.count("majority (") == 2
    model = tmp_path / "demonstrations-seed0" / "model.json.gz"
    assert model.exists() and f"model: {model}" in out
    ((trained, recording, traces, outdir),) = asked
    assert outdir == tmp_path / "figures" and len(recording) > 0
    assert set(traces) == set(trained.methods)
    assert f"figures: {tmp_path / 'figures' / 'figure3-template.png'}" in out
