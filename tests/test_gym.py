"""mabsense.gym (issue 22): the Gymnasium environment, its oracle and the tutorial.

Checked: Gymnasium's own ``check_env`` and ``SyncVectorEnv``; seeding (one seed, one
episode); the spaces, the action mask and the refusal of actions outside A(x); the
truth and sensor draws; both rewards (the realised entropy reduction averages to the
information R(b, a)); the oracle's Q*, V* and optimal set against the exact reference;
the registered ids against the committed paper instances; the tutorial's code and
output.
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import mabsense
import mabsense.gym
from mabsense.fast.model.problem import FactoredProblem
from mabsense.gym import MonitoringEnv, Oracle, episode_regret, score
from mabsense.interop import cells
from mabsense.reference.exact import as_fraction
from mabsense.reference.factored import solve as exact_solve
from tests.cases import CASES

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "tests" / "problems"
TUTORIAL = ROOT / "docs" / "tutorials" / "gym.md"


def _masked_episode(env: gymnasium.Env, seed: int, steps: int) -> tuple[tuple, ...]:
    """(obs, reward, info) per step of a uniformly random masked policy, seeded."""
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [(obs, 0.0, info)]
    for _ in range(steps):
        action = env.action_space.sample(mask=info["action_mask"])
        obs, reward, _, _, info = env.step(action)
        out.append((obs, reward, info))
    return tuple(out)


def _same(a: object, b: object) -> bool:
    return gymnasium.utils.env_checker.data_equivalence(a, b, exact=True)


# -- Gymnasium's own checks ------------------------------------------------------------


@pytest.mark.parametrize("env_id", sorted(mabsense.gym.PAPER_IDS))
def test_registered_ids_pass_check_env(env_id: str) -> None:
    env = gymnasium.make(env_id, observe_belief=True, render_mode="ansi")
    check_env(env.unwrapped)
    env.close()


def test_check_env_passes_with_the_oracle_and_a_problem_file() -> None:
    env = gymnasium.make(
        "mabsense/Monitoring-v0", problem=PROBLEMS / "two_cells_case1.json", oracle_horizon=2
    )
    check_env(env.unwrapped)


def test_sync_vector_env_steps_autoresets_and_stacks_the_oracle_info() -> None:
    envs = gymnasium.vector.SyncVectorEnv(
        [
            lambda: gymnasium.make("mabsense/Monitoring-Case1-v0", max_steps=3, oracle_horizon=2)
            for _ in range(2)
        ]
    )
    obs, info = envs.reset(seed=[1, 2])
    assert obs["cell"].tolist() == [30, 30] and info["action_mask"].shape == (2, 36)
    flags = []
    for t in range(4):
        actions = np.array([envs.single_action_space.sample(mask=m) for m in info["action_mask"]])
        obs, reward, terminated, truncated, info = envs.step(actions)
        flags.append(truncated.tolist())
        assert reward.shape == (2,) and not terminated.any()
        if t < 3:
            assert obs["cell"].tolist() == actions.tolist()
            assert info["oracle_regret"].shape == info["oracle_value"].shape == (2,)
            assert info["oracle_optimal"].shape == (2, 36)
    # step 3 truncates both (max_steps = 3); step 4 is the autoreset's
    assert flags == [[False, False], [False, False], [True, True], [False, False]]
    assert obs["cell"].tolist() == [30, 30] and obs["z"].tolist() == [2, 2]
    envs.close()


# -- seeding -----------------------------------------------------------------------------


def test_the_same_seed_gives_the_same_episode_and_another_seed_another_truth() -> None:
    env = mabsense.gym.make_paper_env("2-medium", observe_belief=True)
    first = _masked_episode(env, 5, 20)
    truth = env.unwrapped.truth
    again = _masked_episode(env, 5, 20)
    assert _same(first, again)
    assert np.array_equal(truth, env.unwrapped.truth)
    _masked_episode(env, 6, 20)
    assert not np.array_equal(truth, env.unwrapped.truth)


def test_truth_and_readings_come_from_the_env_generator_only() -> None:
    env = mabsense.gym.make_paper_env("1")
    env.reset(seed=3)
    state = env.np_random.bit_generator.state
    np.random.seed(0)  # the global stream plays no part
    env.step(env.problem.x0)
    after_one = env.np_random.bit_generator.state
    env.reset(seed=3)
    assert env.np_random.bit_generator.state == state
    env.step(env.problem.x0)
    assert env.np_random.bit_generator.state == after_one


# -- spaces, mask, refusals ------------------------------------------------------------


def test_observation_holds_the_cell_the_reading_and_the_exact_marginals() -> None:
    env = mabsense.gym.make_paper_env("1", observe_belief=True)
    obs, info = env.reset(seed=0)
    assert obs["z"] == env.no_observation == 2
    assert obs["belief"].shape == (36, 2)
    np.testing.assert_array_equal(obs["belief"][:, 1], env.problem.prior)
    np.testing.assert_array_equal(obs["belief"].sum(axis=1), 1.0)
    assert np.flatnonzero(info["action_mask"]).tolist() == [24, 30, 31]
    obs, _, _, _, info = env.step(31)
    assert obs["cell"] == 31 and obs["z"] in (0, 1)
    assert np.flatnonzero(info["action_mask"]).tolist() == [25, 30, 31, 32]
    np.testing.assert_array_equal(obs["belief"][:, 1], env.belief.p)


def test_an_action_outside_a_of_x_is_refused_naming_it_and_a_of_x() -> None:
    env = mabsense.gym.make_paper_env("1")
    with pytest.raises(ResetNeeded):
        env.step(30)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action 0 is not in A\(x\) = \(24, 30, 31\) for x = 30"):
        env.step(0)
    for bad in (1.5, "30", True, None):
        with pytest.raises(ValueError, match="action: expected a cell index"):
            env.step(bad)
    env.step(np.int64(24))  # numpy integers (as SyncVectorEnv passes them) are cells
    env.step(np.array(24))


def test_unmasked_samples_are_valid_actions() -> None:
    env = mabsense.gym.make_paper_env("1")
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(60):
        action = env.action_space.sample()
        assert action in env.action_set()
        env.step(action)


@pytest.mark.parametrize(
    ("keyword", "value", "field"),
    [
        ("max_steps", 0, "max_steps"),
        ("reward", "entropy-ish", "reward"),
        ("observe_belief", 1, "observe_belief"),
        ("oracle_horizon", 0, "oracle_horizon"),
        ("oracle_method", "best", "oracle_method"),
        ("render_mode", "human", "render_mode"),
    ],
)
def test_bad_settings_name_their_field(keyword: str, value: object, field: str) -> None:
    with pytest.raises(ValueError, match=f"^{field}:"):
        MonitoringEnv(PROBLEMS / "two_cells_case1.json", **{keyword: value})


def test_a_bad_problem_and_unknown_reset_options_are_refused() -> None:
    with pytest.raises(ValueError, match=r"^problem: expected a problem file path"):
        MonitoringEnv(42)
    env = MonitoringEnv(CASES["2x2-case1"])
    with pytest.raises(ValueError, match=r"^options:"):
        env.reset(options={"x0": 1})


def test_truncation_at_the_step_limit_and_never_termination() -> None:
    env = MonitoringEnv(CASES["3x1-case1-middle"], max_steps=4)
    env.reset(seed=0)
    flags = [env.step(env.action_set()[0])[2:4] for _ in range(4)]
    assert flags == [(False, False)] * 3 + [(False, True)]


def test_render_ansi_draws_the_grid_with_the_agent_in_brackets() -> None:
    env = mabsense.gym.make_paper_env("1", render_mode="ansi")
    env.reset(seed=0)
    lines = env.render().splitlines()
    assert lines[0].startswith("t=0 x=30 z=-")
    assert len(lines) == 7 and lines[6].startswith("[0.39]")
    assert MonitoringEnv(CASES["2x2-case1"]).render() is None


# -- the truth, the sensor and the rewards -----------------------------------------------


def test_beliefs_round_trip_through_their_marginals() -> None:
    problem = FactoredProblem.from_monitoring(CASES["3x2-case1"])
    b = mabsense.update(problem, problem.initial_belief(), 1, 1)
    again = cells.belief_of(b.x, cells.marginals(b))
    assert again.x == b.x and np.array_equal(again.p, b.p)
    with pytest.raises(ValueError, match=r"^belief: expected an \(M, 2\) array"):
        cells.belief_of(0, b.p)
    with pytest.raises(ValueError, match=r"^belief: every row must be a distribution"):
        cells.belief_of(0, np.full((6, 2), 0.6))


def test_readings_of_a_noiseless_sensor_are_the_truth_and_case1_cells_rest() -> None:
    base = FactoredProblem.from_monitoring(CASES["3x2-case1"])
    problem = dataclasses.replace(base, q_minus=0.0, q_plus=0.0)
    env = MonitoringEnv(problem, max_steps=200)
    _, info = env.reset(seed=4)
    truth = env.truth
    for _ in range(100):
        a = env.action_space.sample(mask=info["action_mask"])
        obs, _, _, _, info = env.step(a)
        assert obs["z"] == env.truth[a]
        truth[a] = env.truth[a]
        assert np.array_equal(env.truth, truth)  # r_i = identity: unsensed cells rest


def test_draws_follow_the_chains() -> None:
    model = cells.cell_model(FactoredProblem.from_monitoring(CASES["2x2-case2"]))
    rng = np.random.default_rng(0)
    n = 20000
    ones = np.mean([cells.initial_truth(model, rng) for _ in range(n)], axis=0)
    np.testing.assert_allclose(ones, model.prior[:, 1], atol=4 / np.sqrt(n))
    moved = np.mean([cells.step_truth(model, np.zeros(4, int), 1, rng) for _ in range(n)], axis=0)
    expected = model.rest[:, 0, 1].copy()
    expected[1] = model.sensed[1, 0, 1]
    np.testing.assert_allclose(moved, expected, atol=4 / np.sqrt(n))


def test_information_reward_is_r_of_b_a() -> None:
    env = mabsense.gym.make_paper_env("2-medium")
    env.reset(seed=1)
    for a in (24, 25, 19):
        b = env.belief
        _, reward, _, _, info = env.step(a)
        assert reward == info["information"] == mabsense.mutual_information(env.problem, b, a)


@pytest.mark.parametrize("name", ["2x2-case1", "2x2-case2", "triangle-case2"])
def test_entropy_reward_averages_to_the_information(name: str) -> None:
    """E_z[H(b_pred) - H(b')] = I(Y'_a; Z') = R(b, a): the realised reward of each z, read
    off the env over many seeds, weighted by p(z | b, a)."""
    env = MonitoringEnv(CASES[name], reward="entropy")
    problem = env.problem
    for a in problem.action_set(problem.x0):
        realised: dict[int, float] = {}
        for seed in range(40):
            env.reset(seed=seed)
            obs, reward, _, _, info = env.step(a)
            assert realised.setdefault(int(obs["z"]), reward) == reward
        children = mabsense.successors(problem, problem.initial_belief(), a)
        assert sorted(realised) == [z for z, _, _ in children]
        mean = sum(eta * realised[z] for z, eta, _ in children)
        assert mean == pytest.approx(info["information"], abs=1e-12)


# -- the oracle against the exact reference ----------------------------------------------


def _exact(spec: mabsense.Monitoring, x: int, p: np.ndarray, horizon: int):
    """The exact factored solution at belief (x, p), p read exactly from its floats."""
    prior = tuple(as_fraction(float(v)) for v in p)
    return exact_solve(dataclasses.replace(spec, x0=x, prior=prior), None, horizon)


@pytest.mark.parametrize("name", ["2x2-case1", "2x2-case2", "triangle-case2", "3x2-case1"])
@pytest.mark.parametrize("method", ["exhaustive", "anytime"])
def test_oracle_matches_the_exact_reference_along_an_episode(name: str, method: str) -> None:
    spec, horizon = CASES[name], 3
    env = MonitoringEnv(spec, oracle_horizon=horizon, oracle_method=method)
    _, info = env.reset(seed=11)
    env.action_space.seed(11)
    for _ in range(4):
        b = env.belief
        exact = _exact(spec, b.x, b.p, horizon)
        action = env.action_space.sample(mask=info["action_mask"])
        info = env.step(action)[4]
        assert info["oracle_value"] == pytest.approx(float(exact.value), abs=1e-9)
        assert info["oracle_q"] == pytest.approx(float(exact.q_values[action]), abs=1e-9)
        assert info["oracle_regret"] >= 0.0
        assert info["oracle_gap"] <= 1e-9
        optimal = tuple(int(a) for a in np.flatnonzero(info["oracle_optimal"]))
        near = {
            a for a, q in exact.q_values.items() if float(exact.value) - float(q) <= 1e-9 + 1e-12
        }
        assert set(exact.optimal_actions) <= set(optimal) <= near


def test_auto_oracle_switches_to_anytime_above_the_node_limit() -> None:
    problem = FactoredProblem.from_monitoring(CASES["3x2-case1"])
    b = problem.initial_belief()
    small = score(Oracle(4), problem, b)
    large = score(Oracle(4, exhaustive_nodes=10), problem, b)
    assert (small.method, small.gap, large.method) == ("exhaustive", 0.0, "anytime")
    assert large.optimal == small.optimal
    for a, q in small.q_values.items():
        assert large.q_values[a] <= q + 1e-12 and q <= large.q_upper[a] + 1e-12
        assert large.q_upper[a] - large.q_values[a] <= large.gap
    with pytest.raises(ValueError, match=r"action 99 is not in A\(x\)"):
        small.regret(99)


def test_oracle_at_horizon_one_is_the_greedy_reward() -> None:
    problem = FactoredProblem.from_monitoring(CASES["2x2-case2"])
    b = problem.initial_belief()
    for method in ("exhaustive", "anytime"):
        judged = score(Oracle(1, method), problem, b)
        rewards = {a: mabsense.mutual_information(problem, b, a) for a in problem.action_set(0)}
        assert judged.q_values == pytest.approx(rewards, abs=1e-12)
        assert judged.value == pytest.approx(max(rewards.values()), abs=1e-12)


@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"horizon": 0}, "horizon"),
        ({"horizon": 2, "method": "exact"}, "method"),
        ({"horizon": 2, "tolerance": -1.0}, "tolerance"),
        ({"horizon": 2, "exhaustive_nodes": 0}, "exhaustive_nodes"),
    ],
)
def test_oracle_settings_are_checked(settings: dict, field: str) -> None:
    with pytest.raises(ValueError, match=f"^{field}:"):
        Oracle(**settings)


def test_episode_regret_sums_infos_and_discounts() -> None:
    env = mabsense.gym.make_paper_env("1", oracle_horizon=2)
    infos = [step[2] for step in _masked_episode(env, 2, 6)[1:]]
    regrets = [info["oracle_regret"] for info in infos]
    assert episode_regret(infos) == pytest.approx(sum(regrets), abs=1e-15)
    assert episode_regret(regrets, gamma=0.5) == pytest.approx(
        sum(r * 0.5**t for t, r in enumerate(regrets)), abs=1e-15
    )
    with pytest.raises(ValueError, match=r"steps\[0\]: the info has no 'oracle_regret'"):
        episode_regret([{"action_mask": None}])
    with pytest.raises(ValueError, match=r"^gamma:"):
        episode_regret(regrets, gamma=1.5)


# -- registration, the optional import, the tutorial ---------------------------------------


@pytest.mark.parametrize(
    ("env_id", "file"),
    [
        ("mabsense/Monitoring-Case1-v0", "paper_6x6_case1.json"),
        ("mabsense/Monitoring-Case2-v0", "paper_6x6_case2_medium.json"),
    ],
)
def test_registered_ids_are_the_committed_paper_instances(env_id: str, file: str) -> None:
    made = gymnasium.make(env_id).unwrapped.problem
    committed = FactoredProblem.from_file(PROBLEMS / file)
    for name in ("prior", "sensed", "rest", "actions"):
        np.testing.assert_array_equal(getattr(made, name), getattr(committed, name))
    assert (made.x0, made.gamma, made.q_minus) == (committed.x0, committed.gamma, 0.05)
    other = gymnasium.make(env_id, instance=1).unwrapped.problem
    assert not np.array_equal(other.prior, committed.prior)


def test_importing_without_gymnasium_names_the_extra() -> None:
    code = (
        "import sys\n"
        "sys.modules['gymnasium'] = None\n"
        "try:\n"
        "    import mabsense.gym\n"
        "except ImportError as error:\n"
        "    print(error)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "mabsense.gym needs gymnasium: pip install 'mabsense[gym]'"


def _blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def test_the_tutorials_code_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every python block of docs/tutorials/gym.md, in order, in one namespace, from the
    repository's root (the page's relative paths)."""
    monkeypatch.chdir(ROOT)
    namespace: dict[str, object] = {"__name__": "tutorial"}
    for block in _blocks(TUTORIAL.read_text(), "python"):
        exec(compile(block, str(TUTORIAL), "exec"), namespace)


def test_the_tutorials_table_is_the_output_of_its_command() -> None:
    """The page shows the output of ``python examples/gym_scoring.py``; rerun, compare."""
    text = TUTORIAL.read_text()
    assert "python examples/gym_scoring.py" in text
    (shown,) = _blocks(text, "text")
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "gym_scoring.py")],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    assert done.stdout == shown
