"""The committed case reports say which of their figures are certified and link the
certified verdicts (issue 23 item 5; fast/experiments/paper/cases.py writes the sentence)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPORTS = Path(__file__).resolve().parents[1] / "reports"


@pytest.mark.parametrize("name", ["case1.md", "case2.md"])
def test_a_case_report_links_the_certified_verdicts(name: str) -> None:
    text = (REPORTS / name).read_text(encoding="utf-8")
    assert "Which figures are certified" in text
    assert "](certified.md)" in text
    assert (REPORTS / "certified.md").is_file()
