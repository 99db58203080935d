"""The README is a user's guide: the two set-up commands word for word (CI
runs them), under 200 lines, every docs link alive; and docs/results.md is
what ``khepera bench report bench/results`` makes of the committed JSON."""

from __future__ import annotations

import re
from pathlib import Path

from khepera.app.bench.report import load, render

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
SET_UP = (
    "python -m pip install '.[demo]' && khepera demo",
    "python -m pip install '.[test]' && python -m pytest -q",
)


def test_the_readme_has_the_two_set_up_commands_in_code_blocks():
    blocks = re.findall(r"```sh\n(.*?)```", README.read_text(encoding="utf-8"), re.DOTALL)
    lines = {line.strip() for block in blocks for line in block.splitlines()}
    for command in SET_UP:
        assert command in lines


def test_the_readme_is_under_200_lines():
    assert len(README.read_text(encoding="utf-8").splitlines()) < 200


def test_every_docs_link_in_the_readme_exists():
    text = README.read_text(encoding="utf-8")
    links = set(re.findall(r"\]\(((?:docs/)?[\w./-]+\.md)\)", text))
    assert any(link.startswith("docs/") for link in links)
    missing = sorted(link for link in links if not (ROOT / link).is_file())
    assert missing == []


def test_the_docs_tell_no_development_history():
    pattern = re.compile(
        r"this round|previous round|rounds? before|the lead|development seeds?", re.IGNORECASE
    )
    pages = [README] + sorted((ROOT / "docs").glob("*.md"))
    told = [
        f"{p.name}: {m.group(0)}"
        for p in pages
        for m in pattern.finditer(p.read_text(encoding="utf-8"))
    ]
    assert told == []


def test_the_results_page_is_what_the_committed_json_makes():
    page = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    assert page == render(load(ROOT / "bench" / "results")), (
        "docs/results.md is stale: run `khepera bench report bench/results`"
    )
