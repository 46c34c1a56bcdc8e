"""The occupancy bound of reference/occupancy.py and its theory, checked exactly.

Claims (notes (i)-(iii) in reference/occupancy.py, Theorems 1-2 in
reference/theory/occupancy.py):

* the certified upper bound L(mu) is >= V*, its (V, mu) is exactly dual
  feasible and the repaired primal is exactly feasible with a value <= L(mu),
  on Case 1, Case 2 and random factored MOMDPs, at b_0 and at a child of b_0
  (``test_bound_holds_*``), and on every stored counterexample
  (``test_counterexample``);
* it is at least as tight as the Lagrangian bounds: L(mu^lambda) <= B_k(lambda)
  for every lambda, and the LP's certified lower bound is <= min B_k
  (``test_whittle_multipliers``, ``test_at_least_as_tight_as_lagrangian``);
* LP = V* exactly with one arm (``test_one_arm_is_exact``), at t <= 2
  (``test_two_decisions_are_exact``) and without re-sensing (one-way rings,
  ``test_no_resensing_is_exact``), as information numbers;
* not in general: the stored counterexamples (two cells, three decisions, the
  smallest size the theorems allow) have a certified LP value > V*
  (``test_occupancy_counterexample``).

Every comparison is certified (``reference.exact.compare``); no float decides.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction
from pathlib import Path

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.reference.belief import Belief, initial_belief, successors
from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import compare
from mabsense.reference.model import MOMDP
from mabsense.reference.occupancy import occupancy_bound, occupancy_lp, whittle_multipliers
from mabsense.reference.problem_file import load_with_notes
from mabsense.reference.theory.occupancy import (
    exact_value,
    no_resense_multipliers,
    resense_mass,
    ring_lp,
    two_step_multipliers,
    verify,
)
from mabsense.reference.value_iteration import ValueIteration, solve
from mabsense.reference.whittle import lagrangian_minimum, relaxation
from mabsense.testing.strategies import factored_momdps, momdps, monitoring_problems

FOLDER = Path(__file__).parent / "counterexamples"
TWO_CELLS = Path(__file__).parent.parent / "tests" / "problems" / "two_cells_case1.json"
OCCUPANCY = sorted((FOLDER / "occupancy").glob("*.json"))
#: Every stored counterexample: the greedy claims', the occupancy ones and the two-cell file.
COUNTEREXAMPLES = [*sorted(FOLDER.glob("*.json")), *OCCUPANCY, TWO_CELLS]


def _joint(problem: MOMDP | Monitoring) -> MOMDP:
    return problem.to_momdp() if isinstance(problem, Monitoring) else problem


def _v_star(problem: MOMDP | Monitoring, belief: Belief, horizon: int):
    return ValueIteration(_joint(problem)).value(belief, horizon)


@st.composite
def situations(draw, problems: st.SearchStrategy, horizons=(1, 3)):
    """(problem, belief, horizon): b_0, or a child of b_0 (still factored)."""
    problem = draw(problems)
    joint = _joint(problem)
    belief = initial_belief(joint)
    if draw(st.booleans()):
        action = draw(st.sampled_from(joint.actions[belief.x]))
        belief = draw(st.sampled_from(successors(joint, belief, action)))[2]
    return problem, belief, draw(st.integers(*horizons))


def check_bound(problem: MOMDP | Monitoring, belief: Belief, horizon: int) -> None:
    """Notes (i) and (iii): V* <= upper, lower <= upper, both certificates exactly feasible."""
    found = occupancy_bound(problem, belief, horizon, lagrangian=False)
    lp = occupancy_lp(problem, belief, horizon)
    v_star = _v_star(problem, belief, horizon)
    assert compare(found.upper, v_star) >= 0
    assert compare(found.lower, found.upper) <= 0
    lp.check_dual(found.mu, lp.dual_values(found.mu))
    assert lp.check_primal(found.rho) == found.lower
    assert lp.dual_bound(found.mu) == found.upper


@given(situations(monitoring_problems(unsensed="stationary")))
def test_bound_holds_case1(situation) -> None:
    check_bound(*situation)


@given(situations(monitoring_problems(unsensed="same")))
def test_bound_holds_case2(situation) -> None:
    check_bound(*situation)


@given(situations(factored_momdps()))
def test_bound_holds_factored_momdp(situation) -> None:
    check_bound(*situation)


rationals = st.fractions(min_value=-2, max_value=2, max_denominator=40)


@settings(max_examples=max(settings().max_examples // 2, 5))
@given(situations(st.one_of(monitoring_problems(), factored_momdps())), rationals)
def test_whittle_multipliers(situation, lam: Fraction) -> None:
    """Note (ii): L(mu^lambda) <= B_k(lambda) <= B(lambda) for every rational lambda."""
    problem, belief, horizon = situation
    lp = occupancy_lp(problem, belief, horizon)
    value = lp.dual_bound(whittle_multipliers(lp, lam))
    b_k = relaxation(problem, belief, horizon, "k").bound(lam)
    assert compare(value, b_k) <= 0
    assert compare(b_k, relaxation(problem, belief, horizon, "plain").bound(lam)) <= 0


@settings(max_examples=max(settings().max_examples // 2, 5))
@given(situations(st.one_of(monitoring_problems(), factored_momdps())))
def test_at_least_as_tight_as_lagrangian(situation) -> None:
    """LP optimum <= min_lambda B_k: the certified lower end of the LP is below it, and the
    bound returned (which also tries mu^lambda*) is below it too."""
    problem, belief, horizon = situation
    found = occupancy_bound(problem, belief, horizon, lagrangian=True)
    best_k = lagrangian_minimum(problem, belief, horizon, "k")
    assert compare(found.lower, best_k.value) <= 0
    assert compare(found.upper, best_k.value) <= 0
    assert compare(found.upper, _v_star(problem, belief, horizon)) >= 0


@given(
    st.one_of(monitoring_problems(cells=(1, 1)), momdps(arms=(1, 1))),
    st.integers(1, 4),
)
def test_one_arm_is_exact(problem, horizon: int) -> None:
    """Theorem 1: with one arm, L(0) = V* exactly (mu = 0 is the only sum-zero point)."""
    lp = occupancy_lp(problem, None, horizon)
    assert lp.dual_bound({}) == _v_star(problem, initial_belief(_joint(problem)), horizon)


@given(
    situations(
        st.one_of(
            monitoring_problems(unsensed="stationary"),
            monitoring_problems(unsensed="same"),
            monitoring_problems(unsensed="chains"),
            factored_momdps(),
        ),
        horizons=(1, 2),
    )
)
def test_two_decisions_are_exact(situation) -> None:
    """Theorem 2: at t <= 2 the explicit dual point gives L(mu) = V* exactly, so LP = V*."""
    problem, belief, horizon = situation
    lp = occupancy_lp(problem, belief, horizon)
    mu = two_step_multipliers(lp)
    lp.check_dual(mu, lp.dual_values(mu))
    assert lp.dual_bound(mu) == _v_star(problem, belief, horizon)


def test_occupancy_counterexamples_are_stored() -> None:
    assert OCCUPANCY, "mabsense theory stores the occupancy counterexamples here"


@pytest.mark.parametrize("path", OCCUPANCY, ids=[p.name for p in OCCUPANCY])
def test_occupancy_counterexample(path: Path) -> None:
    """LP > V* certified: the stored witness, repaired, is exactly feasible and beats V*."""
    spec, notes = load_with_notes(path)
    assert (spec.cells, notes["horizon"]) == (2, 3)  # the smallest size Theorems 1-2 allow
    v_star, lower = verify(path)
    found = occupancy_bound(spec, None, notes["horizon"], lagrangian=False)
    assert compare(lower, v_star) > 0
    assert compare(lower, found.upper) <= 0


@pytest.mark.parametrize("path", COUNTEREXAMPLES, ids=[p.name for p in COUNTEREXAMPLES])
def test_counterexample(path: Path) -> None:
    """The occupancy bound holds (upper >= V*) on every stored counterexample."""
    spec, notes = load_with_notes(path)
    horizon = 2 if path == TWO_CELLS else notes["horizon"]
    found = occupancy_bound(spec, None, horizon, lagrangian=False)
    assert compare(found.upper, _v_star(spec, initial_belief(spec.to_momdp()), horizon)) >= 0


@st.composite
def rings(draw):
    """Monitoring cells on a one-way ring of 7 (A(x) = {x + 1, x + 2}): no re-sensing for t <= 4."""
    spec = draw(
        monitoring_problems(cells=(3, 3), unsensed=draw(st.sampled_from(["stationary", "same"])))
    )
    cells = 7
    pick = lambda values: [values[i % len(values)] for i in range(cells)]  # noqa: E731
    ring = Monitoring.from_graph(
        nx.cycle_graph(cells),
        x0=0,
        prior=pick(spec.prior),
        sensed=pick(spec.sensed),
        unsensed=spec.unsensed,
        q_minus=spec.q_minus,
        q_plus=spec.q_plus,
        gamma=spec.gamma,
    )
    return ring, draw(st.integers(1, 4))


@settings(max_examples=max(settings().max_examples // 2, 5))
@given(rings())
def test_no_resensing_is_exact(case) -> None:
    """Theorem 3: without re-sensing the explicit dual point gives L(mu) = V* exactly, and any
    exactly feasible primal has no re-sensing mass."""
    spec, horizon = case
    lp = ring_lp(spec, horizon)
    mu = no_resense_multipliers(lp)
    lp.check_dual(mu, lp.dual_values(mu))
    assert lp.dual_bound(mu) == exact_value(lp)
    rho = lp.repair([[{} for _ in copy.states] for copy in lp.copies])
    assert resense_mass(lp, rho) == 0


def test_ring_values_match_the_joint_model() -> None:
    """exact_value on the ring's factored belief = value iteration on the joint ring MOMDP."""
    spec = Monitoring.from_graph(
        nx.cycle_graph(5),
        x0=2,
        prior=[Fraction(k, 7) for k in range(1, 6)],
        sensed=[(Fraction(1, 10), Fraction(4, 5))] * 5,
        unsensed="same",
    )
    joint = spec.to_momdp()
    actions = {x: tuple(sorted({(x + 1) % 5, (x + 2) % 5})) for x in range(5)}
    ring = dataclasses.replace(
        joint, actions=actions, successor={(x, a): a for x in actions for a in actions[x]}
    )
    for horizon in (1, 2, 3):
        assert exact_value(ring_lp(spec, horizon)) == solve(ring, horizon=horizon).value
