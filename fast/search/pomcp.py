"""POMCP for a belief-dependent reward: UCT over the belief MDP (Silver & Veness 2010).

Assumptions:
* Particle POMCP scores a step from one sampled state, but R(b, a) = I(Y'; Z' | a)
  is a function of the belief, not of a state.  So each tree node holds the exact
  factored belief (fast/model/belief.py): a node is reached by an action-observation
  history, and its belief is tau(b, a, z) applied along it.
* Each step is scored by the exact R(b, a) (fast/model/information.py).  Its expectation
  over z equals that of the entropy-difference estimator H(b_pred) - H(b') (eq. 2
  with the sampled z), which is the same quantity with sampling noise; MI has none.
* Rewards are in nats, 0 <= R <= ln 2 per step, so a return over h steps is at
  most ln 2 (1 - gamma^h) / (1 - gamma) (3.7 nats at T = 6, gamma = 0.95).  The
  exploration constant c is in nats too; its default 1 is of the order of that
  range at the paper's horizons.

One simulation from the root: at a belief node, choose an action by UCB1 —
untried actions first, in index order, then argmax_a Q(b, a) + c sqrt(ln N(b) /
N(b, a)) with c = ``exploration`` (nats; ties to the lowest index) — sample
z ~ p(z | b, a) with the next uniform u (z = 1 iff u (p0 + p1) < p1), move to
tau(b, a, z), add R(b, a).  The first (action node, z) not in the tree gets one
new belief node (one per simulation), and the return from it to depth T is
estimated by a rollout (``random``: uniform over A(x); ``greedy``: pi_G, fast/search/bounds.py).
The discounted returns are backed up along the path: N(b) and N(b, a) count
visits, Q(b, a) is the mean return.  The recommendation is the root action with
the highest mean Q (ties to the lowest index), its value that mean.

Randomness: the caller's ``np.random.Generator`` draws, per simulation, 2T
uniforms (one for z and one for the rollout action at each step), in batches;
the stream does not depend on the batch size, so one seed gives one tree.

Checked: with 10^5 simulations the recommendation is within 1e-3 of V* on at least
95% of 48 small instances (tests/test_fast_pomcp.py::
test_recommendations_are_near_optimal_with_many_simulations); one seed gives one
tree (test_the_same_seed_gives_the_same_tree_and_action).

The tree is flat arrays (as BasicPOMCP's POMCPTree): belief node k has the
action nodes k * D + j (j-th action of A(x_k)), and ``child[k * D + j, z]`` is the
(action node, z) -> belief node lookup.  Counts (fast/search/exhaustive.py convention):
belief nodes = the tree's nodes, action nodes = those visited at least once.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, NamedTuple

import networkx as nx
import numpy as np
from numba import njit

from mabsense.fast.model.belief import LazyBelief, likelihoods, posterior, touch
from mabsense.fast.model.information import TIE_TOLERANCE, fill_memo, memo_lookup, root_belief
from mabsense.fast.search.decision import Decision

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = ["SearchTree", "decision", "search", "tree_graph"]

#: Simulations per numba call (the random stream does not depend on it).
BATCH = 4096


class SearchTree(NamedTuple):
    """The flat POMCP tree.  Belief nodes: cell x, depth, parent action node,
    observation z, p(z | b, a), visits N(b).  Action nodes (k * D + j): visits
    N(b, a), mean return Q(b, a), R(b, a) and s = p(y'_a = 1 | a, b) once known,
    children per z.  ``size`` = [belief nodes used]."""

    x: np.ndarray
    depth: np.ndarray
    parent: np.ndarray
    observation: np.ndarray
    probability: np.ndarray
    visits: np.ndarray
    action_visits: np.ndarray
    action_value: np.ndarray
    action_reward: np.ndarray
    action_s: np.ndarray
    child: np.ndarray
    size: np.ndarray


def new_tree(capacity: int, width: int, x0: int) -> SearchTree:
    """An empty tree for ``capacity`` belief nodes, with the root in cell x0."""
    tree = SearchTree(
        x=np.full(capacity, -1, dtype=np.int64),
        depth=np.zeros(capacity, dtype=np.int64),
        parent=np.full(capacity, -1, dtype=np.int64),
        observation=np.full(capacity, -1, dtype=np.int64),
        probability=np.ones(capacity),
        visits=np.zeros(capacity, dtype=np.int64),
        action_visits=np.zeros(capacity * width, dtype=np.int64),
        action_value=np.zeros(capacity * width),
        action_reward=np.full(capacity * width, np.nan),
        action_s=np.full(capacity * width, np.nan),
        child=np.full((capacity * width, 2), -1, dtype=np.int64),
        size=np.ones(1, dtype=np.int64),
    )
    tree.x[0] = x0
    return tree


@njit(cache=True)
def _simulate(
    b: LazyBelief,
    tree: SearchTree,
    uniforms: np.ndarray,
    exploration: float,
    greedy_rollout: bool,
) -> None:
    """Run one simulation per row of ``uniforms`` (module docstring) on ``tree``."""
    node_x, visits, size = tree.x, tree.visits, tree.size
    action_visits, action_value = tree.action_visits, tree.action_value
    action_reward, action_s, children = tree.action_reward, tree.action_s, tree.child
    horizon, width = b.horizon, b.actions.shape[1]
    rewards = np.zeros(horizon)
    path_action = np.zeros(horizon, dtype=np.int64)
    path_node = np.zeros(horizon + 1, dtype=np.int64)
    for sim in range(uniforms.shape[0]):
        u = uniforms[sim]
        for k in range(b.meta[0]):  # back to the root belief
            c = b.path[k]
            b.p[c], b.t[c], b.version[c] = b.root_p[c], 0, 0
        b.meta[0] = 0
        node, d, tail = 0, 0, 0.0
        while d < horizon:
            # -- UCB1 at a tree node: untried first, then Q + c sqrt(ln N / n) --
            x, base = node_x[node], node * width
            j = -1
            for i in range(b.n_actions[x]):
                if action_visits[base + i] == 0:
                    j = i
                    break
            if j < 0:
                log_n, best = math.log(visits[node]), -np.inf
                for i in range(b.n_actions[x]):
                    n_i = action_visits[base + i]
                    score = action_value[base + i] + exploration * math.sqrt(log_n / n_i)
                    if score > best:
                        j, best = i, score
            act, a = base + j, b.actions[x, j]
            if math.isnan(action_s[act]):  # first visit: R(b, a) of this action node
                s, r, found = memo_lookup(b, a, d)
                if not found:
                    s, r = fill_memo(b, a, d)
                action_s[act], action_reward[act] = s, r
            s = action_s[act]
            pz0, pz1 = likelihoods(b, s)
            z = 1 if u[2 * d] * (pz0 + pz1) < pz1 else 0
            eta = pz1 if z == 1 else pz0
            touch(b, a, posterior(b, s, z, eta), d + 1)
            rewards[d], path_action[d] = action_reward[act], act
            child = children[act, z]
            d += 1
            if child < 0:  # expand one new belief node, then roll out from it
                child = size[0]
                size[0] += 1
                node_x[child], tree.depth[child], tree.parent[child] = a, d, act
                tree.observation[child], tree.probability[child] = z, eta
                children[act, z] = child
                path_node[d] = child
                tail = _rollout(b, a, d, u, greedy_rollout)
                break
            node = child
            path_node[d] = node
        # -- back up the discounted return along the path ------------------------
        visits[path_node[d]] += 1
        ret = tail
        for k in range(d - 1, -1, -1):
            ret = rewards[k] + b.gamma * ret
            act = path_action[k]
            action_visits[act] += 1
            action_value[act] += (ret - action_value[act]) / action_visits[act]
            visits[path_node[k]] += 1


@njit(cache=True)
def _rollout(b: LazyBelief, x: int, d: int, u: np.ndarray, greedy: bool) -> float:
    """Sum of gamma^k R from depth d to T under the rollout policy (touches b)."""
    total, discount = 0.0, 1.0
    for k in range(d, b.horizon):
        n = b.n_actions[x]
        lo, hi = 0, n
        if not greedy:  # a uniform action: only its reward is needed
            lo = min(int(u[2 * k + 1] * n), n - 1)
            hi = lo + 1
        a, s, r = -1, 0.0, -np.inf
        for j in range(lo, hi):
            c = b.actions[x, j]
            sc, rc, found = memo_lookup(b, c, k)
            if not found:
                sc, rc = fill_memo(b, c, k)
            if rc > r + TIE_TOLERANCE:
                a, s, r = c, sc, rc
        total += discount * r
        discount *= b.gamma
        if k + 1 < b.horizon:
            pz0, pz1 = likelihoods(b, s)
            z = 1 if u[2 * k] * (pz0 + pz1) < pz1 else 0
            touch(b, a, posterior(b, s, z, pz1 if z == 1 else pz0), k + 1)
        x = a
    return total


def search(
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    simulations: int,
    exploration: float,
    greedy_rollout: bool,
    rng: np.random.Generator,
) -> SearchTree:
    """Run ``simulations`` simulations from ``belief`` (inputs already checked)."""
    model = problem.search_model(horizon)
    b = root_belief(model, np.array(belief.p))
    tree = new_tree(simulations + 1, model.actions.shape[1], belief.x)
    done = 0
    while done < simulations:
        batch = min(BATCH, simulations - done)
        _simulate(b, tree, rng.random((batch, 2 * horizon)), exploration, greedy_rollout)
        done += batch
    return tree


def root_statistics(tree: SearchTree, actions: tuple[int, ...]) -> dict[int, tuple[int, float]]:
    """(N(b_0, a), Q(b_0, a)) of the root actions visited at least once."""
    return {
        a: (int(tree.action_visits[j]), float(tree.action_value[j]))
        for j, a in enumerate(actions)
        if tree.action_visits[j] > 0
    }


def recommend(stats: dict[int, tuple[int, float]]) -> int:
    """The root action with the highest mean Q, ties to the lowest index."""
    best = None
    for a in sorted(stats):
        if best is None or stats[a][1] > stats[best][1]:
            best = a
    return best


def action_nodes(tree: SearchTree) -> int:
    """Action nodes visited at least once."""
    return int(np.count_nonzero(tree.action_visits))


def tree_graph(tree: SearchTree, problem: FactoredProblem) -> nx.DiGraph:
    """The POMCP tree as a DiGraph (fast/search/tree.py attributes, plus ``visits``).

    Belief node k keeps id k; its ``value`` is max_a Q(b, a) over visited actions
    (the tree's estimate of V); action nodes follow, with ``value`` = Q(b, a),
    ``reward`` = R(b, a) and ``visits`` = N(b, a).
    """
    size = int(tree.size[0])
    width = problem.actions.shape[1]
    g = nx.DiGraph()
    for k in range(size):
        attrs: dict[str, object] = {
            "kind": "belief",
            "depth": int(tree.depth[k]),
            "x": int(tree.x[k]),
            "visits": int(tree.visits[k]),
        }
        if k > 0:
            attrs.update(
                action=int(tree.x[k]),
                observation=int(tree.observation[k]),
                probability=float(tree.probability[k]),
            )
        g.add_node(k, **attrs)
    next_id = size
    for k in range(size):
        values = []
        for j, a in enumerate(problem.action_set(int(tree.x[k]))):
            act = k * width + j
            if tree.action_visits[act] == 0:
                continue
            q = float(tree.action_value[act])
            values.append(q)
            g.add_node(
                next_id,
                kind="action",
                depth=int(tree.depth[k]),
                action=a,
                pruned=False,
                visits=int(tree.action_visits[act]),
                value=q,
                reward=float(tree.action_reward[act]),
            )
            g.add_edge(k, next_id)
            for child in tree.child[act]:
                if child >= 0:
                    g.add_edge(next_id, int(child))
            next_id += 1
        if values:
            g.nodes[k]["value"] = max(values)
    return g


def decision(
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    *,
    simulations: int,
    exploration: float,
    rollout: str,
    rng: np.random.Generator,
    tree: bool,
) -> Decision:
    """POMCP's Decision at ``belief`` (``POMCP.search``; inputs checked by ``plan``): the
    recommended root action and its mean return; ``rollout`` "random" or "greedy"."""
    start = time.perf_counter()
    searched = search(
        problem, belief, horizon, simulations, float(exploration), rollout == "greedy", rng
    )
    seconds = time.perf_counter() - start
    stats = root_statistics(searched, problem.action_set(belief.x))
    action = recommend(stats)
    return Decision(
        action=action,
        value=stats[action][1],
        q_values={a: q for a, (_, q) in stats.items()},
        belief_nodes=int(searched.size[0]),
        action_nodes=action_nodes(searched),
        seconds=seconds,
        tree=tree_graph(searched, problem) if tree else None,
        stats={
            "simulations": simulations,
            "simulations_per_second": simulations / seconds,
            "visits": {a: n for a, (n, _) in stats.items()},
        },
    )
