"""The occupancy bound of fast/search/occupancy.py against V* and the HiGHS LP (issue 12).

* ``test_one_cell_by_hand``: one cell, T = 1 and 2: D = V* = the hand-computed value.
* ``test_dual_bounds_the_lp_and_v_star``: on the named cases (tests/cases.py) and random
  beliefs, T = 1..4: V* <= LP (tests/occupancy_lp.py, HiGHS) <= D, and D within
  CONVERGED of the LP (the solver's default budget).
* ``test_any_multipliers_give_a_bound``: D(mu) >= V* for random multipliers of any
  scale, and for the solver stopped after 0, 3 or 20 evaluations (hypothesis, Case 1,
  Case 2 and own rest chains).
* ``test_lambda_start_is_below_the_whittle_bound``: D(mu_lambda) <= B_k(lambda) on the
  grid of fast/search/whittle.py.
* ``test_converged_dual_equals_the_lp``: on the paper's 6 x 6 Case 1 instances, where
  the LP equals V*, the dual reaches the LP within 1e-9 (relative).
* ``test_rtbss_occupancy_is_optimal``, ``test_counterexamples``, ``test_paper_instances``:
  RTBSS with the bound returns V* and an exactly optimal action.
* ``test_search_bounds_hold_at_every_node``: every U(b, a) RTBSS records is >= Q*(b, a),
  also below layers solved inside the search (a horizon that makes them).
* ``test_plan_json_prints_rtbss_stats``, ``test_bad_input``.
"""

from __future__ import annotations

import json
import math
from fractions import Fraction as F
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.cli import main
from mabsense.fast.model.belief import Belief, update
from mabsense.fast.model.information import binary_entropy, sensing_information
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.occupancy import (
    dual_shape,
    dual_value,
    lambda_value,
    occupancy_bound,
)
from mabsense.fast.search.planners import RTBSS, Exhaustive, plan
from mabsense.fast.search.whittle import LAMBDAS, whittle_point
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.paper import CONFIG_ID, paper_instance
from mabsense.reference.problem_file import load_with_notes
from mabsense.reference.value_iteration import solve
from mabsense.testing.strategies import monitoring_problems
from tests.cases import CASES
from tests.occupancy_lp import occupancy_lp

ROOT = Path(__file__).parent.parent
COUNTEREXAMPLES = sorted((ROOT / "proofs_check" / "counterexamples").glob("*.json"))
#: Rounding: the float passes move D by about 1e-15 relative (module proof note (iv)).
ROUND = 1e-12
#: The solver's default budget reaches the LP within this (relative) on the named
#: cases at T <= 4 (measured worst 1.2e-6, 3x1-case1-middle at T = 4; entropy smoothing
#: converges slowly where the LP optimum is fractional, as on these small grids).
CONVERGED = 1e-5

small_problems = st.one_of(
    *(monitoring_problems(cells=(2, 4), unsensed=u) for u in ("stationary", "same", "chains"))
)


def v_star(fp: FactoredProblem, belief: Belief, horizon: int) -> float:
    return plan(Exhaustive(), fp, belief, horizon).value


def beliefs(fp: FactoredProblem, n: int, seed: int) -> list[Belief]:
    rng = np.random.default_rng(seed)
    out = [fp.initial_belief()]
    out += [Belief(int(rng.integers(fp.cells)), rng.uniform(0, 1, fp.cells)) for _ in range(n)]
    return out


def test_one_cell_by_hand() -> None:
    """One cell, stationary, p = 1/2: T = 1 senses once, T = 2 twice (A(x) = {x})."""
    spec = Monitoring.from_graph(
        grid_graph(1, 1), x0=0, prior=[F(1, 2)], sensed=[(F(1, 10), F(9, 10))]
    )
    fp = FactoredProblem.from_monitoring(spec)
    q, gamma = fp.q_minus, fp.gamma
    h = binary_entropy(q)
    s = 0.5 * 0.1 + 0.5 * 0.9  # w(p) = 1/2
    r = sensing_information(s, q, q, h, h)
    e1 = s * (1 - q) + (1 - s) * q
    two = r
    for eta, like in ((1 - e1, q), (e1, 1 - q)):
        post = s * like / eta
        two += gamma * eta * sensing_information(0.1 + 0.8 * post, q, q, h, h)
    b = fp.initial_belief()
    assert occupancy_bound(fp, b, 1).value == pytest.approx(r, abs=1e-14)
    assert occupancy_bound(fp, b, 2).value == pytest.approx(two, abs=1e-14)
    assert v_star(fp, b, 2) == pytest.approx(two, abs=1e-14)


@pytest.mark.parametrize("name", list(CASES))
def test_dual_bounds_the_lp_and_v_star(name: str) -> None:
    fp = FactoredProblem.from_monitoring(CASES[name])
    for horizon in (1, 2, 3, 4):
        for b in beliefs(fp, 1, seed=len(name) + horizon):
            v = v_star(fp, b, horizon)
            lp = occupancy_lp(fp, b, horizon)
            d = occupancy_bound(fp, b, horizon).value
            assert lp >= v - 1e-9
            assert d >= lp - 1e-9 * max(1.0, lp)  # a dual value (HiGHS: 1e-9)
            assert d <= lp * (1 + CONVERGED)


@settings(max_examples=20, deadline=None)
@given(small_problems, st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_any_multipliers_give_a_bound(spec: Monitoring, horizon: int, seed: int) -> None:
    fp = FactoredProblem.from_monitoring(spec)
    b = fp.initial_belief()
    v = v_star(fp, b, horizon)
    copies, keys, _, _ = dual_shape(fp, b, horizon)
    rng = np.random.default_rng(seed)
    for scale in (1e-3, 0.1, 10.0):
        mu = rng.normal(0.0, scale, copies * keys)
        assert dual_value(fp, b, horizon, mu) >= v - ROUND
    for budget in (0, 3, 20):
        found = occupancy_bound(fp, b, horizon, budget)
        assert found.value >= v - ROUND
        assert found.value <= found.start + ROUND  # the solver keeps the smallest D met
        assert found.evaluations <= budget


@settings(max_examples=15, deadline=None)
@given(small_problems, st.integers(1, 4), st.sampled_from([0, 100, 300, 600, 1024]))
def test_lambda_start_is_below_the_whittle_bound(spec: Monitoring, horizon: int, j: int) -> None:
    fp = FactoredProblem.from_monitoring(spec)
    b = fp.initial_belief()
    whittle = whittle_point(fp, b, horizon, j, "k").value
    assert lambda_value(fp, b, horizon, float(LAMBDAS[j])) <= whittle + ROUND


@pytest.mark.parametrize(("horizon", "instance"), [(3, 0), (3, 7), (4, 1)])
def test_converged_dual_equals_the_lp(horizon: int, instance: int) -> None:
    spec = paper_instance(np.random.default_rng([2015, CONFIG_ID["1"], instance]), "1")
    fp = FactoredProblem.from_monitoring(spec)
    b = fp.initial_belief()
    lp = occupancy_lp(fp, b, horizon)
    assert lp == pytest.approx(v_star(fp, b, horizon), rel=1e-9)
    assert occupancy_bound(fp, b, horizon).value == pytest.approx(lp, rel=1e-9)


def check_optimal(fp: FactoredProblem, b: Belief, horizon: int) -> dict:
    exact = plan(Exhaustive(), fp, b, horizon)
    d = plan(RTBSS("occupancy"), fp, b, horizon)
    assert d.value == pytest.approx(exact.value, abs=1e-9)
    assert exact.q_values[d.action] >= exact.value - 1e-9
    assert d.stats["root_bound"] >= exact.value - ROUND
    return d.stats


@pytest.mark.parametrize("name", list(CASES))
def test_rtbss_occupancy_is_optimal(name: str) -> None:
    fp = FactoredProblem.from_monitoring(CASES[name])
    for horizon in (1, 2, 3, 4):
        for b in beliefs(fp, 2, seed=horizon):
            check_optimal(fp, b, horizon)


@pytest.mark.parametrize("path", COUNTEREXAMPLES, ids=lambda p: p.stem)
def test_counterexamples(path: Path) -> None:
    """The stored instances where V_u^{pi_G} or V_k^{pi_G} < V* (proofs_check)."""
    spec, notes = load_with_notes(path)
    horizon = notes.get("horizon", 2)
    fp = FactoredProblem.from_monitoring(spec)
    exact = float(solve(spec.to_momdp(), None, horizon).value)
    assert occupancy_bound(fp, fp.initial_belief(), horizon).value >= exact - ROUND
    check_optimal(fp, fp.initial_belief(), horizon)


@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_paper_instances(case: str) -> None:
    """The paper's 6 x 6 grid at T = 3 (the --full run's instances 0..2)."""
    for i in range(3):
        spec = paper_instance(np.random.default_rng([2015, CONFIG_ID[case], i]), case)
        fp = FactoredProblem.from_monitoring(spec)
        stats = check_optimal(fp, fp.initial_belief(), 3)
        assert stats["occupancy"]["root_dual"] >= stats["root_bound"] - ROUND


def beliefs_of(g: nx.DiGraph, fp: FactoredProblem, root: Belief) -> dict[int, Belief]:
    """The belief of every belief node of a recorded tree, by the updates on its path."""
    out = {0: root}
    for parent, child in nx.bfs_edges(g, 0):
        if g.nodes[child]["kind"] == "belief":
            attrs = g.nodes[child]
            grand = next(iter(g.predecessors(parent)))
            out[child] = update(fp, out[grand], attrs["action"], attrs["observation"])
    return out


@pytest.mark.parametrize(("name", "horizon"), [("2x2-case1", 7), ("2x2-case2", 7)])
def test_search_bounds_hold_at_every_node(name: str, horizon: int) -> None:
    fp = FactoredProblem.from_monitoring(CASES[name])
    layers = 0
    for b in beliefs(fp, 2, seed=11):
        d = plan(RTBSS("occupancy"), fp, b, horizon, tree=True)
        layers += d.stats["occupancy"]["layers"]
        g = d.tree
        at = beliefs_of(g, fp, b)
        for node, attrs in g.nodes(data=True):
            if attrs["kind"] != "action" or "upper" not in attrs:
                continue
            parent = next(iter(g.predecessors(node)))
            h = horizon - attrs["depth"]
            q = plan(Exhaustive(), fp, at[parent], h).q_values[attrs["action"]]
            assert attrs["upper"] >= q - ROUND
    assert layers > 0  # the horizon makes the search solve layers below the root


def test_plan_json_prints_rtbss_stats(capsys: pytest.CaptureFixture) -> None:
    problem = ROOT / "tests" / "problems" / "two_cells_case1.json"
    assert (
        main(
            [
                "plan",
                str(problem),
                "-T",
                "3",
                "--planner",
                "rtbss",
                "--bound",
                "occupancy",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    stats = out["stats"]
    assert stats["root_bound"] >= out["value"] - ROUND
    assert set(stats["pruned_actions"]) <= {int(a) for a in out["q_values"]} | set(
        int(a) for a in stats["upper_bounds"]
    )
    assert stats["occupancy"]["root_dual"] >= stats["root_bound"] - ROUND
    assert math.isfinite(stats["lower_bound"])


def test_bad_input() -> None:
    fp = FactoredProblem.from_monitoring(CASES["2x1-case1"])
    b = fp.initial_belief()
    with pytest.raises(ValueError, match="budget"):
        occupancy_bound(fp, b, 2, -1)
    with pytest.raises(ValueError, match="multipliers"):
        dual_value(fp, b, 2, np.zeros(3))
    with pytest.raises(ValueError, match="multipliers"):
        copies, keys, _, _ = dual_shape(fp, b, 2)
        dual_value(fp, b, 2, np.full(copies * keys, np.nan))
    with pytest.raises(ValueError, match="horizon"):
        occupancy_bound(fp, b, 0)
    with pytest.raises(ValueError, match="lam"):
        lambda_value(fp, b, 2, float("nan"))
