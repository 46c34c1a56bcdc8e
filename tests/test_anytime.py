"""The anytime planner (fast/search/anytime.py): exact at gap 0, certified at every stop.

* ``test_gap_zero_equals_exhaustive_search``: on every named small case and T = 1..4,
  and on the 6 x 6 grid at T <= 4, with either default policy, the value is V* of
  exhaustive search and the action is optimal (Q* within 1e-9 of V*).
* ``test_gap_zero_equals_the_exact_reference``: the same against the exact oracle,
  including the stored instances where the paper's greedy bounds fail.
* ``test_every_stop_brackets_v_star``: stopped early by ``max_nodes``, ``gap`` or
  ``time_limit``, L <= V* <= U and the returned action is worth at least L; along the
  trace L never decreases and U never increases.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.fast.experiments.bench.common import random_beliefs
from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.anytime import plot_trace
from mabsense.fast.search.planners import Anytime, Decision, Exhaustive, plan
from mabsense.reference.domains import Monitoring
from mabsense.reference.paper import paper_instance
from mabsense.reference.problem_file import load, load_with_notes
from mabsense.reference.value_iteration import solve
from mabsense.testing.strategies import monitoring_problems
from tests.cases import CASES, case_ids

TOL = 1e-9
ROOT = Path(__file__).parent.parent
COUNTEREXAMPLES = sorted((ROOT / "proofs_check" / "counterexamples").glob("*.json"))[:8]
TWO_CELLS = ROOT / "tests" / "problems" / "two_cells_case1.json"


def grid(case: str, seed: int = 3) -> FactoredProblem:
    """A 6 x 6 instance of Section VI."""
    return FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(seed), case))


def check_exact(decision: Decision, optimum: Decision) -> None:
    """Gap 0: value V*, an optimal action, L = value <= U within the tie tolerance."""
    assert decision.value == pytest.approx(optimum.value, abs=TOL)
    assert optimum.q_values[decision.action] >= optimum.value - TOL
    stats = decision.stats
    assert stats["lower"] == decision.value
    assert stats["upper"] - stats["lower"] <= TOL
    assert stats["stopped"] in ("closed", "gap")


@pytest.mark.parametrize("name", case_ids())
@pytest.mark.parametrize("policy", ["greedy", "index"])
def test_gap_zero_equals_exhaustive_search(name: str, policy: str) -> None:
    problem = FactoredProblem.from_monitoring(CASES[name])
    for horizon in range(1, 5):
        optimum = plan(Exhaustive(), problem, None, horizon)
        check_exact(plan(Anytime(policy=policy), problem, None, horizon), optimum)


@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_gap_zero_on_the_grid(case: str) -> None:
    problem = grid(case)
    for b in random_beliefs(problem, 6, np.random.default_rng(5)):
        for horizon in (3, 4):
            optimum = plan(Exhaustive(), problem, b, horizon)
            d = plan(Anytime(), problem, b, horizon)
            check_exact(d, optimum)
            assert d.action_nodes <= optimum.action_nodes


def check_against_the_reference(spec: Monitoring, horizon: int) -> None:
    exact = solve(spec.to_momdp(), None, horizon)
    problem = FactoredProblem.from_monitoring(spec)
    for policy in ("greedy", "index"):
        d = plan(Anytime(policy=policy, bound="whittle"), problem, None, horizon)
        assert d.value == pytest.approx(float(exact.value), abs=TOL)
        assert d.action in exact.optimal_actions
        d = plan(Anytime(policy=policy), problem, None, horizon)
        assert d.value == pytest.approx(float(exact.value), abs=TOL)
        assert d.action in exact.optimal_actions


@settings(max_examples=15, deadline=None)
@given(
    st.one_of(
        *(monitoring_problems(cells=(2, 3), unsensed=u) for u in ("stationary", "same", "chains"))
    ),
    st.integers(1, 3),
)
def test_gap_zero_equals_the_exact_reference(spec: Monitoring, horizon: int) -> None:
    check_against_the_reference(spec, horizon)


@pytest.mark.parametrize("path", [*COUNTEREXAMPLES, TWO_CELLS], ids=lambda p: p.stem)
def test_counterexamples(path: Path) -> None:
    """Where V_u^{pi_G} or V_k^{pi_G} < V*: the greedy lower bound is not V* there."""
    spec, notes = load_with_notes(path)
    check_against_the_reference(spec, notes.get("horizon", 2))


def exhaustive_q(problem: FactoredProblem, b: Belief, horizon: int) -> Decision:
    return plan(Exhaustive(), problem, b, horizon)


@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_every_stop_brackets_v_star(case: str) -> None:
    problem = grid(case, seed=7)
    horizon = 4
    for b in random_beliefs(problem, 4, np.random.default_rng(2)):
        optimum = exhaustive_q(problem, b, horizon)
        runs = [Anytime(max_nodes=n) for n in (1, 3, 9, 41)]
        runs += [Anytime(gap=g) for g in (0.5, 0.05)]
        runs += [Anytime(relative_gap=0.02)]
        runs += [Anytime(policy="index", max_nodes=15)]
        for settings_ in runs:
            d = plan(settings_, problem, b, horizon)
            lower, upper = d.stats["lower"], d.stats["upper"]
            assert lower <= optimum.value + TOL
            assert upper >= optimum.value - TOL
            assert optimum.q_values[d.action] >= lower - TOL  # the action is worth >= L
            assert d.stats["gap"] == pytest.approx(upper - lower)
            if settings_.max_nodes < 100:
                assert d.belief_nodes <= settings_.max_nodes
            if settings_.gap > 0:
                assert d.stats["gap"] <= settings_.gap or d.stats["stopped"] == "closed"
            if settings_.relative_gap > 0:
                assert d.stats["gap"] <= settings_.relative_gap * upper
                assert d.stats["stopped"] in ("gap", "closed")
            trace = d.stats["trace"]
            assert all(a[1] <= b_[1] for a, b_ in itertools.pairwise(trace))  # L rises
            assert all(a[2] >= b_[2] for a, b_ in itertools.pairwise(trace))  # U falls
            assert trace[-1][1:] == (lower, upper, d.belief_nodes)


def test_stopping_rules() -> None:
    problem = grid("1")
    b = random_beliefs(problem, 1, np.random.default_rng(0))[0]
    assert plan(Anytime(max_nodes=20), problem, b, 6).stats["stopped"] == "max_nodes"
    assert plan(Anytime(gap=10.0), problem, b, 6).stats["stopped"] == "gap"
    assert plan(Anytime(gap=10.0), problem, b, 6).action_nodes == 0
    limited = plan(Anytime(time_limit=1e-4), problem, b, 8)
    assert limited.stats["stopped"] == "time_limit"
    one_step = plan(Anytime(), problem, b, 1)  # V*_1 = max_a R: known at the root
    assert (one_step.stats["stopped"], one_step.action_nodes) == ("gap", 0)


def test_root_only_answer_is_the_policy() -> None:
    """No expansion: the answer is the default policy's action and value."""
    problem = grid("2-medium")
    b = random_beliefs(problem, 1, np.random.default_rng(4))[0]
    d = plan(Anytime(gap=100.0), problem, b, 5)
    assert d.belief_nodes == 1
    assert d.action == d.stats["policy_action"]
    assert d.value == d.stats["policy_value"]


def test_the_same_run_twice_gives_the_same_tree() -> None:
    problem = grid("1", seed=11)
    b = random_beliefs(problem, 1, np.random.default_rng(9))[0]
    first = plan(Anytime(max_nodes=300), problem, b, 6, tree=True)
    again = plan(Anytime(max_nodes=300), problem, b, 6, tree=True)
    assert (first.action, first.value, first.belief_nodes) == (
        again.action,
        again.value,
        again.belief_nodes,
    )
    assert dict(first.tree.nodes(data=True)) == dict(again.tree.nodes(data=True))
    assert list(first.tree.edges) == list(again.tree.edges)


def test_tree_carries_the_bounds() -> None:
    problem = FactoredProblem.from_monitoring(load(TWO_CELLS))
    d = plan(Anytime(), problem, None, 3, tree=True)
    g = d.tree
    beliefs = [n for n, a in g.nodes(data=True) if a["kind"] == "belief"]
    assert len(beliefs) == d.belief_nodes
    assert g.nodes[0]["lower"] == d.stats["lower"]
    assert g.nodes[0]["upper"] == d.stats["upper"]
    expanded = [a for _, a in g.nodes(data=True) if a["kind"] == "action" and a["expanded"]]
    assert len(expanded) == d.action_nodes
    for n, a in g.nodes(data=True):
        if a["kind"] == "belief":
            assert a["lower"] <= a["upper"] + TOL
            for action_node in g.successors(n):
                assert g.nodes[action_node]["upper"] <= a["upper"] + TOL


def test_trace_plot(tmp_path: Path) -> None:
    problem = grid("1")
    b = random_beliefs(problem, 1, np.random.default_rng(1))[0]
    d = plan(Anytime(), problem, b, 5)
    path = tmp_path / "trace.png"
    plot_trace(d.stats["trace"], path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"bound": "pk"}, "bound"),
        ({"bound": "none"}, "bound"),
        ({"bound": "occupancy"}, "bound"),  # retired from fast/ (reference/occupancy.py stays)
        ({"policy": "random"}, "policy"),
        ({"gap": -1.0}, "gap"),
        ({"gap": float("nan")}, "gap"),
        ({"relative_gap": -0.5}, "relative_gap"),
        ({"time_limit": 0}, "time_limit"),
        ({"time_limit": float("inf")}, "time_limit"),
        ({"max_nodes": 0}, "max_nodes"),
        ({"lookahead": 0}, "lookahead"),
    ],
)
def test_bad_settings(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        Anytime(**kwargs)
