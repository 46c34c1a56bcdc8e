"""The fast Lagrangian (Whittle) bounds against the exact reference (reference/whittle.py).

* ``test_bound_equals_the_exact_grid_minimum``: U_t(b) = min_j B_t(lambda_j) equals the
  reference's ``grid_value`` within 1e-9, plain and k, at b_0 and at a child, and
  B_t and its subgradient equal ``LagrangianRelaxation.evaluate`` at several lambda_j.
* ``test_search_bounds_equal_the_exact_ones`` (and ``_at_five_steps``,
  ``test_closed_forms_with_tied_rewards``, ``test_one_cache_slot``): every U(b, a) RTBSS
  records in its tree equals R(b, a) + gamma sum_z p(z | b, a) grid_value(tau(b, a, z))
  (so the lazy caches, the path corrections and the closed forms of fast/search/whittle.py
  hold at every depth, also when every cache entry is evicted at once).
* ``test_rtbss_whittle_is_optimal``, ``test_counterexamples``: RTBSS with either bound
  returns V* and an exactly optimal action, including where the paper's greedy bounds fail.
* ``test_the_6x6_grid``: the same on the paper's grid at T <= 2.
* ``test_warm_start_does_not_change_the_minimum``: the search returns the minimum over
  the whole grid from any warm start.
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction as F
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mabsense.fast.search.whittle as fast_whittle
from mabsense.fast.model.belief import Belief, update
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.planners import RTBSS, Exhaustive, plan
from mabsense.fast.search.whittle import LAMBDAS, whittle_bound, whittle_curve, whittle_point
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.paper import paper_instance
from mabsense.reference.problem_file import load, load_with_notes
from mabsense.reference.value_iteration import solve
from mabsense.reference.whittle import arms_from_monitoring, lambda_grid, relaxation
from mabsense.testing.strategies import monitoring_problems
from tests.cases import CASES

TOL = 1e-9
ROOT = Path(__file__).parent.parent
COUNTEREXAMPLES = sorted((ROOT / "proofs_check" / "counterexamples").glob("*.json"))
TWO_CELLS = ROOT / "tests" / "problems" / "two_cells_case1.json"
GRID = lambda_grid(2)
VARIANTS = {"whittle": "plain", "whittle-k": "k"}

#: Case 1, Case 2 and own rest chains, 2-4 cells.
small_problems = st.one_of(
    *(monitoring_problems(cells=(2, 4), unsensed=u) for u in ("stationary", "same", "chains"))
)


def exact_child(spec: Monitoring, a: int, z: int) -> tuple[F, Monitoring] | None:
    """(p(z | b, a), the monitoring instance at tau(b, a, z)) for b = (x0, prior), exactly."""
    marginals = []
    eta = F(0)
    for c, p in enumerate(spec.prior):
        if c != a:
            p01, p11 = spec.rest_chain(c)
            marginals.append((1 - p) * p01 + p * p11)
            continue
        p01, p11 = spec.sensed[a]
        s = (1 - p) * p01 + p * p11
        like0, like1 = spec.observation_row(0)[z], spec.observation_row(1)[z]
        eta = (1 - s) * like0 + s * like1
        if eta == 0:
            return None
        marginals.append(s * like1 / eta)
    return eta, dataclasses.replace(spec, x0=a, prior=tuple(marginals))


def grid_value(spec: Monitoring, horizon: int, variant: str) -> float:
    """The reference's exact grid minimum at (x0, prior), as a float."""
    return float(relaxation(spec, None, horizon, variant).minimum(refine=False).grid_value)


def exact_reward(spec: Monitoring, a: int) -> float:
    """R(b, a) = I(Y'_a; Z') at (x0, prior), exactly (reference arms)."""
    arm = arms_from_monitoring(spec)[a]
    return float(arm.reward(arm.belief))


def exact_upper(spec: Monitoring, a: int, horizon: int, variant: str) -> float:
    """R(b, a) + gamma sum_z p(z | b, a) U_{h-1}(tau(b, a, z)) with the exact U, U_0 = 0."""
    future = 0.0
    if horizon > 1:
        for z in (0, 1):
            child = exact_child(spec, a, z)
            if child is not None:
                future += float(child[0]) * grid_value(child[1], horizon - 1, variant)
    return exact_reward(spec, a) + float(spec.gamma) * future


def fast_belief(spec: Monitoring) -> Belief:
    return Belief(spec.x0, [float(p) for p in spec.prior])


# -- the bound at a belief -------------------------------------------------------


def check_bound(spec: Monitoring, horizon: int, picks: list[int]) -> None:
    fp = FactoredProblem.from_monitoring(spec)
    b = fast_belief(spec)
    for variant in ("plain", "k"):
        rel = relaxation(spec, None, horizon, variant)
        found = rel.minimum(refine=False)
        fast = whittle_bound(fp, b, horizon, variant)
        assert fast.value == pytest.approx(float(found.grid_value), abs=TOL)
        for j in {0, len(GRID) - 1, GRID.index(found.grid_lam), *picks}:
            point, exact = whittle_point(fp, b, horizon, j, variant), rel.evaluate(GRID[j])
            assert point.lam == float(GRID[j])
            assert point.value == pytest.approx(float(exact.value), abs=TOL)
            assert point.slope == pytest.approx(float(exact.slope), abs=TOL)


@settings(max_examples=25, deadline=None)
@given(small_problems, st.integers(1, 3), st.data())
def test_bound_equals_the_exact_grid_minimum(spec: Monitoring, horizon: int, data) -> None:
    picks = [data.draw(st.integers(0, len(GRID) - 1)) for _ in range(2)]
    check_bound(spec, horizon, picks)
    a = data.draw(st.sampled_from(spec.actions(spec.x0)))
    child = exact_child(spec, a, data.draw(st.integers(0, 1)))
    if child is not None and horizon > 1:
        check_bound(child[1], horizon - 1, picks)


def test_the_fast_child_is_the_exact_child() -> None:
    """The float update of fast/model/belief.py against exact_child (used by every test here)."""
    spec = load(TWO_CELLS)
    fp = FactoredProblem.from_monitoring(spec)
    for z in (0, 1):
        _, child = exact_child(spec, 0, z)
        fast = update(fp, fast_belief(spec), 0, z)
        assert fast.x == child.x0
        assert fast.p.tolist() == pytest.approx([float(p) for p in child.prior], abs=1e-15)


# -- the bounds inside RTBSS -----------------------------------------------------


def recorded_beliefs(spec: Monitoring, decision) -> dict[int, Monitoring]:
    """The exact instance at every belief node of a recorded tree (node -> instance)."""
    g = decision.tree
    at = {0: spec}
    for node in nx.topological_sort(g):
        attrs = g.nodes[node]
        if attrs["kind"] != "belief" or node == 0:
            continue
        (action_node,) = g.predecessors(node)
        (parent,) = g.predecessors(action_node)
        at[node] = exact_child(at[parent], attrs["action"], attrs["observation"])[1]
    return at


def check_search_bounds(spec: Monitoring, horizon: int, bound: str) -> None:
    """Every recorded U(b, a) (expanded or pruned) against the exact formula."""
    fp = FactoredProblem.from_monitoring(spec)
    decision = plan(RTBSS(bound), fp, None, horizon, tree=True)
    g = decision.tree
    at = recorded_beliefs(spec, decision)
    for node, attrs in g.nodes(data=True):
        if attrs["kind"] == "action":
            (parent,) = g.predecessors(node)
            h = horizon - attrs["depth"]
            expected = exact_upper(at[parent], attrs["action"], h, VARIANTS[bound])
            assert attrs["upper"] == pytest.approx(expected, abs=TOL)
    root = [exact_upper(spec, a, horizon, VARIANTS[bound]) for a in spec.actions(spec.x0)]
    assert decision.stats["root_bound"] == pytest.approx(max(root), abs=TOL)


@pytest.mark.parametrize("bound", list(VARIANTS))
@settings(max_examples=10, deadline=None)
@given(spec=monitoring_problems(cells=(2, 3)), horizon=st.integers(2, 3))
def test_search_bounds_equal_the_exact_ones(spec: Monitoring, horizon: int, bound: str) -> None:
    check_search_bounds(spec, horizon, bound)


@pytest.mark.parametrize("bound", list(VARIANTS))
@pytest.mark.parametrize("name", ["3x1-case1-middle", "triangle-case2"])
def test_search_bounds_at_five_steps(name: str, bound: str) -> None:
    """T = 5: cells touched on the path with three or more steps left (cached passes
    along their rest chains, ``_fill_slot``)."""
    check_search_bounds(CASES[name], 5, bound)


@pytest.mark.parametrize("bound", list(VARIANTS))
@pytest.mark.parametrize("prior", [F(1, 2), F(1, 3), F(2, 5), F(3, 10)])
def test_closed_forms_with_tied_rewards(prior: F, bound: str) -> None:
    """Three identical cells: at the children the two unsensed neighbours tie for R_max,
    so no grid point need lie in [R_2, R_max] and both candidates of the one-step
    closed forms (``one_step_bound``, ``_closed_form_plain1``) are needed."""
    spec = Monitoring.from_graph(
        nx.cycle_graph(3), x0=0, prior=[prior] * 3, sensed=[(F(1, 10), F(9, 10))] * 3
    )
    check_search_bounds(spec, 2, bound)
    check_search_bounds(spec, 3, bound)


@pytest.mark.parametrize("name", ["2x2-case1", "triangle-case2", "3x1-own-chains"])
def test_one_cache_slot(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """With one cache entry per (cell, depth) and (x, t), every lambda evicts the last:
    the values must not change (the lazy caches re-fill what was evicted)."""
    monkeypatch.setattr(fast_whittle, "CACHE_SLOTS", 1)
    for bound in VARIANTS:
        check_search_bounds(CASES[name], 4, bound)
    check_bound(CASES[name], 3, [100, 700])


# -- RTBSS with the valid bounds is exact ----------------------------------------


def check_optimal(spec: Monitoring, horizon: int) -> None:
    """RTBSS(whittle), RTBSS(whittle-k): value = V* and Q*(b, action) = V* within 1e-9."""
    exact = solve(spec.to_momdp(), None, horizon)
    v_star = float(exact.value)
    fp = FactoredProblem.from_monitoring(spec)
    for bound in VARIANTS:
        d = plan(RTBSS(bound), fp, None, horizon)
        assert d.value == pytest.approx(v_star, abs=TOL)
        assert float(exact.q_values[d.action]) == pytest.approx(v_star, abs=TOL)
        assert d.action in exact.optimal_actions
        assert d.stats["root_bound"] >= v_star - TOL


@settings(max_examples=25, deadline=None)
@given(small_problems, st.integers(1, 3))
def test_rtbss_whittle_is_optimal(spec: Monitoring, horizon: int) -> None:
    check_optimal(spec, horizon)


@pytest.mark.parametrize("path", [*COUNTEREXAMPLES, TWO_CELLS], ids=lambda p: p.stem)
def test_counterexamples(path: Path) -> None:
    """The stored instances where V_u^{pi_G} or V_k^{pi_G} < V* (proofs_check)."""
    spec, notes = load_with_notes(path)
    horizon = notes.get("horizon", 2)
    check_optimal(spec, horizon)
    fp = FactoredProblem.from_monitoring(spec)
    v_star = float(solve(spec.to_momdp(), None, horizon).value)
    for variant in ("plain", "k"):
        bound = whittle_bound(fp, fast_belief(spec), horizon, variant).value
        assert bound == pytest.approx(grid_value(spec, horizon, variant), abs=TOL)
        assert bound >= v_star - TOL


# -- the 6 x 6 grid --------------------------------------------------------------


def grid_instance(unsensed: str, x0: int, seed: int) -> Monitoring:
    """A 6 x 6 instance with small rationals (fast exact arithmetic)."""
    rng = np.random.default_rng(seed)
    chains = [(F(int(rng.integers(0, 5)), 20), F(int(rng.integers(16, 21)), 20)) for _ in range(36)]
    return Monitoring.from_graph(
        grid_graph(6, 6),
        x0=x0,
        prior=[F(int(rng.integers(0, 21)), 20) for _ in range(36)],
        sensed=chains,
        unsensed=unsensed,
        grid=(6, 6),
    )


@pytest.mark.parametrize(("unsensed", "x0", "seed"), [("stationary", 14, 1), ("same", 0, 2)])
def test_the_6x6_grid(unsensed: str, x0: int, seed: int) -> None:
    spec = grid_instance(unsensed, x0, seed)
    fp = FactoredProblem.from_monitoring(spec)
    for horizon in (1, 2):
        for variant in ("plain", "k"):
            fast = whittle_bound(fp, fast_belief(spec), horizon, variant).value
            assert fast == pytest.approx(grid_value(spec, horizon, variant), abs=TOL)
    v_star = plan(Exhaustive(), fp, None, 2).value
    for bound in VARIANTS:
        assert plan(RTBSS(bound), fp, None, 2).value == pytest.approx(v_star, abs=TOL)
        check_search_bounds(spec, 2, bound)


@pytest.mark.parametrize(("case", "horizon"), [("1", 4), ("2-medium", 3)])
def test_warm_start_does_not_change_the_minimum(case: str, horizon: int) -> None:
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(3), case))
    rng = np.random.default_rng(4)
    for _ in range(3):
        b = Belief(int(rng.integers(36)), rng.uniform(0, 1, 36))
        for variant in ("plain", "k"):
            values, _ = whittle_curve(fp, b, horizon, variant)
            for start in (0, 1, 300, 512, 1000, 1024):
                found = whittle_bound(fp, b, horizon, variant, start=start)
                assert found.value == pytest.approx(values.min(), abs=1e-12)
                assert values[found.index] == pytest.approx(found.value, abs=1e-12)


def test_rtbss_is_deterministic_and_records_the_searched_tree() -> None:
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(5), "1"))
    b = Belief(21, np.random.default_rng(6).uniform(0, 1, 36))
    for bound in VARIANTS:
        first, second = plan(RTBSS(bound), fp, b, 4), plan(RTBSS(bound), fp, b, 4, tree=True)
        assert (first.action, first.value, first.action_nodes) == (
            second.action,
            second.value,
            second.action_nodes,
        )
        actions = sum(
            1 for _, a in second.tree.nodes(data=True) if a["kind"] == "action" and not a["pruned"]
        )
        assert actions == first.action_nodes


# -- by hand ---------------------------------------------------------------------


def one_cell(prior: F, gamma: F = F(1, 2)) -> Monitoring:
    """One cell, a perfect sensor, a stationary target."""
    return Monitoring.from_graph(
        nx.path_graph(1),
        x0=0,
        prior=[prior],
        sensed=[(F(0), F(1))],
        q_minus=F(0),
        q_plus=F(0),
        gamma=gamma,
    )


def test_one_cell_by_hand() -> None:
    """P(Y = 1) = 1/2: R = ln 2 once, then nothing is left to learn.

    t = 1: B(lambda) = lambda + max(ln 2 - lambda, 0) = ln 2 for lambda <= ln 2, so U_1 = ln 2.
    t = 2: B(0) = W_2(0) = ln 2 (the second sensing earns 0), and for lambda > 0 the
    second sensing is dropped, B = (1 + gamma) lambda + ln 2 - lambda > ln 2: U_2 = ln 2
    at j = 0.  Both equal V*.
    """
    fp = FactoredProblem.from_monitoring(one_cell(F(1, 2)))
    for horizon in (1, 2):
        for variant in ("plain", "k"):
            found = whittle_bound(fp, fp.initial_belief(), horizon, variant)
            assert found.value == pytest.approx(math.log(2), abs=1e-15)
    assert whittle_bound(fp, fp.initial_belief(), 2).index == 0
    point = whittle_point(fp, fp.initial_belief(), 2, 0)
    assert (point.value, point.slope) == (pytest.approx(math.log(2), abs=1e-15), 0.0)
    assert LAMBDAS[1] == 3 / 4096


def test_two_cells_one_step_by_hand() -> None:
    """t = 1: B(lambda) = lambda + sum_c max(R_c - lambda, 0) is flat at R_1 on [R_2, R_1]:
    here R = (ln 2, 0), so U_1 = ln 2 = V*_1."""
    spec = Monitoring.from_graph(
        nx.path_graph(2),
        x0=0,
        prior=[F(1, 2), F(0)],
        sensed=[(F(0), F(1))] * 2,
        q_minus=F(0),
        q_plus=F(0),
    )
    fp = FactoredProblem.from_monitoring(spec)
    for variant in ("plain", "k"):
        assert whittle_bound(fp, fp.initial_belief(), 1, variant).value == pytest.approx(
            math.log(2), abs=1e-15
        )


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda fp, b: whittle_bound(fp, b, 2, "exact"), "variant: expected one of"),
        (lambda fp, b: whittle_bound(fp, b, 0), "horizon: must be at least 1"),
        (lambda fp, b: whittle_bound(fp, b, 2, start=2000), "start: expected a grid index"),
        (lambda fp, b: whittle_point(fp, b, 2, 1025), "index: 1025 is not in 0..1024"),
        (lambda fp, b: whittle_point(fp, b, 2, 0.5), "index: expected an integer"),
        (lambda fp, b: whittle_bound(fp, Belief(0, [0.5]), 2), "1 marginals, the problem"),
    ],
)
def test_bad_input_is_refused(call, match: str) -> None:
    fp = FactoredProblem.from_file(TWO_CELLS)
    with pytest.raises(ValueError, match=match):
        call(fp, fp.initial_belief())
