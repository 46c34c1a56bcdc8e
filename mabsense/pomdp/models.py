"""A monitoring problem as pomdp-py models, so that pomdp-py's POUCT and POMCP run on it.

Reading.  pomdp-py's ``RewardModel`` scores (s, a, s') with s a state of the world, but
the reward of eq. (2), R(b, a) = I(Y'; Z' | a), is a function of the belief b: no reward
on the hidden state y expresses it (the expectation of a state reward is linear in b, the
mutual information is not).  The faithful reading is the belief MDP of eq. (3), which is
also what mabsense's own POMCP searches (UCT over the belief MDP, fast/search/pomcp.py):
the pomdp-py *state* is the factored belief, with nothing hidden in it,

    s = (b, z, h):  b = (x, marginals) the belief, z the reading that led to it
                    (None at the root), h the decisions left;

* transition: z ~ p(z | b, a) (``mabsense.successors``) and s' = (tau(b, a, z), z, h - 1),
  the Bayes filter of eq. (1); at h = 0 the state is absorbing;
* observation: o = z of s', with probability 1 (the reading is what the agent sees);
* reward: R(s, a, s') = R(b, a) (``mabsense.mutual_information``, nats) while h > 0, 0
  at h = 0; or, with ``reward="entropy"``, the realised entropy reduction of the sensed
  cell, H(Y'_a) - H(Y'_a | z), whose expectation over z is R(b, a) (mabsense/gym/env.py);
* policy: the valid actions of s are A(x) (:class:`Sense`, one per cell), and the rollout
  is uniform over A(x) (or the greedy pi_G), drawn from the models' own Generator.

The decisions left h make the search the T-step problem of eq. (3) exactly, whatever
POUCT's ``max_depth`` (give it at least T): pomdp-py counts depth from 0 and can take one
step more than ``max_depth`` on its deepest paths, and at h = 0 every step is worth 0.
The agent's belief over s is a point mass, ``Particles([s])`` (POMCP needs particles;
POUCT samples any distribution): b already is the agent's knowledge.

The environment (:func:`make_environment`) holds the hidden truth y beside s
(:class:`WorldState`): its transition moves y by eq. (11), draws z by eq. (12) from the
new y'_a (``mabsense.interop.cells``) and updates b with that z, as the Gymnasium
environment and the closed loop do.  So pomdp-py's usual loop runs unchanged:

    action = planner.plan(agent)
    reward = env.state_transition(action, execute=True)
    observation = env.provide_observation(agent.observation_model, action)
    update_agent(agent, action, observation)      # history; b <- tau(b, a, z), h <- h - 1
    planner.update(agent, action, observation)    # the tree's subtree

which plays the T-step mission of eq. (3).  POUCT leaves the belief to the caller
(:func:`update_agent`); for POMCP pomdp-py's own ``agent.update_history`` then
``planner.update`` suffice (it sets the same point mass from its particles).
:func:`replan` instead sets the agent's belief to the new b with h = T again and drops
the tree (receding horizon, as the closed loop).  POMCP raises "Particle deprivation"
when the real z was never simulated after the real action; :func:`replan` then goes on.

Randomness: every draw comes from the ``np.random.Generator`` given to the constructors
(z in the models, rollout actions, the truth); pomdp-py's ``Particles.random`` uses
Python's ``random`` module, but only to pick among identical particles.  pomdp-py keeps
rewards, values and the discount as C floats (float32): the rewards it passes on, its Q
estimates and gamma are rounded to about 7 digits.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np
import pomdp_py

import mabsense
from mabsense.fast.model.belief import Belief
from mabsense.fast.model.problem import FactoredProblem
from mabsense.interop import cells

__all__ = [
    "REWARDS",
    "ROLLOUTS",
    "BeliefState",
    "BeliefTransition",
    "CellPolicy",
    "InformationReward",
    "Reading",
    "ReadingModel",
    "Sense",
    "TruthTransition",
    "WorldState",
    "make_agent",
    "make_environment",
    "replan",
    "root_values",
    "update_agent",
]

REWARDS = ("information", "entropy")
ROLLOUTS = ("random", "greedy")
#: (state, action) expansions kept per model (successors and rewards), least recent out.
CACHE_SIZE = 1 << 16


class Sense(pomdp_py.Action):
    """Action a: move to cell ``cell`` and sense Y_a."""

    def __init__(self, cell: int) -> None:
        self.cell = int(cell)

    def __hash__(self) -> int:
        return self.cell

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sense) and other.cell == self.cell

    def __repr__(self) -> str:
        return f"Sense({self.cell})"


class Reading(pomdp_py.Observation):
    """Observation z, the sensor's reading."""

    def __init__(self, z: int) -> None:
        self.z = int(z)

    def __hash__(self) -> int:
        return self.z

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Reading) and other.z == self.z

    def __repr__(self) -> str:
        return f"Reading({self.z})"


class BeliefState(pomdp_py.State):
    """s = (b, z, h) of the belief MDP (module docstring); equal when b, z and h are."""

    def __init__(self, belief: Belief, z: int | None, steps_left: int) -> None:
        self.belief = belief
        self.z = z
        self.steps_left = int(steps_left)
        self._key = (belief.x, belief.p.tobytes(), z, self.steps_left)
        self._hash = hash(self._key)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return isinstance(other, BeliefState) and other._key == self._key

    def __repr__(self) -> str:
        return f"BeliefState({self.belief!r}, z={self.z}, steps_left={self.steps_left})"


class WorldState(BeliefState):
    """The environment's state: b, z and the hidden truth y (never shown to the agent).

    The environment does not count decisions (its missions have no horizon), so its
    ``steps_left`` is always 0 and its reward model is not the finite-horizon one.
    """

    def __init__(self, belief: Belief, z: int | None, truth: np.ndarray) -> None:
        super().__init__(belief, z, 0)
        self.truth = np.array(truth)
        self.truth.flags.writeable = False


@dataclass(frozen=True)
class _Expansion:
    """What a (state, action) pair leads to: R(b, a), the children and their p(z | b, a)."""

    reward: float
    predicted_entropy: float
    children: tuple[BeliefState, ...]
    cumulative: tuple[float, ...]


class _Expander:
    """Cached expansions of one problem (``CACHE_SIZE`` pairs, least recently used out)."""

    def __init__(self, problem: FactoredProblem) -> None:
        self.problem = problem
        self.model = cells.cell_model(problem)
        self.allowed = [frozenset(problem.action_set(x)) for x in range(problem.cells)]
        self._cached = functools.lru_cache(maxsize=CACHE_SIZE)(self._expand)

    def cell(self, state: BeliefState, action: object) -> int:
        """The cell of ``action``; ValueError unless it is a :class:`Sense` of A(x)."""
        if not isinstance(action, Sense):
            raise ValueError(f"action: expected a Sense, got {action!r}")
        x = state.belief.x
        if action.cell not in self.allowed[x]:
            allowed = self.problem.action_set(x)
            raise ValueError(f"action {action.cell} is not in A(x) = {allowed} for x = {x}")
        return action.cell

    def expand(self, state: BeliefState, action: object) -> _Expansion:
        """The expansion of (state, action), checked by :meth:`cell`."""
        return self._cached(state, self.cell(state, action))

    def _expand(self, state: BeliefState, cell: int) -> _Expansion:
        b = state.belief
        children = mabsense.successors(self.problem, b, cell)
        predicted = cells.predict(self.model, cells.marginals(b), cell)[cell]
        return _Expansion(
            reward=mabsense.mutual_information(self.problem, b, cell),
            predicted_entropy=float(cells.entropy(predicted)),
            children=tuple(BeliefState(c, z, state.steps_left - 1) for z, _, c in children),
            cumulative=tuple(itertools.accumulate(eta for _, eta, _ in children)),
        )


def _pick(expansion: _Expansion, rng: np.random.Generator) -> int:
    """The index of the child drawn with one uniform (u times the total, so rounding of
    the probabilities' sum cannot leave u above it)."""
    u = rng.random() * expansion.cumulative[-1]
    last = len(expansion.cumulative) - 1
    return next((k for k, c in enumerate(expansion.cumulative) if u < c), last)


class BeliefTransition(pomdp_py.TransitionModel):
    """T(s' | s, a) of the belief MDP: z ~ p(z | b, a), s' = (tau(b, a, z), z, h - 1)."""

    def __init__(self, expander: _Expander, rng: np.random.Generator) -> None:
        self.expander = expander
        self.rng = rng

    def sample(self, state: BeliefState, action: Sense) -> BeliefState:
        """One successor; the state itself at h = 0.  ValueError for an action that is not
        a Sense of A(x)."""
        if state.steps_left <= 0:
            self.expander.cell(state, action)
            return state
        e = self.expander.expand(state, action)
        return e.children[_pick(e, self.rng)]

    def probability(self, next_state: BeliefState, state: BeliefState, action: Sense) -> float:
        """p(z | b, a) when ``next_state`` is tau(b, a, z) with h - 1, else 0."""
        if state.steps_left <= 0:
            self.expander.cell(state, action)
            return float(next_state == state)
        e = self.expander.expand(state, action)
        low = 0.0
        for child, high in zip(e.children, e.cumulative, strict=True):
            if child == next_state:
                return high - low
            low = high
        return 0.0


class ReadingModel(pomdp_py.ObservationModel):
    """O(o | s', a) = 1 iff o is the reading z of s' (module docstring)."""

    def __init__(self, observations: int) -> None:
        self.observations = observations

    def sample(self, next_state: BeliefState, action: Sense) -> Reading | None:
        """The reading of ``next_state`` (None for the root state, which has none)."""
        return None if next_state.z is None else Reading(next_state.z)

    def probability(self, observation: Reading, next_state: BeliefState, action: Sense) -> float:
        return float(observation == self.sample(next_state, action))

    def get_all_observations(self) -> list[Reading]:
        return [Reading(z) for z in range(self.observations)]


class InformationReward(pomdp_py.RewardModel):
    """R(s, a, s') = R(b, a) of eq. (2), or the realised entropy reduction.

    ``finite`` (the agent's models): 0 once no decisions are left (h = 0); the
    environment's model has ``finite=False`` and scores every step.
    """

    def __init__(
        self, expander: _Expander, kind: str = "information", *, finite: bool = True
    ) -> None:
        if kind not in REWARDS:
            raise ValueError(f"reward: expected one of {list(REWARDS)}, got {kind!r}")
        self.expander = expander
        self.kind = kind
        self.finite = finite

    def sample(self, state: BeliefState, action: Sense, next_state: BeliefState) -> float:
        """The step's reward (class docstring); ValueError for an action that is not a
        Sense of A(x)."""
        if self.finite and state.steps_left <= 0:
            self.expander.cell(state, action)
            return 0.0
        e = self.expander.expand(state, action)
        if self.kind == "information":
            return e.reward
        after = cells.marginals(next_state.belief)[action.cell]
        return e.predicted_entropy - float(cells.entropy(after))


class CellPolicy(pomdp_py.RolloutPolicy):
    """A(x) as the valid actions, and the rollout policy (uniform over A(x), or pi_G)."""

    def __init__(self, problem: FactoredProblem, rng: np.random.Generator, rollout: str) -> None:
        if rollout not in ROLLOUTS:
            raise ValueError(f"rollout: expected one of {list(ROLLOUTS)}, got {rollout!r}")
        self.problem = problem
        self.rng = rng
        self.greedy = rollout == "greedy"
        self._actions = [
            tuple(Sense(a) for a in problem.action_set(x)) for x in range(problem.cells)
        ]

    def get_all_actions(
        self, state: BeliefState | None = None, history: tuple | None = None
    ) -> list[Sense]:
        """A(x) of ``state``; every cell without a state."""
        if state is None:
            return [Sense(a) for a in range(self.problem.cells)]
        return list(self._actions[state.belief.x])

    def rollout(self, state: BeliefState, history: tuple | None = None) -> Sense:
        """pi_G(b) (ties to the lowest cell) or a uniform draw from A(x)."""
        actions = self._actions[state.belief.x]
        if self.greedy:
            rewards = [
                mabsense.mutual_information(self.problem, state.belief, a.cell) for a in actions
            ]
            return actions[int(np.argmax(rewards))]
        return actions[int(self.rng.integers(len(actions)))]

    def sample(self, state: BeliefState) -> Sense:
        return self.rollout(state)


class TruthTransition(pomdp_py.TransitionModel):
    """The environment's transition: the truth moves (eq. 11), z is drawn from it (eq. 12)
    and the belief is updated with that z (eq. 1)."""

    def __init__(self, problem: FactoredProblem, rng: np.random.Generator) -> None:
        self.problem = problem
        self.model = cells.cell_model(problem)
        self.rng = rng

    def sample(self, state: WorldState, action: Sense) -> WorldState:
        """y' by eq. (11), z by eq. (12) and tau(b, a, z); ValueError for an action that
        is not a Sense of A(x)."""
        allowed = self.problem.action_set(state.belief.x)
        if not isinstance(action, Sense) or action.cell not in allowed:
            raise ValueError(f"action {action!r} is not a Sense of A(x) = {allowed}")
        cell = action.cell
        truth = cells.step_truth(self.model, state.truth, cell, self.rng)
        z = cells.observe(self.model, truth, cell, self.rng)
        belief = mabsense.update(self.problem, state.belief, cell, z)
        return WorldState(belief, z, truth)


def make_agent(
    problem: FactoredProblem,
    horizon: int,
    rng: np.random.Generator,
    *,
    belief: Belief | None = None,
    reward: str = "information",
    rollout: str = "random",
) -> pomdp_py.Agent:
    """A pomdp-py Agent at ``belief`` (default b_0) with ``horizon`` decisions left.

    Its belief is ``Particles([BeliefState(belief, None, horizon)])``; its policy model is
    a :class:`CellPolicy`, which is also the rollout policy to give POUCT and POMCP.
    Raises ValueError for a horizon < 1, a bad reward or rollout name, or a problem that
    is not a FactoredProblem.
    """
    if not isinstance(problem, FactoredProblem):
        raise ValueError(f"problem: expected a FactoredProblem, got {type(problem).__name__}")
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"horizon: expected an integer >= 1, got {horizon!r}")
    belief = problem.initial_belief() if belief is None else belief
    expander = _Expander(problem)
    return pomdp_py.Agent(
        pomdp_py.Particles([BeliefState(belief, None, horizon)]),
        CellPolicy(problem, rng, rollout),
        BeliefTransition(expander, rng),
        ReadingModel(cells.observation_count(problem)),
        InformationReward(expander, reward),
    )


def make_environment(
    problem: FactoredProblem, rng: np.random.Generator, *, reward: str = "information"
) -> pomdp_py.Environment:
    """A pomdp-py Environment at b_0 with a hidden truth y_0 ~ prior drawn from ``rng``
    (:class:`WorldState`, :class:`TruthTransition`); ``reward`` as in :func:`make_agent`."""
    model = cells.cell_model(problem)
    truth = cells.initial_truth(model, rng)
    state = WorldState(problem.initial_belief(), None, truth)
    rewards = InformationReward(_Expander(problem), reward, finite=False)
    return pomdp_py.Environment(state, TruthTransition(problem, rng), rewards)


def _next_state(
    agent: pomdp_py.Agent, action: Sense, observation: Reading, steps_left: int | None
) -> BeliefState:
    (state,) = set(agent.belief.particles)
    problem = agent.transition_model.expander.problem
    belief = mabsense.update(problem, state.belief, action.cell, observation.z)
    left = state.steps_left - 1 if steps_left is None else steps_left
    return BeliefState(belief, observation.z, max(left, 0))


def update_agent(agent: pomdp_py.Agent, action: Sense, observation: Reading) -> None:
    """The T-step mission: b <- tau(b, a, z) with one decision fewer left, and the history.

    Then ``planner.update(agent, action, observation)`` keeps the tree's subtree, as in
    pomdp-py's usual loop (POMCP's update sets the same point mass from its particles).
    """
    state = _next_state(agent, action, observation, None)
    agent.update_history(action, observation)
    agent.set_belief(pomdp_py.Particles([state]))


def replan(agent: pomdp_py.Agent, action: Sense, observation: Reading, horizon: int) -> None:
    """Receding horizon: b <- tau(b, a, z) with ``horizon`` decisions left again, and the
    agent's search tree dropped (call it instead of ``planner.update``: the subtree's
    statistics are for one decision fewer)."""
    state = _next_state(agent, action, observation, horizon)
    agent.update_history(action, observation)
    agent.set_belief(pomdp_py.Particles([state]))
    if hasattr(agent, "tree"):
        agent.tree = None


def root_values(agent: pomdp_py.Agent) -> dict[int, tuple[int, float]]:
    """{cell: (visits, mean return)} of the root actions of the agent's POUCT/POMCP tree."""
    tree = agent.tree
    return {a.cell: (int(q.num_visits), float(q.value)) for a, q in tree.children.items()}
