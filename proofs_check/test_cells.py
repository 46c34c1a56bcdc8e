"""The paper's theory on n-state cells and |Z|-ary sensors (issue 18), checked exactly.

The class: monitoring problems of 1-4 cells, cell i with n_i in {2, 3, 4} values and a
sensor of |Z| in {2, 3, 4} readings (one likelihood for every cell or one per cell),
Case 1, Case 2 and own rest chains, T <= 4 (``strategies.cell_problems``,
``strategies.cell_instances``).  Nothing in the paper's arguments needs binary cells:
the relaxations only add actions (eq. 6), the cells are independent and the agent
senses the cell it moves to (Properties 1-3, Corollary 1), and the Lagrangian argument
of reference/whittle.py holds for any arms.  Checked here, with exact Fractions and
information numbers and certified comparisons:

* eq. (6): V^piG <= V* <= V_k* <= V_u*, and V_k^piG <= V_k*, V_u^piG <= V_u*
  (``test_chain_of_eq6``);
* Properties 1-3 and the factored prior: Case 1 satisfies them; Case 2 breaks Property 2
  exactly at the cells whose w_i is not the identity, own chains at those whose r_i is
  not (``test_properties``);
* Corollary 1: at beliefs reached in 0-2 steps the posterior factorises (eq. 9) and
  I(Y'; Z' | a) = I(Y'_a; Z') (eq. 10), in every case (r_i moves a cell by its own
  chain, which keeps the product) (``test_corollary``);
* the valid bounds: B(lambda) >= V_u* >= V* and V* <= B_k(lambda) <= B(lambda) at
  several lambda and at the certified minimum, at b_0 and at a child of b_0
  (``test_lagrangian_bound``);
* the exact factored mode gives the joint reference's numbers (V*, the relaxation and
  greedy values, the root Q*, the optimal set, the greedy action)
  (``test_factored_mode_matches_the_joint_reference``).

The greedy claims of Section V (V_u* = V_u^piG, V* <= V_u^piG, and the k versions) are
false on this class as on binary cells: counterexamples with three-state cells and a
three-level sensor are stored in proofs_check/counterexamples/cells/ and re-verified
exactly (``test_stored_counterexample_is_certified``).
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.reference.belief import initial_belief, successors
from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import compare, sign
from mabsense.reference.factored import (
    FactoredModel,
    bounds,
    joint_factors,
    lagrangian_relaxation,
)
from mabsense.reference.information import mutual_information
from mabsense.reference.limits import exact_tree_size
from mabsense.reference.relaxations import bounds as joint_bounds
from mabsense.reference.theory.checks import (
    arm_information,
    check_factored_prior,
    check_mi_separation,
    check_posterior_separation,
    check_property1,
    check_property2,
    check_property3,
)
from mabsense.reference.theory.counterexamples import CLAIMS, verify
from mabsense.reference.whittle import lambda_grid, lambda_max
from mabsense.testing.strategies import cell_instances, cell_problems

FOLDER = Path(__file__).parent / "counterexamples" / "cells"
STORED = sorted(FOLDER.glob("*.json"))
#: Checks on the joint MOMDP keep prod_i n_i small.
JOINT = 48


def _identity(kernel: tuple) -> bool:
    return all(row[j] == (i == j) for i, row in enumerate(kernel) for j in range(len(row)))


@given(cell_instances())
def test_chain_of_eq6(instance: tuple[Monitoring, int]) -> None:
    spec, horizon = instance
    v = bounds(spec, None, horizon)
    assert compare(v.V_greedy, v.V_star) <= 0
    assert compare(v.V_star, v.V_k_star) <= 0
    assert compare(v.V_k_star, v.V_u_star) <= 0
    assert compare(v.V_k_greedy, v.V_k_star) <= 0
    assert compare(v.V_u_greedy, v.V_u_star) <= 0


@given(cell_problems(max_joint=JOINT))
def test_properties(spec: Monitoring) -> None:
    """Case 1 satisfies Properties 1-3; a cell that moves while another is sensed breaks
    Property 2 at every action but its own, and nothing else fails."""
    problem = spec.to_momdp()
    assert check_property1(problem).holds and check_property3(problem).holds
    assert check_factored_prior(problem).holds
    p2 = check_property2(problem)
    moving = [i for i in range(spec.cells) if not _identity(spec.cell(i).rest)]
    expected = {(a, (i,)) for a in range(spec.cells) for i in moving if i != a}
    assert {(f.action, f.variables) for f in p2.failures} == expected
    assert p2.holds == (not expected)
    if spec.unsensed == "stationary":
        assert p2.holds


@given(cell_problems(max_joint=JOINT), st.data())
def test_corollary(spec: Monitoring, data: st.DataObject) -> None:
    problem = spec.to_momdp()
    belief = initial_belief(problem)
    for _ in range(data.draw(st.integers(0, 2))):
        action = data.draw(st.sampled_from(problem.actions[belief.x]))
        belief = data.draw(st.sampled_from(successors(problem, belief, action)))[2]
    assert check_factored_prior(problem, belief=belief).holds
    model = FactoredModel.from_monitoring(spec)
    factors = joint_factors(problem, belief)
    for action in problem.actions[belief.x]:
        assert check_posterior_separation(problem, belief, action).holds
        assert check_mi_separation(problem, belief, action).holds
        mi = mutual_information(problem, belief, action)
        assert mi == arm_information(problem, belief, action)
        arm = model.arms[model.arm_index[action]]
        assert mi == arm.reward(factors.marginals[model.arm_index[action]])


def _lambdas(data: st.DataObject, n_observations: int) -> list[Fraction]:
    grid = lambda_grid(n_observations)
    picks = [Fraction(0), Fraction(-1, 2), lambda_max(n_observations)]
    picks.append(grid[data.draw(st.integers(0, len(grid) - 1))])
    picks.append(data.draw(st.fractions(min_value=-2, max_value=2, max_denominator=40)))
    return picks


@given(cell_instances(max_nodes=300), st.data())
def test_lagrangian_bound(instance: tuple[Monitoring, int], data: st.DataObject) -> None:
    spec, horizon = instance
    model = FactoredModel.from_monitoring(spec)
    belief = model.initial_belief()
    if data.draw(st.booleans()):  # a child of b_0: still factored
        from mabsense.reference.factored.value_iteration import FactoredSolver

        solver = FactoredSolver(model)
        key = solver.key(belief)
        a = data.draw(st.sampled_from(model.actions[belief.x]))
        kids = solver.children(key, model.arm_index[a], model.successor[(belief.x, a)])
        belief = solver.belief(data.draw(st.sampled_from(kids))[1])
    values = bounds(model, belief, horizon)
    plain = lagrangian_relaxation(model, belief, horizon, "plain")
    k = lagrangian_relaxation(model, belief, horizon, "k")
    for lam in _lambdas(data, spec.observations):
        b, b_k = plain.bound(lam), k.bound(lam)
        assert compare(b, values.V_u_star) >= 0, lam
        assert compare(b_k, values.V_star) >= 0, lam
        assert compare(b_k, b) <= 0, lam
    for rel, floor in ((plain, values.V_u_star), (k, values.V_star)):
        found = rel.minimum()
        assert compare(found.value, floor) >= 0
        assert compare(found.value, found.grid_value) <= 0
        assert rel.bound(found.lam) == found.value


@settings(max_examples=max(settings().max_examples // 2, 1))
@given(cell_instances(cell_problems(max_joint=JOINT), horizons=(1, 3), max_nodes=120))
def test_factored_mode_matches_the_joint_reference(instance: tuple[Monitoring, int]) -> None:
    spec, horizon = instance
    problem = spec.to_momdp()
    if exact_tree_size(problem, horizon) > 3000:  # the joint reference's own trees
        horizon = 1
    joint = joint_bounds(problem, horizon=horizon)
    fact = bounds(spec, None, horizon)
    assert fact.values() == joint.values()
    assert fact.q_values == joint.q_values
    assert fact.optimal_actions == joint.optimal_actions
    assert fact.greedy_action == joint.greedy_action


def test_counterexamples_are_stored() -> None:
    assert STORED, "python -m mabsense.reference.theory.counterexamples stores them here"


@pytest.mark.parametrize("path", STORED, ids=[p.name for p in STORED])
def test_stored_counterexample_is_certified(path: Path) -> None:
    """A stored file is Case 1 (Properties 1-3 hold), has a cell with more than two values
    or a sensor with more than two readings, and violates a greedy claim exactly."""
    example = verify(path)
    assert example.problem.unsensed == "stationary" and not example.problem.is_binary
    assert example.violated
    for claim, gap in example.violated.items():
        assert claim in CLAIMS and sign(gap) > 0
