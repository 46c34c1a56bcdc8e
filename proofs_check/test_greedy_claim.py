"""The paper's claim that greedy is optimal in the relaxations, tested honestly.

Claim (Section V, after Proposition 1): under Properties 1-3 with a factored
prior the relaxations are multi-armed bandits whose optimal policies are the
greedy ones, V_u* = V_u^{pi_G} and V_k* = V_k^{pi_G}, so the greedy values are
upper bounds on V* (eq. 6).

Verdict of the exact reference: FALSE.  Monitoring Case 1 satisfies
Properties 1-3 (proofs_check/test_properties.py) and yet, with two cells and
horizon 2 already, the relaxed optimum exceeds the greedy value and the
greedy "upper bound" falls below V*.  Every counterexample stored under
proofs_check/counterexamples/ is re-verified exactly here; the search that
found them is ``mabsense theory`` (module reference.counterexamples).
"""

from fractions import Fraction
from pathlib import Path

import pytest
from hypothesis import find, settings

from mabsense.reference.exact import sign
from mabsense.reference.problem_file import load_with_notes
from mabsense.reference.theory.counterexamples import CLAIMS, check_instance, verify
from mabsense.testing.strategies import monitoring_problems

FOLDER = Path(__file__).parent / "counterexamples"
STORED = sorted(FOLDER.glob("*.json"))


def test_counterexamples_are_stored() -> None:
    assert STORED, "mabsense theory stores the counterexamples it finds here"


@pytest.mark.parametrize("path", STORED, ids=[p.name for p in STORED])
def test_stored_counterexample_is_certified(path: Path) -> None:
    example = verify(path)
    assert example.violated
    for claim, gap in example.violated.items():
        assert claim in CLAIMS
        assert sign(gap) > 0


def test_stored_counterexamples_satisfy_the_premise() -> None:
    """Case 1 (r_i stationary) satisfies Properties 1-3 with a factored prior."""
    for path in STORED:
        problem, _ = load_with_notes(path)
        assert problem.unsensed == "stationary"


def test_every_claim_fails_with_two_cells_at_horizon_two() -> None:
    smallest = {claim: False for claim in CLAIMS}
    for path in STORED:
        problem, notes = load_with_notes(path)
        if problem.cells == 2 and notes["horizon"] == 2:
            for claim in notes["violated"]:
                smallest[claim] = True
    assert all(smallest.values()), smallest


def test_search_finds_a_counterexample_with_static_targets() -> None:
    """Even with w_i = identity (targets never move), greedy is not optimal in P_u."""
    static = monitoring_problems(
        cells=(2, 2),
        unsensed="stationary",
        chain_ranges=((Fraction(0), Fraction(0)), (Fraction(1), Fraction(1))),
    )
    found = find(
        static,
        lambda p: "greedy_optimal_u" in check_instance(p, 2)[1],
        settings=settings(max_examples=3000, deadline=None, database=None, derandomize=True),
    )
    assert all(chain == (0, 1) for chain in found.sensed)
    _, violated = check_instance(found, 2)
    assert sign(violated["greedy_optimal_u"]) > 0
    assert sign(violated["valid_bound_u"]) > 0  # two cells: P_u = P, so the bound fails too
