"""Greedy-bound counterexamples at the paper's size (6 x 6), re-verified.

proofs_check/counterexamples_6x6/ holds what ``mabsense certify --results DIR
--counterexamples`` found in the paper's own domain (reference/theory/paper_size.py):
problem files whose ``notes`` carry the claim (V* <= V_u^piG or V* <= V_k^piG), the
horizon, the source decision and the certificate, and ``search.json`` (how many
beliefs were tried).  Each stored file is re-certified here, by the interval kernels
and independently by arb balls, and its gap must be certified positive.
"""

import json
from pathlib import Path

from mabsense.reference.theory.paper_size import CLAIMS, report_lines, verify

FOLDER = Path(__file__).parent / "counterexamples_6x6"
STORED = sorted(FOLDER.glob("m*-T*.json"))


def test_the_search_is_recorded() -> None:
    summary = json.loads((FOLDER / "search.json").read_text())
    assert summary["tried"] and all(k.split("/")[2] in CLAIMS for k in summary["tried"])
    assert sorted(summary["stored"]) == [p.name for p in STORED]
    found = sum(c["certified"] for c in summary["tried"].values())
    assert (found > 0) == bool(STORED)


def test_every_stored_counterexample_is_certified() -> None:
    """A loop rather than a parametrisation: an empty folder must not turn into a skip."""
    for path in STORED:
        spec, notes = verify(path)
        assert spec.cells == 36 and notes["claim"] in CLAIMS, path.name
        assert float(notes["gap_enclosure"]["lo"]) > 0, path.name


def test_the_theory_report_section_reads_the_files() -> None:
    text = "\n".join(report_lines(FOLDER))
    assert "6 x 6" in text
    for path in STORED:
        assert path.name in text
