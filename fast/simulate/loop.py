"""The closed loop: a planner against a hidden truth, one mission of N steps.

    trajectory = simulate(RTBSS(), problem, steps=50, horizon=6, rng=np.random.default_rng(7))
    trajectory.discounted_reward, trajectory.entropy[-1], trajectory.step(0)

The truth y is drawn from the prior, y_i ~ Bernoulli(P(Y_i = 1)).  Step t = 0..N-1,
from the belief b_t = (x_t, p_t) (b_0 = (x_0, prior)):

1. the planner chooses a_t in A(x_t) at b_t with T decisions of look-ahead
   (receding horizon: it plans T decisions, the loop executes the first);
2. the reward is R(b_t, a_t) = I(Y'; Z' | a_t) in nats (eq. 2, the expected
   information of the step, fast/model/information.py), discounted by gamma^t;
3. the truth moves by D_Y: cell a_t by w_{a_t}, every other cell i by r_i (eq. 11);
4. z_t is drawn by eq. (12) from the new truth of cell a_t:
   p(z = 0 | y'_a = 0) = 1 - q_minus, p(z = 0 | y'_a = 1) = q_plus;
5. b_{t+1} = tau(b_t, a_t, z_t), the exact factored Bayes filter of eq. (1)
   (fast/model/belief.py), and the agent moves to x_{t+1} = a_t.

Step t records x_t, a_t, z_t, R(b_t, a_t), the belief p_{t+1} after the update and
its total entropy H(b_{t+1}) = sum_i h(p_{t+1, i}) (nats; exact for the factored
belief), the truth y_{t+1} after the transition (the one z_t was drawn from), and
the planner's ``seconds`` (its Decision's search time) and node counts.

Random streams.  ``rng`` (a Generator, or a seed) spawns three independent
generators (``Generator.spawn``): the truth (y_0, then one uniform per cell per
step), the observations (one uniform per step) and the planner (POMCP's
simulations, the random policy).  Truth and observation draws do not depend on
the actions: cell i moves to 1 at step t iff u[t, i] < P(y'_i = 1 | y_i) under the
chain the action selects, and z_t is wrong iff v[t] < q(y'_a) (q_minus when
y'_a = 0, q_plus when 1).  So two planners run with equal generators (e.g.
``default_rng(seed)`` each) face the same initial truth, the same uniforms and
the same sensor errors (the same error steps whatever they sense when q_minus =
q_plus): common random numbers.  Where r_i = w_i (Case 2) the
truth trajectory is then identical whatever the actions; in Case 1 an unsensed
cell never moves (u < 1 and u < 0 decide it), and the sensed cell uses the
shared uniform of its step.  Tested in tests/test_simulate.py.

Reading.  The paper evaluates single decisions; this closed loop is our reading of
how its planners are used: the truth is drawn from the prior (the initial belief is
the right distribution, and the planner sees nothing of the truth but z); receding
horizon with the full T at every step (the mission is longer than T;
tests/test_simulate.py::test_each_step_is_the_planners_decision_at_the_recorded_belief);
the discount restarting at each decision inside the planner while the mission's
reward is discounted from t = 0; and the recorded reward is the expected R(b_t, a_t)
the planners maximise, not the realised entropy change of the sampled z.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mabsense.core import check_horizon
from mabsense.fast.model.belief import Belief, _likelihoods, _posterior
from mabsense.fast.model.information import binary_entropy, sensing_information
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.planners import plan, warm_up
from mabsense.fast.search.registry import entry_for, planner_label

if TYPE_CHECKING:
    from collections.abc import Iterator

__all__ = [
    "STEP_KEYS",
    "Trajectory",
    "belief_entropy",
    "check_steps",
    "simulate",
    "streams",
    "warm",
]

#: The keys of one step's object in ``mabsense simulate --json`` (issue 14).
STEP_KEYS = ("step", "x", "action", "z", "reward", "entropy", "belief", "truth", "seconds")


def streams(
    rng: np.random.Generator | int,
) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """(truth, observations, planner): three independent generators spawned from ``rng``.

    ``rng`` is a Generator (spawning advances its spawn counter, not its stream) or
    a seed >= 0 (then ``default_rng(rng)``).  Raises ValueError otherwise.
    """
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        if rng < 0:
            raise ValueError(f"rng: a seed must be >= 0, got {rng}")
        rng = np.random.default_rng(int(rng))
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: expected a np.random.Generator or a seed, got {rng!r}")
    try:
        truth, observations, planner = rng.spawn(3)
    except (TypeError, ValueError) as error:
        raise ValueError(f"rng: cannot spawn independent streams from it ({error})") from None
    return truth, observations, planner


#: The settings whose kernels this process has compiled or loaded (:func:`warm`).
_WARMED: set[object] = set()


def warm(settings: object) -> float:
    """Compile (or load from numba's cache) the kernels of ``settings`` and of the loop,
    once per process and settings; returns the seconds spent (0 when already done).

    The planner's go through ``fast.search.planners.warm_up`` (its registry entry's
    ``warm``), the loop's own on one belief update.  So no step's ``seconds`` includes
    the JIT.
    """
    try:
        if settings in _WARMED:
            return 0.0
    except TypeError:  # unhashable settings: warm every time
        pass
    start = time.perf_counter()
    warm_up(settings)
    sensing_information(0.5, 0.05, 0.05, 0.2, 0.2)
    _posterior(0.5, 1, _likelihoods(0.5, 0.05, 0.05)[1], 0.05, 0.05)
    with contextlib.suppress(TypeError):
        _WARMED.add(settings)
    return time.perf_counter() - start


def check_steps(steps: object) -> int:
    """``steps`` as an int >= 1, or ValueError naming the field."""
    if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 1:
        raise ValueError(f"steps: expected an integer >= 1, got {steps!r}")
    return int(steps)


def belief_entropy(p: np.ndarray) -> np.ndarray:
    """H(b) = sum_i h(p_i) in nats along the last axis (0 ln 0 = 0), for factored beliefs."""
    p = np.asarray(p, dtype=np.float64)
    q = 1.0 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0.0, -p * np.log(p), 0.0) + np.where(q > 0.0, -q * np.log(q), 0.0)
    return terms.sum(axis=-1)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _belief(x: int, p: np.ndarray) -> Belief:
    """Belief(x, p) for the planner, without ``Belief``'s input checks (8-17 us per step,
    measured; the whole budget of the loop is 20 us).

    Safe because every p the loop builds is a read-only float64 vector of M values in
    [0, 1]: the prior is checked by FactoredProblem; a prediction
    fl(fl(fl(1 - p) r01) + fl(p r11)) <= fl(fl(1 - p) + p) <= 1 (rounding is monotone,
    and fl(1 - p) + p = 1 + d with |d| <= 2^-54 rounds to 1); a posterior
    s l / (s l + (1 - s) l') <= 1 likewise.  tests/test_simulate.py replays every
    recorded belief through the checked ``fast.model.belief.update``.
    """
    belief = object.__new__(Belief)
    object.__setattr__(belief, "x", x)
    object.__setattr__(belief, "p", p)
    return belief


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One closed-loop mission (module docstring); arrays are read-only, step t in row t.

    Attributes:
        planner: the planner's label (``fast.search.registry.planner_label``).
        settings: the planner settings.
        horizon: T, the look-ahead of every decision.
        gamma: the discount of the mission's reward.
        x0: the initial cell; ``prior``: the initial belief P(Y_i = 1) (b_0).
        initial_truth: (M,) y_0, drawn from the prior.
        x: (N,) the cell before step t; ``action``: (N,) a_t; ``z``: (N,) z_t.
        reward: (N,) R(b_t, a_t) in nats.
        belief: (N, M) P(Y_i = 1) after step t's update; ``entropy``: (N,) its H in nats.
        truth: (N, M) y_{t+1}, the truth after step t's transition (0 or 1).
        seconds: (N,) the planner's search time per step (its Decision's ``seconds``).
        belief_nodes, action_nodes: (N,) the planner's node counts per step.
        planner_seconds: wall time spent in the planner calls (with their overhead).
        loop_seconds: the rest of the loop's wall time (drawing the truth and the
            observations, the updates, recording), i.e. the loop's own cost.
        warmup_seconds: what ``simulate`` spent first compiling the planner's numba
            kernels or loading them from the cache (:func:`warm`; 0 when this process
            had done so already), counted in none of the figures above.
    """

    planner: str
    settings: object
    horizon: int
    gamma: float
    x0: int
    prior: np.ndarray
    initial_truth: np.ndarray
    x: np.ndarray
    action: np.ndarray
    z: np.ndarray
    reward: np.ndarray
    belief: np.ndarray
    entropy: np.ndarray
    truth: np.ndarray
    seconds: np.ndarray
    belief_nodes: np.ndarray
    action_nodes: np.ndarray
    planner_seconds: float
    loop_seconds: float
    warmup_seconds: float

    @property
    def steps(self) -> int:
        """N, the number of steps."""
        return int(self.action.shape[0])

    @property
    def initial_entropy(self) -> float:
        """H(b_0) in nats."""
        return float(belief_entropy(self.prior))

    @property
    def total_reward(self) -> float:
        """sum_t R(b_t, a_t) in nats."""
        return float(self.reward.sum())

    @property
    def discounted_reward(self) -> float:
        """sum_t gamma^t R(b_t, a_t) in nats (t from 0)."""
        return float(np.dot(self.gamma ** np.arange(self.steps), self.reward))

    @property
    def final_entropy(self) -> float:
        """H(b_N) in nats."""
        return float(self.entropy[-1])

    def step(self, t: int) -> dict:
        """Step t as the object of ``mabsense simulate --json`` (keys :data:`STEP_KEYS`)."""
        return {
            "step": t,
            "x": int(self.x[t]),
            "action": int(self.action[t]),
            "z": int(self.z[t]),
            "reward": float(self.reward[t]),
            "entropy": float(self.entropy[t]),
            "belief": [float(v) for v in self.belief[t]],
            "truth": [int(v) for v in self.truth[t]],
            "seconds": float(self.seconds[t]),
        }

    def __iter__(self) -> Iterator[dict]:
        """The steps in order, as :meth:`step` objects."""
        return (self.step(t) for t in range(self.steps))


def simulate(
    settings: object,
    problem: FactoredProblem,
    *,
    steps: int,
    horizon: int,
    rng: np.random.Generator | int,
) -> Trajectory:
    """One closed-loop mission of ``steps`` steps with ``horizon`` decisions of look-ahead.

    ``settings`` are any registered planner's (fast/search/registry.py: the search
    planners, the baselines :class:`~mabsense.fast.search.baselines.Greedy` and
    :class:`~mabsense.fast.search.baselines.Random`, plugins); each step is one
    ``fast.search.planners.plan`` call.  Every random draw comes from ``rng``
    through :func:`streams` (module docstring).  Rewards and entropies are in nats.

    Raises ValueError for steps < 1, a bad horizon, unknown settings, a problem
    that is not a FactoredProblem, a bad ``rng``, or a planner that answers an
    action outside A(x).
    """
    entry_for(settings)  # a registered planner, or ValueError naming them
    if not isinstance(problem, FactoredProblem):
        raise ValueError(f"problem: expected a FactoredProblem, got {type(problem).__name__}")
    steps = check_steps(steps)
    check_horizon(horizon)
    truth_rng, observation_rng, planner_rng = streams(rng)
    warmup_seconds = warm(settings)
    start = time.perf_counter()
    m = problem.cells
    initial_truth = truth_rng.random(m) < problem.prior
    u = truth_rng.random((steps, m))
    v = observation_rng.random(steps)
    r01, r11 = problem.rest[:, 0].copy(), problem.rest[:, 1].copy()
    w01, w11 = problem.sensed[:, 0].tolist(), problem.sensed[:, 1].tolist()
    q_minus, q_plus = problem.q_minus, problem.q_plus
    noise_minus, noise_plus = binary_entropy(q_minus), binary_entropy(q_plus)
    allowed = [frozenset(problem.action_set(x)) for x in range(m)]
    stationary = problem.stationary

    xs = np.empty(steps, dtype=np.int64)
    actions = np.empty(steps, dtype=np.int64)
    zs = np.empty(steps, dtype=np.int8)
    rewards = np.empty(steps)
    beliefs = np.empty((steps, m))
    truth = np.empty((steps, m), dtype=np.bool_)
    seconds = np.empty(steps)
    belief_nodes = np.empty(steps, dtype=np.int64)
    action_nodes = np.empty(steps, dtype=np.int64)
    p = _readonly(np.array(problem.prior))
    scratch = np.empty(m)
    y = initial_truth
    x = problem.x0
    in_planner = 0.0
    for t in range(steps):
        before = time.perf_counter()
        decision = plan(settings, problem, _belief(x, p), horizon, rng=planner_rng)
        in_planner += time.perf_counter() - before
        a = decision.action
        if a not in allowed[x]:
            raise ValueError(f"{planner_label(settings)} chose action {a!r}, not in A(x) for x={x}")
        # b_t's prediction of the sensed cell, s = p(y'_a = 1 | a, b), and R(b_t, a)
        pa = float(p[a])
        s = (1.0 - pa) * w01[a] + pa * w11[a]
        rewards[t] = sensing_information(s, q_minus, q_plus, noise_minus, noise_plus)
        # the truth moves: cell a by w_a, the others by r_i (eq. 11)
        threshold = np.where(y, r11, r01)
        threshold[a] = w11[a] if y[a] else w01[a]
        y = np.less(u[t], threshold, out=truth[t])
        # z by eq. (12) from the new truth of cell a
        wrong = v[t] < (q_plus if y[a] else q_minus)
        z = int(y[a]) ^ int(wrong)
        # the factored Bayes filter (eq. 1), written into row t: predict every cell by
        # r_i, (1 - p) r01 + p r11 as fast/model/belief.py's predict, then cell a
        row = beliefs[t]
        if stationary:  # (1 - p) * 0 + p * 1 == p exactly: Case 1 skips the identity
            np.copyto(row, p)
        else:
            np.multiply(p, r11, out=scratch)
            np.subtract(1.0, p, out=row)
            np.multiply(row, r01, out=row)
            np.add(row, scratch, out=row)
        eta = _likelihoods(s, q_minus, q_plus)[z]
        if eta <= 0.0:
            raise ValueError(f"step {t}: observation z={z} has probability 0 (a={a}, x={x})")
        row[a] = _posterior(s, z, eta, q_minus, q_plus)
        p = _readonly(row.view())  # b_{t+1}; row t is never written again
        xs[t], actions[t], zs[t] = x, a, z
        seconds[t] = decision.seconds
        belief_nodes[t], action_nodes[t] = decision.belief_nodes, decision.action_nodes
        x = a
    entropy = belief_entropy(beliefs)
    wall = time.perf_counter() - start
    return Trajectory(
        planner=planner_label(settings),
        settings=settings,
        horizon=int(horizon),
        gamma=problem.gamma,
        x0=problem.x0,
        prior=_readonly(np.array(problem.prior)),
        initial_truth=_readonly(initial_truth.astype(np.int8)),
        x=_readonly(xs),
        action=_readonly(actions),
        z=_readonly(zs),
        reward=_readonly(rewards),
        belief=_readonly(beliefs),
        entropy=_readonly(entropy),
        truth=_readonly(truth.astype(np.int8)),
        seconds=_readonly(seconds),
        belief_nodes=_readonly(belief_nodes),
        action_nodes=_readonly(action_nodes),
        planner_seconds=in_planner,
        loop_seconds=max(wall - in_planner, 0.0),
        warmup_seconds=warmup_seconds,
    )
