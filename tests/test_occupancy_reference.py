"""Unit tests of reference/occupancy.py: the LP's shape by hand, the certificates, bad input."""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from mabsense.cli import main
from mabsense.reference.belief import initial_belief
from mabsense.reference.exact import InfoNumber, compare
from mabsense.reference.information import mutual_information
from mabsense.reference.occupancy import (
    OccupancyLP,
    float_policy,
    occupancy_bound,
    occupancy_lp,
    solve_float,
    whittle_multipliers,
)
from mabsense.reference.problem_file import load
from mabsense.reference.theory.occupancy import exact_q_values, exact_value
from mabsense.reference.theory.random_problems import NumpySource, random_momdp
from mabsense.reference.value_iteration import solve
from mabsense.reference.whittle import NotDecomposable
from tests.cases import CASES, case_ids

EXAMPLE = str(Path(__file__).parent / "problems" / "two_cells_case1.json")
SMALL = ["one-cell", "2x1-case1", "3x1-case1-middle", "2x2-case2", "triangle-case2"]


def test_one_cell_one_step_by_hand() -> None:
    """One cell, one decision: one column, LP = R(b_0, 0) = I(Y_0'; Z') exactly."""
    spec = CASES["one-cell"]
    lp = occupancy_lp(spec, None, 1)
    assert lp.columns == 1
    reward = mutual_information(spec.to_momdp(), initial_belief(spec.to_momdp()), 0)
    assert lp.gain(0, lp.copies[0].states[0], 0) == reward
    assert lp.dual_bound({}) == reward
    found = occupancy_bound(spec, None, 1)
    assert found.lower == reward
    assert compare(found.upper, reward) >= 0


def test_two_cells_two_steps_shape() -> None:
    """2x1 grid, T = 2: per copy 1 root state and, at step 1, the two posteriors of the cell
    sensed on its own cell and the rested prior on the other: 4 states x 2 actions."""
    lp = occupancy_lp(CASES["2x1-case1"], None, 2)
    for c, copy in enumerate(lp.copies):
        at_step_1 = [(st.y, st.node) for st in copy.states if st.step == 1]
        assert sum(1 for y, _ in at_step_1 if y == c) == 2
        assert [n for y, n in at_step_1 if y != c] == [copy.arm.belief]  # Case 1: n stays
    assert lp.columns == 16
    assert len(lp.coupling_keys()) == 2 + 4


def test_case2_rest_drifts() -> None:
    """Case 2: the unsensed copy's node moves by r_c = w_c (not the prior any more)."""
    lp = occupancy_lp(CASES["2x2-case2"], None, 2)
    copy = lp.copies[3]
    rested = [st.node for st in copy.states if st.step == 1 and st.y != 3]
    assert rested and all(n == copy.arm.rested(copy.arm.belief) != copy.arm.belief for n in rested)


@pytest.mark.parametrize("name", SMALL)
def test_factored_values_match(name: str) -> None:
    """exact_q_values on the factored belief = value iteration on the joint model, exactly."""
    spec = CASES[name]
    for horizon in (1, 2, 3):
        q = exact_q_values(occupancy_lp(spec, None, horizon))
        joint = solve(spec.to_momdp(), horizon=horizon)
        assert q == joint.q_values


@pytest.mark.parametrize("name", case_ids())
def test_bracket_contains_float_optimum(name: str) -> None:
    """lower <= HiGHS' optimum (float view) <= upper, and V* <= upper, at T = 2."""
    spec = CASES[name]
    found = occupancy_bound(spec, None, 2)
    assert isinstance(found.upper, InfoNumber) and isinstance(found.lower, InfoNumber)
    assert float(found.lower) - 1e-9 <= found.float_value <= float(found.upper) + 1e-9
    v_star = exact_value(occupancy_lp(spec, None, 2))
    assert compare(found.upper, v_star) >= 0


def test_repair_is_feasible() -> None:
    """Any rational policy is repaired into an exactly feasible rho (check_primal passes)."""
    lp = occupancy_lp(CASES["3x1-case1-middle"], None, 3)
    for k in range(3):
        policy = [
            [
                {a: Fraction(hash((c, j, a, k)) % 7) for a, _ in st.moves}
                for j, st in enumerate(cp.states)
            ]
            for c, cp in enumerate(lp.copies)
        ]
        value = lp.check_primal(lp.repair(policy))
        assert compare(value, 0) >= 0


def test_check_primal_refuses_an_infeasible_rho() -> None:
    lp = occupancy_lp(CASES["2x1-case1"], None, 2)
    rho = lp.repair([[{} for _ in cp.states] for cp in lp.copies])
    lp.check_primal(rho)
    broken = [[dict(row) for row in rows] for rows in rho]
    a = next(iter(broken[1][0]))
    broken[1][0][a] += Fraction(1, 10)
    with pytest.raises(AssertionError, match="flow"):
        lp.check_primal(broken)
    moved = [[dict(row) for row in rows] for rows in rho]
    row = moved[1][0]
    first, second = list(lp.agent.actions[lp.x])[:2]
    shift = row.get(first, Fraction(0))
    row[first], row[second] = Fraction(0), row.get(second, Fraction(0)) + shift
    with pytest.raises(AssertionError):
        lp.check_primal(moved)


def test_dual_refuses_multipliers_that_do_not_sum_to_zero() -> None:
    lp = occupancy_lp(CASES["2x1-case1"], None, 2)
    with pytest.raises(ValueError, match="mu: sum over the arms"):
        lp.dual_bound({(0, 0, 0, 0): Fraction(1, 3)})


def test_check_dual_detects_a_violation() -> None:
    lp = occupancy_lp(CASES["2x1-case1"], None, 2)
    mu = whittle_multipliers(lp, Fraction(1, 5))
    values = lp.dual_values(mu)
    lp.check_dual(mu, values)
    values[0][0] = values[0][0] - Fraction(1, 1000)
    with pytest.raises(AssertionError, match="dual constraint"):
        lp.check_dual(mu, values)


def test_float_policy_and_solution_shapes() -> None:
    lp = occupancy_lp(CASES["2x2-case1"], None, 2)
    found = solve_float(lp)
    assert found.columns == lp.columns
    policy = float_policy(found.shares)
    assert all(isinstance(v, Fraction) for rows in policy for row in rows for v in row.values())


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="horizon"):
        occupancy_lp(CASES["2x1-case1"], None, 0)
    with pytest.raises(ValueError, match="horizon"):
        occupancy_lp(CASES["2x1-case1"], None, True)
    with pytest.raises(TypeError):
        occupancy_lp("not a problem", None, 1)  # type: ignore[arg-type]


def test_not_decomposable_is_refused() -> None:
    """Observations that depend on another block (Property 3 broken) do not split into arms."""
    problem = random_momdp(NumpySource(np.random.default_rng(5)), violate=("property3",))
    with pytest.raises(NotDecomposable):
        occupancy_lp(problem, None, 1)


def test_lp_is_an_occupancy_lp_instance() -> None:
    assert isinstance(occupancy_lp(CASES["2x1-case1"], None, 1), OccupancyLP)


def test_cli_exact_occupancy(capsys: pytest.CaptureFixture) -> None:
    assert main(["exact", EXAMPLE, "-T", "2", "--occupancy", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["inequalities"]["V_star <= B_occupancy"] is True
    assert out["B_occupancy"]["float"] >= out["V_star"]["float"] - 1e-12
    assert out["B_occupancy_lower"]["float"] <= out["B_occupancy"]["float"] + 1e-12
    found = occupancy_bound(load(EXAMPLE), None, 2)
    assert InfoNumber.parse(out["B_occupancy"]["exact"]) == found.upper


def test_too_large_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """An LP above MAX_COLUMNS is refused with a one-line error naming the horizon."""
    import mabsense.reference.occupancy as occupancy

    monkeypatch.setattr(occupancy, "MAX_COLUMNS", 20)
    with pytest.raises(ValueError, match="horizon: copy 0 of the occupancy LP"):
        occupancy.occupancy_lp(CASES["2x2-case1"], None, 3)
