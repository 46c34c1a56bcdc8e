"""Exhaustive search, RTBSS and the greedy values against the exact reference."""

from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.fast.model.belief import Belief, initial_belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search import exhaustive, rtbss
from mabsense.fast.search.bound_registry import bound_code
from mabsense.fast.search.bounds import greedy_action, greedy_value, relaxed_greedy_value
from mabsense.fast.search.planners import POMCP, RTBSS, Decision, Exhaustive, plan
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.paper import paper_instance
from mabsense.reference.problem_file import load
from mabsense.reference.relaxations import Bounds, bounds
from mabsense.reference.theory.random_problems import NumpySource, random_monitoring
from mabsense.testing.strategies import monitoring_problems
from tests.cases import CASES, case_ids

PROBLEMS = Path(__file__).parent / "problems"
TOL = 1e-9


def check_against_reference(spec: Monitoring, horizon: int) -> None:
    """Every fast value on one instance against one exact ``bounds`` call."""
    ref = bounds(spec.to_momdp(), horizon=horizon)
    fp = FactoredProblem.from_monitoring(spec)
    b = initial_belief(fp)
    v_star = float(ref.V_star)
    exact = plan(Exhaustive(), fp, b, horizon)
    assert exact.value == pytest.approx(v_star, abs=TOL)
    assert exact.action in ref.optimal_actions
    for a, q in ref.q_values.items():
        assert exact.q_values[a] == pytest.approx(float(q), abs=TOL)
    unbounded = plan(RTBSS("none"), fp, b, horizon)
    assert unbounded.value == pytest.approx(v_star, abs=TOL)
    assert unbounded.action in ref.optimal_actions
    assert (unbounded.belief_nodes, unbounded.action_nodes) == (
        exact.belief_nodes,
        exact.action_nodes,
    )
    assert greedy_value(fp, b, horizon) == pytest.approx(float(ref.V_greedy), abs=TOL)
    assert greedy_action(fp, b) == ref.greedy_action
    assert relaxed_greedy_value(fp, b, horizon) == pytest.approx(float(ref.V_u_greedy), abs=TOL)
    assert relaxed_greedy_value(fp, b, horizon, horizon - 1) == pytest.approx(
        float(ref.V_k_greedy), abs=TOL
    )
    for bound in ("pu", "pk"):
        check_rtbss_is_a_policy_value(plan(RTBSS(bound), fp, b, horizon), ref)
    for bound in ("whittle", "whittle-k"):  # valid bounds: RTBSS is exact (fast/search/whittle.py)
        valid = plan(RTBSS(bound), fp, b, horizon)
        assert valid.value == pytest.approx(v_star, abs=TOL)
        assert valid.action in ref.optimal_actions


def check_rtbss_is_a_policy_value(decision: Decision, ref: Bounds) -> None:
    """What is true of RTBSS with the (not always valid) greedy bounds, each side
    computed by the exact reference: V^{pi_G} <= value <= Q*(b, action) <= V*."""
    q_star = float(ref.q_values[decision.action])
    assert float(ref.V_greedy) - TOL <= decision.value <= q_star + TOL
    assert q_star <= float(ref.V_star) + TOL


def test_rtbss_refuses_bounds_that_are_not_numbers() -> None:
    """A NaN bound would cut arbitrarily; RTBSS raises instead of answering."""
    fp = FactoredProblem.from_monitoring(CASES["2x2-case1"])
    belief = fp.initial_belief()
    corrupted = np.array(belief.p)
    corrupted[1] = np.nan
    object.__setattr__(belief, "p", corrupted)  # past validation, as a buggy caller might
    for name in ("pu", "pk", "whittle", "whittle-k"):
        with pytest.raises(FloatingPointError, match="NaN or infinite"):
            rtbss.search(fp, belief, 3, bound_code(name), True)


@settings(max_examples=100, deadline=None)
@given(monitoring_problems(cells=(1, 4)), st.integers(1, 3))
def test_fast_values_equal_the_exact_values(spec: Monitoring, horizon: int) -> None:
    check_against_reference(spec, horizon)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("unsensed", ["stationary", "same"])
def test_six_cells_at_three_steps(seed: int, unsensed: str) -> None:
    spec = random_monitoring(
        NumpySource(np.random.default_rng(seed)), cells=(6, 6), unsensed=unsensed
    )
    check_against_reference(spec, 3)


def test_the_issue_example_where_the_greedy_bound_fails() -> None:
    """V_u^{pi_G} < V* at T = 2 (reference test_relaxations), in floats too; RTBSS(pu)
    still cuts only the greedy action here (U(b, 0) = L) and finds the optimum."""
    spec = load(PROBLEMS / "two_cells_case1.json")
    ref = bounds(spec.to_momdp(), horizon=2)
    fp = FactoredProblem.from_monitoring(spec)
    b = initial_belief(fp)
    assert relaxed_greedy_value(fp, b, 2) < float(ref.V_star) - 1e-4
    d = plan(RTBSS("pu"), fp, None, 2)
    check_rtbss_is_a_policy_value(d, ref)
    assert (d.action, ref.optimal_actions) == (1, (1,))
    assert d.stats["pruned_actions"] == [0]
    assert d.stats["upper_bounds"][0] == pytest.approx(d.stats["lower_bound"], abs=TOL)
    assert d.value == pytest.approx(float(ref.V_star), abs=TOL)


def test_counts_by_hand_on_two_cells() -> None:
    """A(0) = A(1) = {0, 1}, both observations always possible: T = 1 has 2 action
    nodes and 1 + 2 * 2 belief nodes; T = 2 has 2 + 4 * 2 = 10 and 1 + 2 * 10 = 21."""
    fp = FactoredProblem.from_file(PROBLEMS / "two_cells_case1.json")
    for horizon, actions, beliefs in ((1, 2, 5), (2, 10, 21), (3, 42, 85)):
        d = plan(Exhaustive(), fp, None, horizon)
        assert (d.action_nodes, d.belief_nodes) == (actions, beliefs)


def test_a_zero_probability_branch_is_not_a_belief_node() -> None:
    """One cell with P(Y = 1) = 0, w = identity, q_minus = 0: z = 1 never happens."""
    spec = Monitoring.from_graph(
        grid_graph(1, 1), x0=0, prior=[F(0)], sensed=[(F(0), F(1))], q_minus=F(0)
    )
    d = plan(Exhaustive(), FactoredProblem.from_monitoring(spec), None, 3)
    assert (d.action_nodes, d.belief_nodes, d.value) == (3, 4, 0.0)


PLANNERS = {
    "exhaustive": Exhaustive(),
    "rtbss-none": RTBSS("none"),
    "rtbss-pu": RTBSS("pu"),
    "rtbss-pk": RTBSS("pk"),
    "rtbss-pk-nolower": RTBSS("pk", lower="none"),
    "rtbss-whittle": RTBSS("whittle"),
    "rtbss-whittle-k": RTBSS("whittle-k"),
    "rtbss-whittle-k-nolower": RTBSS("whittle-k", lower="none"),
    "pomcp": POMCP(2000),
}
#: Planners that are exact: the full tree, or RTBSS with a valid upper bound
#: (fast/search/whittle.py).
EXACT = ("exhaustive", "rtbss-none", "rtbss-whittle", "rtbss-whittle-k", "rtbss-whittle-k-nolower")


@pytest.mark.parametrize("planner", list(PLANNERS))
@pytest.mark.parametrize("name", case_ids())
def test_every_planner_on_every_case(name: str, planner: str) -> None:
    spec = CASES[name]
    ref = bounds(spec.to_momdp(), horizon=2)
    fp = FactoredProblem.from_monitoring(spec)
    d = plan(PLANNERS[planner], fp, None, 2, rng=np.random.default_rng(0))
    assert d.action in spec.actions(spec.x0)
    assert d.seconds >= 0 and d.belief_nodes >= 1
    if planner != "pomcp":  # a tree search's value is one of a policy it can follow
        assert float(ref.V_greedy) - TOL <= d.value <= float(ref.q_values[d.action]) + TOL
    else:  # a mean of returns, each within [0, ln 2 (1 + gamma)] at T = 2
        assert 0.0 <= d.value <= np.log(2) * (1 + float(spec.gamma)) + TOL
    if planner in EXACT:
        assert d.value == pytest.approx(float(ref.V_star), abs=TOL)
        assert d.action in ref.optimal_actions


def test_rtbss_prunes_on_the_paper_domain() -> None:
    """Case 1, 6 x 6, T = 4: RTBSS(pk) expands far fewer nodes than exhaustive search."""
    spec = paper_instance(np.random.default_rng(0), "1")
    fp = FactoredProblem.from_monitoring(spec)
    exact = plan(Exhaustive(), fp, None, 4)
    cut = plan(RTBSS("pk"), fp, None, 4)
    assert cut.action_nodes < exact.action_nodes / 10
    assert cut.value <= exact.value + TOL
    assert set(cut.stats["upper_bounds"]) == set(fp.action_set(spec.x0))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda fp, b: plan(Exhaustive(), fp, b, -1), "horizon: must be at least 1"),
        (lambda fp, b: plan(Exhaustive(), fp, b, 0), "horizon: must be at least 1"),
        (lambda fp, b: plan(Exhaustive(), fp, b, 2.0), "horizon: expected an integer"),
        (lambda fp, b: plan(Exhaustive(), fp, Belief(0, [0.5]), 2), "1 marginals, the problem"),
        (lambda fp, b: plan(Exhaustive(), fp, Belief(5, [0.5, 0.5]), 2), "belief x: cell 5"),
        (lambda fp, b: RTBSS("whittle-x"), "bound: expected one of"),
        (lambda fp, b: RTBSS(None), "bound: expected one of"),
        (lambda fp, b: RTBSS("pk", lower="random"), "lower: expected one of"),
        (lambda fp, b: plan(POMCP(), fp, b, 2), "POMCP needs rng"),
        (lambda fp, b: POMCP(simulations=0), "simulations"),
        (lambda fp, b: POMCP(exploration=-1.0), "exploration"),
        (lambda fp, b: POMCP(rollout="smart"), "rollout"),
        (lambda fp, b: plan("exhaustive", fp, b, 2), "settings"),
        (lambda fp, b: greedy_value(fp, b, 0), "horizon"),
        (lambda fp, b: relaxed_greedy_value(fp, b, 2, -1), "k: expected"),
    ],
)
def test_bad_input_is_refused_with_a_clear_message(call, match: str) -> None:
    fp = FactoredProblem.from_file(PROBLEMS / "two_cells_case1.json")
    with pytest.raises(ValueError, match=match):
        call(fp, initial_belief(fp))


def test_recursive_kernels_have_one_signature() -> None:
    """numba's cache segfaults on recursive functions compiled for two signatures
    (issue #6713), e.g. when called with a literal; fast/search/exhaustive.py run_search."""
    fp = FactoredProblem.from_file(PROBLEMS / "two_cells_case1.json")
    for planner in (Exhaustive(), RTBSS("pk"), RTBSS("none", lower="none"), RTBSS("whittle-k")):
        plan(planner, fp, None, 3, tree=True)
    for kernel in (exhaustive._value, rtbss._expand):
        assert len(kernel.signatures) == 1
        assert "Literal" not in str(kernel.signatures[0])
