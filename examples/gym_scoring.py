"""Score policies against the certified optimum in mabsense's Gymnasium environment.

    python examples/gym_scoring.py [--episodes 5] [--steps 20] [--horizon 3] [--seed 0]

On ``mabsense/Monitoring-Case1-v0`` (the paper's 6 x 6 Case 1 instance) every policy plays
the same episodes (reset seeds seed, seed + 1, ...: the same hidden truths), and the
environment's oracle (``oracle_horizon=T``) scores each decision by its regret
V*_T(b_t) - Q*_T(b_t, a_t) in nats.  The policies:

* ``random``: uniform over A(x), from the action mask;
* ``greedy``: pi_G(b) = argmax_a R(b, a) (Section IV), ties to the lowest cell;
* ``linear``: a linear score of two belief features of each action a, R(b, a) and the best
  R(b, a') over the cells a' != a next to a, fitted by least squares to the oracle's
  Q*_T(b, a) of the random policy's decisions in training episodes of other seeds;
* ``rtbss``: mabsense's own RTBSS at the oracle's horizon (its regret is 0 up to float
  rounding: a check of the oracle, not a competitor).

The table: the mean regret per episode, the share of decisions in the optimal set, and
the mean reward (information, nats) per episode.  docs/tutorials/gym.md shows its output
and walks through this script.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import gymnasium
import numpy as np
from tabulate import tabulate

import mabsense
import mabsense.gym

Policy = Callable[[gymnasium.Env, dict], int]


def random_policy(seed: int) -> Policy:
    """Uniform over A(x): the action mask, sampled from its own generator."""
    rng = np.random.default_rng(seed)

    def act(env: gymnasium.Env, info: dict) -> int:
        return int(rng.choice(np.flatnonzero(info["action_mask"])))

    return act


def greedy(env: gymnasium.Env, info: dict) -> int:
    """pi_G: the cell of A(x) with the largest R(b, a), ties to the lowest."""
    base = env.unwrapped
    b = base.belief
    actions = base.action_set()
    rewards = [mabsense.mutual_information(base.problem, b, a) for a in actions]
    return actions[int(np.argmax(rewards))]


def features(env: gymnasium.Env, a: int) -> np.ndarray:
    """[1, R(b, a), max R(b, a') over a' in A(a), a' != a] at the current belief."""
    base = env.unwrapped
    problem, b = base.problem, base.belief
    there = mabsense.Belief(a, b.p)  # the same marginals, seen from cell a
    nearby = [mabsense.mutual_information(problem, there, c) for c in problem.action_set(a)]
    nearby = [r for c, r in zip(problem.action_set(a), nearby, strict=True) if c != a] or [0.0]
    return np.array([1.0, mabsense.mutual_information(problem, b, a), max(nearby)])


def linear_policy(weights: np.ndarray) -> Policy:
    """argmax over A(x) of weights . features(b, a), ties to the lowest cell."""

    def act(env: gymnasium.Env, info: dict) -> int:
        actions = env.unwrapped.action_set()
        return actions[int(np.argmax([weights @ features(env, a) for a in actions]))]

    return act


def fit_linear(env: gymnasium.Env, seeds: range, steps: int) -> np.ndarray:
    """Least-squares weights of Q*_T(b, a) on the features, over random decisions."""
    rows, targets = [], []
    for seed in seeds:
        act = random_policy(seed)
        _, info = env.reset(seed=seed)
        for _ in range(steps):
            action = act(env, info)
            rows.append(features(env, action))
            _, _, _, _, info = env.step(action)
            targets.append(info["oracle_q"])
    weights, *_ = np.linalg.lstsq(np.array(rows), np.array(targets), rcond=None)
    return weights


def planner(horizon: int) -> Policy:
    """mabsense's RTBSS with the Lagrangian bound at ``horizon`` decisions."""

    def act(env: gymnasium.Env, info: dict) -> int:
        base = env.unwrapped
        return mabsense.plan(mabsense.RTBSS(), base.problem, base.belief, horizon).action

    return act


def play(env: gymnasium.Env, policy: Policy, seed: int) -> list[dict]:
    """One episode from ``reset(seed=seed)``; the step infos."""
    _, info = env.reset(seed=seed)
    infos = []
    truncated = False
    while not truncated:
        _, _, _, truncated, info = env.step(policy(env, info))
        infos.append(info)
    return infos


def score_policies(episodes: int, steps: int, horizon: int, seed: int) -> list[dict]:
    """The table's rows (module docstring)."""
    env = gymnasium.make("mabsense/Monitoring-Case1-v0", max_steps=steps, oracle_horizon=horizon)
    weights = fit_linear(env, range(seed + 1000, seed + 1000 + episodes), steps)
    policies = {
        "random": random_policy(seed),
        "greedy": greedy,
        "linear": linear_policy(weights),
        f"rtbss T={horizon}": planner(horizon),
    }
    rows = []
    for name, policy in policies.items():
        runs = [play(env, policy, seed + e) for e in range(episodes)]
        decisions = [info for run in runs for info in run]
        optimal = [info["oracle_regret"] <= mabsense.gym.OPTIMAL_TOLERANCE for info in decisions]
        rows.append(
            {
                "policy": name,
                "mean regret / episode": np.mean([mabsense.gym.episode_regret(r) for r in runs]),
                "optimal decisions": f"{sum(optimal)}/{len(optimal)}",
                "mean reward / episode": np.mean([sum(i["information"] for i in r) for r in runs]),
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes per policy (5)")
    parser.add_argument("--steps", type=int, default=20, help="steps per episode (20)")
    parser.add_argument("--horizon", type=int, default=3, help="the oracle's T (3)")
    parser.add_argument("--seed", type=int, default=0, help="first reset seed (0)")
    args = parser.parse_args()
    rows = score_policies(args.episodes, args.steps, args.horizon, args.seed)
    print(
        f"mabsense/Monitoring-Case1-v0, {args.episodes} episodes of {args.steps} steps, "
        f"oracle T = {args.horizon}, seeds {args.seed}..{args.seed + args.episodes - 1}"
    )
    print(tabulate(rows, headers="keys", floatfmt=".4f"))


if __name__ == "__main__":
    main()
