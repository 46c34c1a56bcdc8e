"""Certify's tie-break (issue 23 item 5): exact ties go to the exact factored mode.

tests/problems/grid6x6_tie5.json is a 6 x 6 grid of identical cells with a uniform prior;
from cell 14 the five actions tie exactly at T = 4.  Before the factored mode was plugged
into reference/certify/exact_mode.py, ``mabsense certify`` printed "NOT CERTIFIED ... no
exact mode can solve this instance" with an empty optimal set (36 cells are beyond the
joint reference), although ``mabsense exact`` solves it.  Now the tie is decided exactly,
and where the exact mode is out of reach the JSON still lists the candidates, says they
are undecided and why: ``optimal_actions`` is never empty.
"""

import json
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.reference.certify import exact_mode

TIE = str(Path(__file__).parent / "problems" / "grid6x6_tie5.json")
FIVE = [8, 13, 14, 15, 20]


def _json(argv: list[str], capsys: pytest.CaptureFixture) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_five_way_tie_on_6x6_is_decided_exactly(capsys: pytest.CaptureFixture) -> None:
    cert = _json(["certify", TIE, "-T", "4", "--json"], capsys)
    exact = _json(["exact", TIE, "-T", "4", "--json"], capsys)
    assert cert["complete"] and cert["undecided"] == []
    assert cert["optimal_actions"] == exact["optimal_actions"] == FIVE
    assert cert["ties_resolved_exactly"] == FIVE
    assert main(["certify", TIE, "-T", "4"]) == 0
    out = capsys.readouterr().out
    assert "exact tie: [8, 13, 14, 15, 20]" in out and "NOT CERTIFIED" not in out


def test_beyond_the_exact_mode_the_candidates_are_listed_with_the_reason(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.setattr(exact_mode, "MAX_EXACT_NODES", 100)
    cert = _json(["certify", TIE, "-T", "4", "--json"], capsys)
    assert not cert["complete"]
    assert cert["optimal_actions"] == cert["undecided"] == FIVE
    assert "belief nodes for V* at T = 4, above its limit of 100" in cert["undecided_reason"]
    assert main(["certify", TIE, "-T", "4"]) == 0
    out = capsys.readouterr().out
    assert "NOT CERTIFIED: actions [8, 13, 14, 15, 20] cannot be separated" in out
    assert "above its limit of 100" in out
