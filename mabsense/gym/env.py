"""A Gymnasium environment of a monitoring problem (Section V), scored against the optimum.

    import gymnasium
    import mabsense.gym  # registers the ids

    env = gymnasium.make("mabsense/Monitoring-Case1-v0", oracle_horizon=4)
    obs, info = env.reset(seed=7)
    action = env.action_space.sample(mask=info["action_mask"])
    obs, reward, terminated, truncated, info = env.step(action)
    info["oracle_regret"]  # V*_4(b) - Q*_4(b, action), nats

The mission is that of the closed loop (fast/simulate/loop.py; only the random streams
differ, see Randomness): the hidden truth y_0 is drawn
from the prior; at step t the agent at x_t with belief b_t chooses a cell a_t of
A(x_t) = {x_t} + N(x_t) and is rewarded; the truth moves by eq. (11) (cell a_t by w_a,
every other cell by r_i); z_t is drawn by eq. (12) from the new truth of cell a_t; then
b_{t+1} = tau(b_t, a_t, z_t) (eq. 1, ``mabsense.update``) and x_{t+1} = a_t.

Spaces.  The action is a cell, ``Discrete(M)``; ``info["action_mask"]`` (int8, one entry
per cell) marks A(x) and :meth:`MonitoringEnv.step` raises ValueError, naming the action
and A(x), for any other cell.  The observation is a Dict: ``"cell"`` (Discrete(M)) is
x_t, ``"z"`` (Discrete(|Z| + 1)) the last reading, with the value |Z|
(``env.unwrapped.no_observation``) after a reset, before any reading; with
``observe_belief=True`` also ``"belief"``, the exact belief marginals as a Box of shape
(M, n) in [0, 1] (row i: the distribution of Y_i; binary cells: P(Y_i = 0), P(Y_i = 1)).
|Z| and n are read from the problem (``mabsense.interop.cells``).

Reward.  ``reward="information"`` (default): R(b_t, a_t) = I(Y'; Z' | a_t) of eq. (2) in
nats, the expected information of the step that the paper's planners maximise
(``mabsense.mutual_information``).  ``reward="entropy"``: the realised entropy reduction
H(b_pred) - H(b_{t+1}), with b_pred the prediction of b_t under a_t before z.  Both
beliefs are products that differ in cell a_t alone, so it is H(Y'_a) - H(Y'_a | Z' = z_t)
on that cell; it is negative after a surprising z, and its expectation over z is
H(Y'_a) - H(Y'_a | Z') = I(Y'_a; Z') = R(b_t, a_t) (eqs. 2 and 10;
tests/test_gym.py::test_entropy_reward_averages_to_the_information).
``info["information"]`` holds R(b_t, a_t) whichever reward is chosen.

Episodes never terminate (monitoring has no terminal state); they are truncated after
``max_steps`` steps (default 50, the closed loop's default).

Randomness, by Gymnasium's rules: ``reset(seed=s)`` seeds ``self.np_random``; the truth
at reset (one uniform per cell), then at each step the truth's move (one uniform per
cell) and the reading (one uniform) are drawn from it, in that order.  So one seed and
one sequence of actions give one episode.  Rewards and the oracle draw nothing.

Scoring.  With ``oracle_horizon=T`` every step's info also holds, for the belief b_t the
action was taken at (``mabsense.interop.oracle``; exhaustive search, or the anytime
planner's certified bounds where the tree is too large): ``"oracle_q"`` = Q*_T(b_t, a_t),
``"oracle_value"`` = V*_T(b_t), ``"oracle_regret"`` = their difference, ``"oracle_optimal"``
the optimal set as an int8 mask over the cells (Q* >= V* - 1e-9), and ``"oracle_gap"``
the width of the certified enclosure (0 for exhaustive search).
``mabsense.gym.episode_regret(infos)`` sums an episode's regret.

Rendering: ``render_mode="ansi"`` returns the map of P(Y_i != 0) per cell (the grid's
rows when the problem is a grid), the agent's cell in brackets.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

import mabsense
from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.interop import cells
from mabsense.interop.oracle import METHODS, Oracle, Score, score
from mabsense.reference.domains import Monitoring

__all__ = ["REWARDS", "CellActions", "MonitoringEnv", "as_problem"]

#: The reward options (module docstring).
REWARDS = ("information", "entropy")


class CellActions(spaces.Discrete):
    """Discrete(M) over the cells, whose ``sample()`` without a mask draws a valid action.

    ``sample(mask=info["action_mask"])`` is uniform over A(x), as for any Discrete space:
    that is the uniformly random policy.  Without a mask it is uniform over the cells
    valid both at the agent's cell and at the start cell, A(x) intersected with A(x0)
    (A(x) alone where they are disjoint), so that an action drawn before a reset is still
    valid after it: Gymnasium's ``check_env`` draws an action, resets, then steps with it,
    and a step refuses any cell outside A(x).  The environment keeps both masks
    (``allowed_mask``, ``start_mask``).
    """

    def __init__(self, n: int, start_mask: np.ndarray) -> None:
        super().__init__(n)
        self.start_mask = np.array(start_mask, dtype=np.int8)
        self.allowed_mask = self.start_mask.copy()

    def sample(self, mask: np.ndarray | None = None, probability: np.ndarray | None = None) -> Any:
        """A cell: uniform over ``mask`` (or by ``probability``) when given, else as the
        class docstring says."""
        if mask is None and probability is None:
            both = self.allowed_mask & self.start_mask
            mask = both if both.any() else self.allowed_mask.copy()
        return super().sample(mask=mask, probability=probability)


def as_problem(problem: object) -> tuple[FactoredProblem, tuple[int, int] | None]:
    """(FactoredProblem, grid) of a problem file path, a Monitoring or a FactoredProblem.

    Raises ValueError naming ``problem`` for anything else (a bad file raises the
    problem file's own error, naming its field).
    """
    if isinstance(problem, FactoredProblem):
        return problem, None
    if isinstance(problem, str | os.PathLike):
        from mabsense.reference.problem_file import load

        problem = load(problem)
    if isinstance(problem, Monitoring):
        return FactoredProblem.from_monitoring(problem), problem.grid
    raise ValueError(
        "problem: expected a problem file path, a Monitoring or a FactoredProblem, "
        f"got {type(problem).__name__}"
    )


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
    return int(value)


class MonitoringEnv(gymnasium.Env):
    """The monitoring mission as a Gymnasium environment (module docstring).

    Args:
        problem: a problem file path, a ``mabsense.Monitoring`` or a
            ``mabsense.FactoredProblem``.
        max_steps: the step limit of an episode, default 50 (>= 1).
        reward: ``"information"`` (default, R(b, a) of eq. 2) or ``"entropy"`` (the
            realised entropy reduction; its expectation is R(b, a)).
        observe_belief: add the belief marginals to the observation, default False.
        oracle_horizon: T, to score every step against Q*_T and V*_T, default None (off).
        oracle_method: the oracle's method, ``"auto"`` (default), ``"exhaustive"`` or
            ``"anytime"`` (``mabsense.interop.oracle``).
        render_mode: None (default) or ``"ansi"``.

    Attributes (read-only views): ``problem`` (the FactoredProblem), ``belief`` (b_t, a
    ``mabsense.Belief``: the agent's own knowledge, nothing of the truth), ``truth`` (the
    hidden y_t, for analysis only), ``no_observation`` (the "z" value before any reading).
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}  # noqa: RUF012 (Gymnasium's API)

    def __init__(
        self,
        problem: object,
        *,
        max_steps: int = 50,
        reward: str = "information",
        observe_belief: bool = False,
        oracle_horizon: int | None = None,
        oracle_method: str = "auto",
        render_mode: str | None = None,
    ) -> None:
        self.problem, self._grid = as_problem(problem)
        self.max_steps = _positive_int("max_steps", max_steps)
        if reward not in REWARDS:
            raise ValueError(f"reward: expected one of {list(REWARDS)}, got {reward!r}")
        if not isinstance(observe_belief, bool):
            raise ValueError(f"observe_belief: expected True or False, got {observe_belief!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected None or 'ansi', got {render_mode!r}")
        if oracle_method not in METHODS:
            raise ValueError(
                f"oracle_method: expected one of {list(METHODS)}, got {oracle_method!r}"
            )
        self._oracle = None
        if oracle_horizon is not None:
            self._oracle = Oracle(_positive_int("oracle_horizon", oracle_horizon), oracle_method)
        self.reward_kind = reward
        self.observe_belief = observe_belief
        self.render_mode = render_mode
        self._cells = cells.cell_model(self.problem)
        m, n, z = self._cells.cells, self._cells.states, self._cells.observations
        self.no_observation = z
        observation: dict[str, spaces.Space] = {
            "cell": spaces.Discrete(m),
            "z": spaces.Discrete(z + 1),
        }
        if observe_belief:
            observation["belief"] = spaces.Box(0.0, 1.0, shape=(m, n), dtype=np.float64)
        self.observation_space = spaces.Dict(observation)
        self._actions = CellActions(m, self._mask(self.problem.x0))
        self.action_space = self._actions
        self._belief: Belief | None = None
        self._truth = np.zeros(m, dtype=np.int64)
        self._z = z
        self._t = 0

    # -- views -----------------------------------------------------------------
    @property
    def belief(self) -> Belief:
        """b_t, the agent's belief (``mabsense.Belief``); ResetNeeded before a reset."""
        if self._belief is None:
            raise ResetNeeded("call reset() before using the environment")
        return self._belief

    @property
    def truth(self) -> np.ndarray:
        """y_t, the hidden state of every cell (a copy; not part of the observation)."""
        return self._truth.copy()

    def action_set(self) -> tuple[int, ...]:
        """A(x_t), the cells the next action may be."""
        return self.problem.action_set(self.belief.x)

    def _mask(self, x: int) -> np.ndarray:
        mask = np.zeros(self.problem.cells, dtype=np.int8)
        mask[list(self.problem.action_set(x))] = 1
        return mask

    def _observation(self) -> dict[str, Any]:
        b = self.belief
        obs: dict[str, Any] = {"cell": np.int64(b.x), "z": np.int64(self._z)}
        if self.observe_belief:
            obs["belief"] = cells.marginals(b)
        return obs

    # -- the Gymnasium API -------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """b_0 = (x_0, prior) and a new truth y_0 ~ prior.  No options are defined
        (ValueError for any key)."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f"options: no options are defined, got {sorted(options)}")
        self._truth = cells.initial_truth(self._cells, self.np_random)
        self._belief = self.problem.initial_belief()
        self._z = self.no_observation
        self._t = 0
        self._actions.allowed_mask = self._mask(self._belief.x)
        return self._observation(), {"action_mask": self._mask(self._belief.x)}

    def step(self, action: object) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Sense cell ``action`` (module docstring).  Raises ValueError for an action that
        is not a cell of A(x_t), and ResetNeeded before the first reset."""
        b = self.belief
        a = self._check_action(action, b.x)
        judged = None if self._oracle is None else score(self._oracle, self.problem, b)
        information = mabsense.mutual_information(self.problem, b, a)
        self._truth = cells.step_truth(self._cells, self._truth, a, self.np_random)
        self._z = cells.observe(self._cells, self._truth, a, self.np_random)
        after = mabsense.update(self.problem, b, a, self._z)
        reward = information
        if self.reward_kind == "entropy":
            predicted = cells.predict(self._cells, cells.marginals(b), a)[a]
            posterior = cells.marginals(after)[a]
            reward = float(cells.entropy(predicted) - cells.entropy(posterior))
        self._belief = after
        self._t += 1
        self._actions.allowed_mask = self._mask(after.x)
        info: dict[str, Any] = {"action_mask": self._mask(after.x), "information": information}
        if judged is not None:
            info.update(self._oracle_info(judged, a))
        truncated = self._t >= self.max_steps
        return self._observation(), float(reward), False, truncated, info

    def _check_action(self, action: object, x: int) -> int:
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        if isinstance(action, bool) or not isinstance(action, int | np.integer):
            raise ValueError(f"action: expected a cell index (an integer), got {action!r}")
        allowed = self.problem.action_set(x)
        if int(action) not in allowed:
            raise ValueError(f"action {int(action)} is not in A(x) = {allowed} for x = {x}")
        return int(action)

    def _oracle_info(self, judged: Score, action: int) -> dict[str, Any]:
        optimal = np.zeros(self.problem.cells, dtype=np.int8)
        optimal[list(judged.optimal)] = 1
        return {
            "oracle_q": judged.q_values[action],
            "oracle_value": judged.value,
            "oracle_regret": judged.regret(action),
            "oracle_optimal": optimal,
            "oracle_gap": judged.gap,
        }

    def render(self) -> str | None:
        """The ansi text of the belief map (``render_mode="ansi"``), else None."""
        if self.render_mode != "ansi":
            return None
        b = self.belief
        occupied = 1.0 - cells.marginals(b)[:, 0]
        width = self._grid[0] if self._grid is not None else self.problem.cells
        z = "-" if self._z == self.no_observation else str(self._z)
        lines = [f"t={self._t} x={b.x} z={z}  P(Y != 0) per cell, [agent]"]
        for start in range(0, self.problem.cells, width):
            row = []
            for i in range(start, min(start + width, self.problem.cells)):
                text = f"{occupied[i]:.2f}"
                row.append(f"[{text}]" if i == b.x else f" {text} ")
            lines.append("".join(row))
        return "\n".join(lines) + "\n"
