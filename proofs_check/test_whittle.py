"""The Lagrangian (Whittle) bound of reference/whittle.py, checked exactly.

Claims (proof notes (i)-(vi) in reference/whittle.py):

* for every rational lambda, B(lambda) >= V_u* >= V* and
  V* <= B_k(lambda) <= B(lambda), on Case 1, Case 2 and random factored
  MOMDPs, horizons 1-3, at b_0 and at a child of b_0 (``test_bound_holds_*``);
* B is convex and the DP's subgradient gives a supporting line
  (``test_convexity``, ``test_supporting_line``);
* at horizon 1, inf B_k = V* and inf B = V_u* (``test_horizon_one``);
* in Case 1 the infimum is at lambda >= 0 (``test_case1_minimum_is_not_negative``);
* where the decomposition is refused it really fails, and where a
  Property-2 violation still decomposes the bound holds
  (``test_violations_are_refused_or_bounded``);
* on every stored counterexample to the paper's greedy bounds the recorded
  greedy bound fails and this bound holds (``test_counterexample``).

Every comparison is certified (``reference.exact.compare``); no float.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.reference.belief import Belief, initial_belief, successors
from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import InfoNumber, compare
from mabsense.reference.model import MOMDP
from mabsense.reference.problem_file import load_with_notes
from mabsense.reference.relaxations import bounds
from mabsense.reference.theory.random_problems import NumpySource, random_momdp
from mabsense.reference.whittle import (
    LagrangianRelaxation,
    NotDecomposable,
    lambda_grid,
    lambda_max,
    relaxation,
)
from mabsense.testing.strategies import factored_momdps, momdps, monitoring_problems

FOLDER = Path(__file__).parent / "counterexamples"
TWO_CELLS = Path(__file__).parent.parent / "tests" / "problems" / "two_cells_case1.json"
#: Stored counterexamples (the folder grows with ``mabsense theory``) and the two-cell file.
COUNTEREXAMPLES = [*sorted(FOLDER.glob("*.json")), TWO_CELLS]
#: The greedy-bound claims of reference.counterexamples and the value they put under V*.
GREEDY_BOUNDS = {"valid_bound_u": "V_u_greedy", "valid_bound_k": "V_k_greedy"}

rationals = st.fractions(min_value=-2, max_value=2, max_denominator=40)


def _joint(problem: MOMDP | Monitoring) -> MOMDP:
    return problem.to_momdp() if isinstance(problem, Monitoring) else problem


@st.composite
def situations(draw, problems: st.SearchStrategy) -> tuple[MOMDP | Monitoring, Belief, int]:
    """(problem, belief, horizon): b_0, or a child of b_0 (still factored)."""
    problem = draw(problems)
    joint = _joint(problem)
    belief = initial_belief(joint)
    if draw(st.booleans()):
        action = draw(st.sampled_from(joint.actions[belief.x]))
        children = successors(joint, belief, action)
        belief = draw(st.sampled_from(children))[2]
    return problem, belief, draw(st.integers(1, 3))


def lambdas(draw, rel: LagrangianRelaxation) -> list[Fraction]:
    """lambda = 0, negative ones, lambda_max, two grid points and two random rationals."""
    grid = lambda_grid(rel.n_observations)
    picks = [Fraction(0), Fraction(-1, 2), Fraction(-3), lambda_max(rel.n_observations)]
    picks += [grid[draw(st.integers(0, len(grid) - 1))] for _ in range(2)]
    return picks + [draw(rationals) for _ in range(2)]


def check_bound(problem: MOMDP | Monitoring, belief: Belief, horizon: int, draw) -> None:
    """Notes (ii)-(iv): B >= V_u* >= V*, V* <= B_k <= B, at many lambda and the minimum."""
    values = bounds(_joint(problem), belief, horizon)
    plain = relaxation(problem, belief, horizon, "plain")
    k = relaxation(problem, belief, horizon, "k")
    for lam in lambdas(draw, plain):
        b, b_k = plain.bound(lam), k.bound(lam)
        assert isinstance(b, InfoNumber) and isinstance(b_k, InfoNumber)
        assert compare(b, values.V_u_star) >= 0, lam
        assert compare(b_k, values.V_star) >= 0, lam
        assert compare(b_k, b) <= 0, lam
    for rel, floor in ((plain, values.V_u_star), (k, values.V_star)):
        found = rel.minimum()
        assert isinstance(found.lam, Fraction)
        assert compare(found.value, floor) >= 0
        assert compare(found.value, found.grid_value) <= 0
        assert found.lower is None or compare(found.lower, found.value) <= 0
        assert rel.bound(found.lam) == found.value


#: The bound checks are cheap (a few tenths of a second each): run more of them.
MORE = settings(max_examples=4 * settings().max_examples)


@MORE
@given(situations(monitoring_problems(unsensed="stationary")), st.data())
def test_bound_holds_case1(situation, data) -> None:
    check_bound(*situation, data.draw)


@MORE
@given(situations(monitoring_problems(unsensed="same")), st.data())
def test_bound_holds_case2(situation, data) -> None:
    check_bound(*situation, data.draw)


@settings(max_examples=2 * settings().max_examples)
@given(situations(factored_momdps()), st.data())
def test_bound_holds_factored_momdp(situation, data) -> None:
    check_bound(*situation, data.draw)


problems_any_case = st.one_of(monitoring_problems(cells=(1, 3)), factored_momdps())


@given(problems_any_case, st.integers(1, 3), rationals, rationals, st.sampled_from(["plain", "k"]))
def test_convexity(problem, horizon: int, lam1: Fraction, lam2: Fraction, variant: str) -> None:
    """Note (v): B((l1 + l2) / 2) <= (B(l1) + B(l2)) / 2, exactly."""
    rel = relaxation(problem, None, horizon, variant)
    middle = rel.bound((lam1 + lam2) / 2)
    assert compare(middle * 2, rel.bound(lam1) + rel.bound(lam2)) <= 0


@given(problems_any_case, st.integers(1, 3), rationals, rationals, st.sampled_from(["plain", "k"]))
def test_supporting_line(problem, horizon: int, lam1: Fraction, lam2: Fraction, variant) -> None:
    """Note (v): B(l2) >= B(l1) + s(l1) (l2 - l1), s the subgradient found at l1."""
    rel = relaxation(problem, None, horizon, variant)
    at1 = rel.evaluate(lam1)
    assert compare(rel.bound(lam2), at1.line(lam2)) >= 0


@given(situations(st.one_of(monitoring_problems(cells=(1, 3)), factored_momdps())))
def test_horizon_one(situation) -> None:
    """At t = 1, B_k(l) = l + sum_{a in A(x)} max(rho_a - l, 0): inf B_k = V*, inf B = V_u*.

    The infimum is max_a rho_a, irrational in general, so the minimum found
    is above it by at most the refinement tolerance, and the certified lower
    end of the bracket is below it.
    """
    problem, belief, _ = situation
    values = bounds(_joint(problem), belief, 1)
    for variant, target in (("k", values.V_star), ("plain", values.V_u_star)):
        found = relaxation(problem, belief, 1, variant).minimum()
        assert compare(found.value, target) >= 0
        assert compare(found.value - target, Fraction(1, 10**9)) <= 0
        assert found.lower is not None and compare(found.lower, target) <= 0


@given(monitoring_problems(cells=(1, 3), unsensed="stationary"), st.integers(1, 4))
def test_case1_minimum_is_not_negative(spec: Monitoring, horizon: int) -> None:
    """Note (vi): in Case 1 the subgradient at lambda = 0 is <= 0, so inf B is at lambda >= 0."""
    for variant in ("plain", "k"):
        rel = relaxation(spec, None, horizon, variant)
        assert rel.evaluate(Fraction(0)).slope <= 0
        assert rel.minimum().lam >= 0


@given(
    st.sampled_from(["property1", "property3", "factored_prior"]).flatmap(
        lambda v: momdps(violate=(v,)).map(lambda p: (v, p))
    ),
    st.integers(1, 2),
)
def test_violations_that_couple_arms_are_refused(case, horizon: int) -> None:
    """Overlapping blocks, observations of other blocks and correlated priors never split
    into independent arms: both variants refuse them (note (i))."""
    _, problem = case
    for variant in ("k", "plain"):
        with pytest.raises(NotDecomposable):
            relaxation(problem, None, horizon, variant)


def test_property2_violations_are_refused_or_bounded() -> None:
    """A Property-2 violation (a variable moves under another block's action) still
    decomposes when that motion is the block's only rest kernel (note (i)); then the
    bound must hold.  Both branches are exercised on 40 seeded instances."""
    decomposed = refused = 0
    for seed in range(40):
        source = NumpySource(np.random.default_rng([seed, 7]))
        problem = random_momdp(source, violate=("property2",))
        try:
            rel = relaxation(problem, None, 2, "k")
        except NotDecomposable:
            refused += 1
            continue
        decomposed += 1
        values = bounds(problem, horizon=2)
        assert compare(rel.minimum().value, values.V_star) >= 0
        plain = relaxation(problem, None, 2, "plain").minimum().value
        assert compare(plain, values.V_u_star) >= 0
    assert decomposed >= 10 and refused >= 10, (decomposed, refused)


@pytest.mark.parametrize("path", COUNTEREXAMPLES, ids=[p.name for p in COUNTEREXAMPLES])
def test_counterexample(path: Path) -> None:
    """The recorded greedy bound fails (V^piG_relaxed < V*) and the Lagrangian bound holds."""
    spec, notes = load_with_notes(path)
    if path == TWO_CELLS:
        horizon, recorded = 2, set(GREEDY_BOUNDS)  # V_u^piG = V_k^piG < V* here
    else:
        horizon, recorded = notes["horizon"], set(notes["violated"]) & set(GREEDY_BOUNDS)
    values = bounds(spec.to_momdp(), horizon=horizon)
    for claim in recorded:
        assert compare(getattr(values, GREEDY_BOUNDS[claim]), values.V_star) < 0, claim
    plain = relaxation(spec, None, horizon, "plain").minimum()
    k = relaxation(spec, None, horizon, "k").minimum()
    assert compare(plain.value, values.V_u_star) >= 0
    assert compare(k.value, values.V_star) >= 0
    assert compare(k.value, plain.value) <= 0
