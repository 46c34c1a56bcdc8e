"""mabsense.pomdp (issue 22): the belief MDP as pomdp-py models, under POUCT and POMCP.

Checked: the models (transition probabilities, the reading, the rewards, the valid
actions, the absorbing end of the horizon); pomdp-py's POUCT with a large budget picks an
exactly optimal action (the exact factored reference) on most of a fixed set of beliefs;
POMCP builds the same tree as POUCT on these models; one seed, one decision; pomdp-py's
usual agent/environment loop; the comparison command; the tutorial's code.
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pomdp_py
import pytest

import mabsense
from mabsense.fast.model.problem import FactoredProblem
from mabsense.pomdp import (
    BeliefState,
    Reading,
    Sense,
    make_agent,
    make_environment,
    replan,
    update_agent,
)
from mabsense.pomdp.compare import decide, main
from mabsense.reference.exact import as_fraction
from mabsense.reference.factored import solve as exact_solve
from mabsense.reference.paper import paper_instance
from tests.cases import CASES

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorials" / "pomdp_py.md"

#: The agreement check: a 2 x 2 Case 1 instance of Section VI, T = 3, POUCT with this
#: budget at BELIEFS fixed beliefs.  Measured (pomdp-py 1.3.5.1): 19 of 20 in the exact
#: optimal set, the miss losing 2.5e-5 nats; asserted with a margin (16, and 0.01 nats).
HORIZON, BUDGET, BELIEFS, AT_LEAST = 3, 10_000, 20, 16


def _small() -> mabsense.Monitoring:
    return paper_instance(np.random.default_rng(0), "1", width=2, height=2)


def _fixed_beliefs(spec: mabsense.Monitoring, n: int) -> list[mabsense.Monitoring]:
    """The instance at n beliefs (x uniform, P(Y_i = 1) ~ U[0, 1]), each as its own b_0."""
    rng = np.random.default_rng(2015)
    out = []
    for _ in range(n):
        x = int(rng.integers(spec.cells))
        prior = tuple(as_fraction(float(v)) for v in rng.uniform(0.0, 1.0, spec.cells))
        out.append(dataclasses.replace(spec, x0=x, prior=prior))
    return out


def test_pouct_with_a_large_budget_picks_an_exactly_optimal_action() -> None:
    hits, losses = 0, []
    for i, spec in enumerate(_fixed_beliefs(_small(), BELIEFS)):
        exact = exact_solve(spec, None, HORIZON)
        problem = FactoredProblem.from_monitoring(spec)
        d = decide(problem, problem.initial_belief(), HORIZON, BUDGET, np.random.default_rng(i))
        # the first simulation only creates the root and rolls out from it
        assert d.simulations == BUDGET and sum(d.visits.values()) == BUDGET - 1
        hits += d.action in exact.optimal_actions
        losses.append(float(exact.value) - float(exact.q_values[d.action]))
    assert hits >= AT_LEAST, (hits, losses)
    assert max(losses) < 0.01


def test_pomcp_builds_the_same_tree_as_pouct_and_one_seed_gives_one_decision() -> None:
    problem = FactoredProblem.from_monitoring(CASES["3x2-case1"])
    b = problem.initial_belief()
    first = decide(problem, b, 3, 500, np.random.default_rng(9))
    again = decide(problem, b, 3, 500, np.random.default_rng(9))
    pomcp = decide(problem, b, 3, 500, np.random.default_rng(9), planner="pomcp")
    for d in (again, pomcp):
        assert (d.action, d.q_values, d.visits) == (first.action, first.q_values, first.visits)
    other = decide(problem, b, 3, 500, np.random.default_rng(10))
    assert other.visits != first.visits


def test_decide_refuses_bad_settings() -> None:
    problem = FactoredProblem.from_monitoring(CASES["2x1-case1"])
    b = problem.initial_belief()
    with pytest.raises(ValueError, match=r"^planner:"):
        decide(problem, b, 2, 10, np.random.default_rng(0), planner="despot")
    with pytest.raises(ValueError, match=r"^simulations:"):
        decide(problem, b, 2, 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"^horizon:"):
        make_agent(problem, 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"^rollout:"):
        make_agent(problem, 2, np.random.default_rng(0), rollout="smart")
    with pytest.raises(ValueError, match=r"^reward:"):
        make_agent(problem, 2, np.random.default_rng(0), reward="gain")
    with pytest.raises(ValueError, match=r"^problem:"):
        make_agent(CASES["2x1-case1"], 2, np.random.default_rng(0))


# -- the models ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["2x2-case1", "2x2-case2", "triangle-case2"])
def test_the_models_are_the_belief_mdp(name: str) -> None:
    problem = FactoredProblem.from_monitoring(CASES[name])
    agent = make_agent(problem, 2, np.random.default_rng(0))
    entropy_reward = make_agent(problem, 2, np.random.default_rng(0), reward="entropy")
    (root,) = agent.belief.particles
    b = root.belief
    assert [a.cell for a in agent.valid_actions(state=root)] == list(problem.action_set(b.x))
    for action in agent.valid_actions(state=root):
        children = mabsense.successors(problem, b, action.cell)
        mean = 0.0
        for z, eta, child in children:
            s = BeliefState(child, z, 1)
            assert agent.transition_model.probability(s, root, action) == pytest.approx(eta)
            assert agent.observation_model.sample(s, action) == Reading(z)
            assert agent.observation_model.probability(Reading(1 - z), s, action) == 0.0
            reward = agent.reward_model.sample(root, action, s)
            assert reward == mabsense.mutual_information(problem, b, action.cell)
            mean += eta * entropy_reward.reward_model.sample(root, action, s)
        assert mean == pytest.approx(reward, abs=1e-12)  # E_z[realised] = R(b, a)
        drawn = agent.transition_model.sample(root, action)
        assert drawn.steps_left == 1 and drawn.z in {z for z, _, _ in children}


def test_the_horizon_is_absorbing_and_actions_outside_a_of_x_are_refused() -> None:
    problem = FactoredProblem.from_monitoring(CASES["3x1-case1-middle"])
    agent = make_agent(problem, 1, np.random.default_rng(0))
    (root,) = agent.belief.particles
    after = agent.transition_model.sample(root, Sense(0))
    assert after.steps_left == 0
    assert agent.transition_model.sample(after, Sense(1)) is after
    assert agent.reward_model.sample(after, Sense(1), after) == 0.0
    for state in (after, BeliefState(after.belief, None, 1)):  # x = 0, h = 0 and h = 1
        with pytest.raises(ValueError, match=r"action 2 is not in A\(x\) = \(0, 1\) for x = 0"):
            agent.transition_model.sample(state, Sense(2))
        with pytest.raises(ValueError, match=r"action 2 is not in A\(x\)"):
            agent.reward_model.sample(state, Sense(2), state)
    with pytest.raises(ValueError, match="expected a Sense"):
        agent.transition_model.sample(root, 1)


def test_rollouts_draw_from_a_of_x_and_the_greedy_rollout_is_pi_g() -> None:
    problem = FactoredProblem.from_monitoring(CASES["3x2-case1"])
    agent = make_agent(problem, 2, np.random.default_rng(0))
    greedy = make_agent(problem, 2, np.random.default_rng(0), rollout="greedy")
    (root,) = agent.belief.particles
    drawn = {agent.policy_model.rollout(root, ()).cell for _ in range(200)}
    assert drawn == set(problem.action_set(root.belief.x))
    rewards = {a: mabsense.mutual_information(problem, root.belief, a) for a in drawn}
    assert greedy.policy_model.rollout(root, ()).cell == max(rewards, key=rewards.get)


# -- pomdp-py's loop -----------------------------------------------------------------------


def _same_belief(a: BeliefState, b: BeliefState) -> bool:
    return (a.belief.x, a.z) == (b.belief.x, b.z) and np.array_equal(a.belief.p, b.belief.p)


@pytest.mark.parametrize("kind", ["pouct", "pomcp"])
def test_pomdp_pys_loop_plays_the_t_step_mission(kind: str) -> None:
    problem = FactoredProblem.from_monitoring(CASES["2x2-case2"])
    horizon, rng = 3, np.random.default_rng(5)
    agent = make_agent(problem, horizon, rng)
    env = make_environment(problem, rng)
    planner = (pomdp_py.POUCT if kind == "pouct" else pomdp_py.POMCP)(
        max_depth=horizon,
        num_sims=2000,
        discount_factor=problem.gamma,
        exploration_const=1.0,
        rollout_policy=agent.policy_model,
    )
    belief = problem.initial_belief()
    for step in range(horizon):
        action = planner.plan(agent)
        assert action.cell in problem.action_set(belief.x)
        reward = env.state_transition(action, execute=True)
        # pomdp-py passes rewards through a C float (float32)
        assert reward == pytest.approx(
            mabsense.mutual_information(problem, belief, action.cell), rel=1e-7
        )
        observation = env.provide_observation(agent.observation_model, action)
        belief = mabsense.update(problem, belief, action.cell, observation.z)
        if kind == "pouct":  # POUCT leaves the belief to the caller
            update_agent(agent, action, observation)
        else:  # POMCP's own update sets it from its particles
            agent.update_history(action, observation)
        planner.update(agent, action, observation)
        (state,) = set(agent.belief.particles)
        assert state == BeliefState(belief, observation.z, horizon - step - 1)
        assert _same_belief(state, env.state)  # the environment's b is the agent's b
    assert len(agent.history) == horizon


def test_replan_keeps_the_horizon_and_drops_the_tree() -> None:
    problem = FactoredProblem.from_monitoring(CASES["2x2-case1"])
    rng = np.random.default_rng(1)
    agent = make_agent(problem, 2, rng)
    env = make_environment(problem, rng)
    planner = pomdp_py.POUCT(
        max_depth=2, num_sims=200, discount_factor=problem.gamma, rollout_policy=agent.policy_model
    )
    for _ in range(4):  # longer than the horizon: receding
        action = planner.plan(agent)
        env.state_transition(action, execute=True)
        observation = env.provide_observation(agent.observation_model, action)
        replan(agent, action, observation, 2)
        (state,) = agent.belief.particles
        assert state.steps_left == 2 and agent.tree is None and _same_belief(state, env.state)


# -- the comparison, the optional import, the tutorial ---------------------------------------


def test_the_comparison_prints_one_row_per_planner(capsys: pytest.CaptureFixture) -> None:
    assert main(["--horizon", "2", "--sims", "50", "--beliefs", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line.split()[0:3] for line in lines[2:5]]
    assert rows == [
        ["mabsense", "POMCP", "50"],
        ["pomdp-py", "POUCT", "50"],
        ["pomdp-py", "POMCP", "50"],
    ]
    assert "sims/s median" in lines[0] and lines[-1].startswith("total ")


@pytest.mark.parametrize("argv", [["--sims", "0"], ["--exploration", "nan"], ["--case", "3"]])
def test_the_comparison_refuses_bad_options_in_one_line(
    argv: list[str], capsys: pytest.CaptureFixture
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("python -m mabsense.pomdp.compare: ") and err.count("\n") == 1


def test_importing_without_pomdp_py_names_the_extra() -> None:
    code = (
        "import sys\n"
        "sys.modules['pomdp_py'] = None\n"
        "try:\n"
        "    import mabsense.pomdp\n"
        "except ImportError as error:\n"
        "    print(error)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "mabsense.pomdp needs pomdp-py: pip install 'mabsense[pomdp]'"


def test_the_tutorials_code_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every python block of docs/tutorials/pomdp_py.md, in order, from the root."""
    monkeypatch.chdir(ROOT)
    namespace: dict[str, object] = {"__name__": "tutorial"}
    text = TUTORIAL.read_text()
    assert "python -m mabsense.pomdp.compare" in text
    for block in re.findall(r"```python\n(.*?)```", text, flags=re.S):
        exec(compile(block, str(TUTORIAL), "exec"), namespace)
