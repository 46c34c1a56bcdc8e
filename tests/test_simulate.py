"""The closed loop (fast/simulate/loop.py): beliefs, truth, observations, rewards, seeds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mabsense.fast.experiments.reports.stats import wilson_interval
from mabsense.fast.model.belief import Belief, update
from mabsense.fast.model.information import binary_entropy, mutual_information
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search import planners
from mabsense.fast.search.baselines import Greedy, Random
from mabsense.fast.search.bounds import greedy_action
from mabsense.fast.search.planners import POMCP, RTBSS, Decision, Exhaustive
from mabsense.fast.search.registry import (
    PlannerEntry,
    planner_label,
    register_planner,
    unregister_planner,
)
from mabsense.fast.simulate.loop import STEP_KEYS, Trajectory, simulate, streams
from mabsense.reference.paper import paper_instance
from tests.cases import CASES

#: One of each kind of planner, at small budgets.
PLANNERS = {
    "greedy": Greedy(),
    "random": Random(),
    "exhaustive": Exhaustive(),
    "rtbss": RTBSS(),
    "pomcp": POMCP(simulations=50),
}
SMALL = ("2x2-case1", "2x2-case2", "3x1-own-chains", "triangle-case2")


def problem_of(name: str) -> FactoredProblem:
    return FactoredProblem.from_monitoring(CASES[name])


def grid(case: str, seed: int = 3) -> FactoredProblem:
    return FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(seed), case))


def belief_before(traj: Trajectory, t: int) -> Belief:
    """b_t: the prior at t = 0, else the belief recorded after step t - 1."""
    return Belief(int(traj.x[t]), traj.prior if t == 0 else traj.belief[t - 1])


def hand_filter(problem: FactoredProblem, p: list[float], a: int, z: int) -> list[float]:
    """Eq. (1) per cell, by hand: predict every cell by its chain, then Bayes on cell a."""
    out = []
    for i, pi in enumerate(p):
        p01, p11 = problem.sensed[i] if i == a else problem.rest[i]
        out.append((1 - pi) * p01 + pi * p11)
    like1 = problem.q_plus if z == 0 else 1 - problem.q_plus  # p(z | y'_a = 1), eq. (12)
    like0 = 1 - problem.q_minus if z == 0 else problem.q_minus  # p(z | y'_a = 0)
    s = out[a]
    out[a] = s * like1 / (s * like1 + (1 - s) * like0)
    return out


@pytest.mark.parametrize("name", SMALL)
@pytest.mark.parametrize("kind", list(PLANNERS))
def test_recorded_beliefs_equal_a_hand_replay(name: str, kind: str) -> None:
    problem = problem_of(name)
    traj = simulate(PLANNERS[kind], problem, steps=25, horizon=2, rng=11)
    p = list(problem.prior)
    for t in range(traj.steps):
        p = hand_filter(problem, p, int(traj.action[t]), int(traj.z[t]))
        np.testing.assert_allclose(traj.belief[t], p, rtol=0, atol=1e-12)
        # ... and bit for bit the fast factored update of fast/model/belief.py
        fast = update(problem, belief_before(traj, t), int(traj.action[t]), int(traj.z[t]))
        assert np.array_equal(fast.p, traj.belief[t])
        assert fast.x == traj.action[t]


@pytest.mark.parametrize("kind", list(PLANNERS))
def test_rewards_entropies_and_moves_are_the_recorded_ones(kind: str) -> None:
    problem = grid("2-medium")
    traj = simulate(PLANNERS[kind], problem, steps=12, horizon=2, rng=5)
    assert traj.x[0] == problem.x0
    for t in range(traj.steps):
        b = belief_before(traj, t)
        a = int(traj.action[t])
        assert a in problem.action_set(b.x)
        assert traj.reward[t] == mutual_information(problem, b, a)  # R(b, a) of eq. (2)
        h = sum(binary_entropy(float(v)) for v in traj.belief[t])
        assert traj.entropy[t] == pytest.approx(h, abs=1e-12)
        if t + 1 < traj.steps:
            assert traj.x[t + 1] == a
    weights = problem.gamma ** np.arange(traj.steps)
    assert traj.discounted_reward == pytest.approx(float(weights @ traj.reward), abs=1e-12)
    assert traj.total_reward == pytest.approx(float(traj.reward.sum()), abs=1e-12)
    assert traj.seconds.min() >= 0 and traj.belief_nodes.min() >= 1


def test_greedy_is_pi_g_and_random_stays_in_a_x() -> None:
    problem = grid("1")
    traj = simulate(Greedy(), problem, steps=30, horizon=1, rng=2)
    for t in range(traj.steps):
        assert traj.action[t] == greedy_action(problem, belief_before(traj, t))
    traj = simulate(Random(), problem, steps=400, horizon=1, rng=2)
    stay = sum(int(traj.action[t] == traj.x[t]) for t in range(traj.steps))
    degrees = [len(problem.action_set(int(x))) for x in traj.x]
    # P(stay) = 1 / |A(x)| per step: the count of stays against its expectation
    expected = sum(1 / d for d in degrees)
    assert abs(stay - expected) < 4 * np.sqrt(sum((1 / d) * (1 - 1 / d) for d in degrees))


def test_case1_unsensed_cells_never_change() -> None:
    problem = grid("1")
    assert problem.stationary
    traj = simulate(Random(), problem, steps=300, horizon=1, rng=8)
    before = traj.initial_truth
    sensed_moves = 0
    for t in range(traj.steps):
        after = traj.truth[t]
        others = np.arange(problem.cells) != traj.action[t]
        assert np.array_equal(before[others], after[others])
        sensed_moves += int(before[traj.action[t]] != after[traj.action[t]])
        before = after
    assert sensed_moves > 0  # the sensed cell does move by w_a (p01 ~ U[0, 0.2])


def test_observations_agree_with_the_truth_at_rate_1_minus_q() -> None:
    """Eq. (12) with q_minus = 0.1 and q_plus = 0.2, 20000 steps: the fraction of
    readings equal to the sensed cell's new truth is inside the 99.9% Wilson interval
    of its count around the observed rate, for y' = 0 (1 - q_minus) and y' = 1 (1 - q_plus)."""
    base = problem_of("2x2-case2")
    problem = dataclasses.replace(base, q_minus=0.1, q_plus=0.2)
    traj = simulate(Random(), problem, steps=20_000, horizon=1, rng=4)
    sensed = traj.truth[np.arange(traj.steps), traj.action]
    for value, q in ((0, problem.q_minus), (1, problem.q_plus)):
        mask = sensed == value
        n = int(mask.sum())
        agree = int((traj.z[mask] == value).sum())
        assert n > 2000
        lo, hi = wilson_interval(agree, n, z=3.2905)  # 99.9%
        assert lo <= 1 - q <= hi, (value, agree, n)


def test_same_seed_same_trajectory_and_common_random_numbers() -> None:
    problem = grid("2-medium")
    a = simulate(POMCP(simulations=30), problem, steps=15, horizon=3, rng=9)
    b = simulate(POMCP(simulations=30), problem, steps=15, horizon=3, rng=np.random.default_rng(9))
    for field in ("x", "action", "z", "reward", "belief", "entropy", "truth", "initial_truth"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    c = simulate(POMCP(simulations=30), problem, steps=15, horizon=3, rng=10)
    assert not np.array_equal(a.truth, c.truth) or not np.array_equal(a.z, c.z)
    # another planner with the same seed faces the same truth: in Case 2 (r_i = w_i)
    # the whole truth trajectory, and the same sensor errors
    g = simulate(Greedy(), problem, steps=15, horizon=1, rng=9)
    assert np.array_equal(g.initial_truth, a.initial_truth)
    assert np.array_equal(g.truth, a.truth)
    wrong = lambda t: t.z != t.truth[np.arange(t.steps), t.action]  # noqa: E731
    assert np.array_equal(wrong(g), wrong(a))


def test_streams_are_independent_and_reproducible() -> None:
    one = [g.random(4) for g in streams(3)]
    two = [g.random(4) for g in streams(np.random.default_rng(3))]
    assert all(np.array_equal(x, y) for x, y in zip(one, two, strict=True))
    assert not np.array_equal(one[0], one[1]) and not np.array_equal(one[1], one[2])


def test_steps_are_json_objects() -> None:
    traj = simulate(Greedy(), problem_of("2x1-case1"), steps=3, horizon=1, rng=0)
    steps = list(traj)
    assert [tuple(s) for s in steps] == [STEP_KEYS] * 3
    assert steps[1]["step"] == 1 and steps[1]["belief"] == list(traj.belief[1])
    assert set(steps[0]["truth"]) <= {0, 1}


def test_bad_arguments_name_the_field() -> None:
    problem = problem_of("2x1-case1")
    for kwargs, field in (
        ({"steps": 0, "horizon": 1, "rng": 0}, "steps"),
        ({"steps": True, "horizon": 1, "rng": 0}, "steps"),
        ({"steps": 2, "horizon": 0, "rng": 0}, "horizon"),
        ({"steps": 2, "horizon": 1, "rng": -1}, "rng"),
        ({"steps": 2, "horizon": 1, "rng": "x"}, "rng"),
    ):
        with pytest.raises(ValueError, match=field):
            simulate(Greedy(), problem, **kwargs)
    with pytest.raises(ValueError, match="settings"):
        simulate(object(), problem, steps=2, horizon=1, rng=0)
    with pytest.raises(ValueError, match="problem"):
        simulate(Greedy(), CASES["2x1-case1"], steps=2, horizon=1, rng=0)


@dataclasses.dataclass(frozen=True)
class Stubborn:
    """A plug-in planner for ``plan``: always the last action of A(x), or a bad one."""

    bad: bool = False

    def search(
        self, problem: FactoredProblem, belief: Belief, horizon: int, *, rng: object, tree: bool
    ) -> Decision:
        action = problem.cells if self.bad else problem.action_set(belief.x)[-1]
        return Decision(action, 0.0, {}, 1, 1, 0.0)


def test_any_registered_planner_plugs_in() -> None:
    """A planner registered with the registry (fast/search/registry.py) needs no change here."""
    problem = problem_of("3x1-case1-middle")
    with pytest.raises(ValueError, match="settings"):
        simulate(Stubborn(), problem, steps=2, horizon=1, rng=0)
    register_planner(PlannerEntry("stubborn", Stubborn, "the last action of A(x)"))
    try:
        traj = simulate(Stubborn(), problem, steps=4, horizon=2, rng=0)
        assert traj.planner == "stubborn-False"
        assert list(traj.action) == [2, 2, 2, 2]
        with pytest.raises(ValueError, match="not in A"):
            simulate(Stubborn(bad=True), problem, steps=2, horizon=1, rng=0)
    finally:
        unregister_planner("stubborn")


def test_planner_labels() -> None:
    assert planner_label(RTBSS()) == "rtbss-whittle-k"
    assert planner_label(RTBSS("pk", "none")) == "rtbss-pk-lower=none"
    assert planner_label(POMCP(1000)) == "pomcp-1000"
    assert planner_label(POMCP(100, rollout="greedy")) == "pomcp-100-rollout=greedy"
    assert planner_label(Exhaustive()) == "exhaustive"
    assert planner_label(Greedy()) == "greedy"


def test_the_truth_moves_by_w_for_the_sensed_cell_and_r_for_the_others() -> None:
    """Eq. (11): frequencies of 0 -> 1 and 1 -> 1 moves over 20000 steps, sensed cells
    against w = (0.3, 0.9) and the others against r = (0.1, 0.6), inside 99.9% Wilson
    intervals; and y_0 ~ the prior."""
    problem = FactoredProblem(
        prior=[0.2, 0.5, 0.9],
        sensed=[[0.3, 0.9]] * 3,
        rest=[[0.1, 0.6]] * 3,
        q_minus=0.05,
        q_plus=0.05,
        gamma=0.95,
        actions=[[0, 1, -1], [0, 1, 2], [1, 2, -1]],
        x0=1,
    )
    traj = simulate(Random(), problem, steps=20_000, horizon=1, rng=6)
    before = np.vstack([traj.initial_truth, traj.truth[:-1]])
    sensed = np.zeros_like(before, dtype=bool)
    sensed[np.arange(traj.steps), traj.action] = True
    for mask, (p01, p11) in ((sensed, (0.3, 0.9)), (~sensed, (0.1, 0.6))):
        for start, p in ((0, p01), (1, p11)):
            cells = mask & (before == start)
            n, ones = int(cells.sum()), int(traj.truth[cells].sum())
            lo, hi = wilson_interval(ones, n, z=3.2905)
            assert n > 1000 and lo <= p <= hi, (start, p, ones, n)
    initial = np.array(
        [simulate(Random(), problem, steps=1, horizon=1, rng=s).initial_truth for s in range(3000)]
    )
    for i, p in enumerate(problem.prior):
        lo, hi = wilson_interval(int(initial[:, i].sum()), 3000, z=3.2905)
        assert lo <= p <= hi


@pytest.mark.parametrize("settings", [Exhaustive(), RTBSS(), Greedy()], ids=planner_label)
def test_each_step_is_the_planners_decision_at_the_recorded_belief(settings: object) -> None:
    """Receding horizon: step t's action is plan(settings, b_t, T) with the full T."""
    problem = problem_of("3x2-case1")
    traj = simulate(settings, problem, steps=10, horizon=3, rng=1)
    for t in range(traj.steps):
        b = belief_before(traj, t)
        if isinstance(settings, Greedy):
            assert traj.action[t] == greedy_action(problem, b)
        else:
            assert traj.action[t] == planners.plan(settings, problem, b, 3).action
