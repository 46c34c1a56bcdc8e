"""The k-step Lagrangian bound of fast/search/whittle.py on compact arm trees, at any grid size.

Assumptions: a monitoring problem (fast/model/problem.py) with |Z| = 2; the lambda grid of
fast/search/arm.py (``LAMBDAS``, j * 3/4096, j = 0..1024).

The bound is the ``whittle-k`` bound of fast/search/whittle.py and reference/whittle.py
(eqs. L1-L2, valid by notes (i)-(iv) there): at a belief in cell x at depth d with
t = T - d decisions left,

    U_t(b) = min_j B_t(lambda_j),
    B_t(lambda) = lambda sum_{k<t} gamma^k + sum_{c: dist(x, c) <= t} gamma^{e_c} W_c(lambda),

e_c = max(dist(x, c) - 1, 0), W_c cell c's single-arm value over its t - e_c steps after
e_c forced rests, a tie between sensing and resting going to more plays (the arm of
fast/search/arm.py, whose tree, recursion, tie rule and minimiser fast/search/whittle.py
uses too, so the same numbers: tests/test_anytime_arms.py compares them).  What differs
is the storage.
fast/search/whittle.py allocates (3^T - 1) / 2 arm-tree nodes for every cell of the
problem (M (3^T - 1) / 2 <= 4e6: 400 cells fit up to T = 8); here

* only cells within distance T of the decision's cell x0 get a tree (the others are never
  in range), and cell c's tree starts at depth first_c = max(dist(x0, c) - 1, 0), the first
  step the agent can sense it (its rests before that only age its marginal: the tree's
  root holds the lazy state (p_c, age first_c) of fast/model/belief.py), so it has
  (3^(T - first_c) - 1) / 2 nodes;
* in Case 1 (every r_c the identity) a rest leaves the marginal unchanged, so the rest
  child is the same node with one step less: a tree has only the sensing branches
  (2^(T - first_c) - 1 nodes; ``arm.grow`` without rests) and one backward pass gives
  W_k at every node for every k = 1..K steps left, with rest worth gamma W_{k-1} of the
  same node (``arm.arm_pass`` with ``self_rest``), exactly the recursion on the full
  tree, whose rest child holds the same belief (tests/test_arm.py
  ``test_compact_case1_tree_equals_the_full_tree``).

From the centre of the 20 x 20 grid at T = 10 that is 3.0e5 nodes in Case 2 and 1.7e4 in
Case 1, instead of 1.2e7 (:func:`arm_tree_nodes`).  A cell untouched since the root is at
its tree root (Case 1) or at the node reached by rests (Case 2); a cell sensed on the path
is at the node its observations lead to (:func:`sense_arm`, which the search calls where it
touches the lazy belief).
Values (W, N) of (node, steps, j) are cached in a direct-mapped table stamped per
decision; the sum over the untouched cells in range of (x, t) is cached per j too
(``agg``), so a belief pays for the cells its path changed only.  The minimum over j is
``arm.grid_minimum`` (B is convex: the sign change of the subgradient, from a warm start)
over :func:`_point`, the minimiser of fast/search/whittle.py.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, types
from numba.experimental import structref

from mabsense.fast.model.belief import (
    LazyBelief,
    likelihoods,
    posterior,
    touch,
    untouch,
)
from mabsense.fast.search.arm import (
    ARM_FIELDS,
    CH_REST,
    LAMBDAS,
    arm_arrays,
    arm_pass,
    grid_index_below,
    grid_minimum,
    grow,
    keep_largest,
    register_bound_point,
)

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = [
    "ArmState",
    "arm_bound",
    "arm_row",
    "arm_state",
    "arm_tree_nodes",
    "check_trees",
    "empty_arm_state",
    "reset_arm",
    "restore_arm",
    "sense_arm",
    "uses_compact_trees",
]

#: Size (nodes) of fast/search/whittle.py's arm trees, M (3^T - 1) / 2, above which the
#: planners of issue 13 compute ``whittle-k`` here instead (the same values; whittle.py
#: refuses above 4e6, and allocates them all).
COMPACT_ABOVE = 1_000_000
#: Where the planners of issue 13 compute ``whittle-k``: "auto" (here above COMPACT_ABOVE),
#: "whittle" (fast/search/whittle.py) or "compact" (here).
TREES = ("auto", "whittle", "compact")
#: Log2 of the entries of the (node, steps, j) and (x, t, j) caches.
CACHE_BITS = 18
#: Slots of ``meta``: decision stamp, touched rows listed.
M_DECISION, M_TOUCHED = 0, 1

#: Fields of an ArmState (see the class docstring): the arm trees' (arm.ARM_FIELDS),
#: then the bound's.
ARMS_FIELDS = (
    *ARM_FIELDS,
    "lam",
    "total",
    "gpow",
    "dist",
    "reach_list",
    "reach_size",
    "cell_root",
    "node",
    "key",
    "value",
    "agg_key",
    "agg_value",
    "last_j",
    "touched",
    "meta",
)


@structref.register
class ArmStateType(types.StructRef):
    """The numba type of :class:`ArmState`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class ArmState(structref.StructRefProxy):
    """Compact arm trees and caches of the k-step Lagrangian bound (module docstring).

    Model: ``horizon`` T, ``gamma``, ``lam`` (the grid), ``total[t]`` = sum_{k<t} gamma^k,
    ``gpow[e]`` = gamma^e, ``dist`` (the SearchModel's graph distance, T + 1 beyond T), the
    reach tables, noise and chains of the SearchModel.  Trees (the layout of
    fast/search/arm.py, without rests in Case 1: ``self_rest`` = the problem is
    stationary): ``depth``, ``reward`` R, ``eta`` p(z), ``child`` (rest, z = 0, z = 1),
    ``end``; ``scratch`` the backward pass (every k in Case 1), ``stack_*`` the growth
    stack (and :func:`_guess`'s list); ``cell_root[c]`` (-1: no tree), ``node[c]`` the
    node of the cell's current version in a search.  Caches: ``key``/``value`` ((node,
    steps, j) -> W, N) and ``agg_key``/``agg_value`` ((x, t, j) -> sums), keys tagged
    with the decision stamp; ``last_j[x, t]`` the warm starts; ``touched`` (cell, node,
    depth D, e) of the belief being bounded; ``meta`` M_* slots.
    """


structref.define_proxy(ArmState, ArmStateType, list(ARMS_FIELDS))


@njit(cache=True)
def _make_state(fields: tuple) -> ArmState:
    """The ArmState of ``fields`` (ARMS_FIELDS order), built in a cached kernel: no process
    compiles the proxy's constructor (fast/model/belief.py, start-up)."""
    return ArmState(*fields)


def arm_tree_nodes(dist_from_x0: np.ndarray, horizon: int, stationary: bool) -> int:
    """Nodes of the compact trees of the cells at these distances from x0 (module docstring)."""
    total = 0
    for dist in dist_from_x0:
        if dist <= horizon:
            steps = horizon - max(int(dist) - 1, 0)
            total += (1 << steps) - 1 if stationary else (3**steps - 1) // 2
    return total


def _new_state(
    problem: FactoredProblem, horizon: int, capacity: int, first_depth: int, cache_bits: int
) -> ArmState:
    """Room for ``capacity`` nodes, trees from depth ``first_depth`` on, 2^cache_bits entries."""
    model = problem.search_model(horizon)
    m = problem.cells
    powers = problem.gamma ** np.arange(horizon + 1, dtype=np.float64)
    size = 1 << cache_bits
    steps = horizon - max(first_depth, 0)
    scratch_rows = (1 << steps) if problem.stationary else (3**steps - 1) // 2
    fields = arm_arrays(model, capacity, scratch_rows, problem.stationary, horizon)
    fields.update(
        lam=np.array(LAMBDAS),
        total=np.concatenate(([0.0], np.cumsum(powers[:horizon]))),
        gpow=powers,
        dist=model.dist,
        reach_list=model.reach_list,
        reach_size=model.reach_size,
        cell_root=np.full(m, -1, dtype=np.int64),
        node=np.full(m, -1, dtype=np.int64),
        key=np.full(size, -1, dtype=np.int64),
        value=np.zeros((size, 2)),
        agg_key=np.full(size, -1, dtype=np.int64),
        agg_value=np.zeros((size, 2)),
        last_j=np.full((m, horizon + 1), -1, dtype=np.int64),
        touched=np.zeros((horizon + 2, 4), dtype=np.int64),
        meta=np.zeros(2, dtype=np.int64),
    )
    return _make_state(tuple(fields[name] for name in ARMS_FIELDS))


@njit(cache=True)
def _prepare(s: ArmState, p: np.ndarray, x0: int) -> None:
    """Start a decision at marginals p in cell x0: new stamp, trees, warm starts."""
    s.meta[M_DECISION] += 1
    n = 0
    for c in range(p.shape[0]):
        s.cell_root[c], s.node[c] = -1, -1
        if s.dist[x0, c] <= s.horizon:
            first = max(s.dist[x0, c] - 1, 0)
            s.cell_root[c] = s.node[c] = n
            n = grow(s, c, p[c], first, first, first, not s.self_rest, n)
    s.last_j[:, :] = -1


@njit(cache=True, inline="always")
def _slot(key: int, size: int) -> int:
    """The cache entry of ``key`` (a multiplicative hash; ``size`` a power of 2)."""
    return ((key * 0x9E3779B97F4A7C1) >> 17) & (size - 1)


@njit(cache=True, inline="always")
def _value_key(s: ArmState, node: int, steps: int, j: int) -> int:
    return ((s.meta[M_DECISION] * s.depth.shape[0] + node) * (s.horizon + 1) + steps) * 1025 + j


@njit(cache=True)
def _arm_value(s: ArmState, node: int, steps: int, j: int) -> tuple[float, float]:
    """(W, N) of the arm at ``node`` with ``steps`` left at lambda_j (cached; a Case 1 pass
    stores every number of steps it computed)."""
    key = _value_key(s, node, steps, j)
    h = _slot(key, s.key.shape[0])
    if s.key[h] == key:
        return s.value[h, 0], s.value[h, 1]
    arm_pass(s, node, s.lam[j])
    if s.self_rest:
        for k in range(1, s.horizon - s.depth[node] + 1):
            kk = _value_key(s, node, k, j)
            hk = _slot(kk, s.key.shape[0])
            s.key[hk], s.value[hk, 0], s.value[hk, 1] = kk, s.scratch[0, k, 0], s.scratch[0, k, 1]
        return s.scratch[0, steps, 0], s.scratch[0, steps, 1]
    w, n = s.scratch[0, 0, 0], s.scratch[0, 0, 1]
    s.key[h], s.value[h, 0], s.value[h, 1] = key, w, n
    return w, n


@njit(cache=True, inline="always")
def _node_at(s: ArmState, node: int, depth: int) -> int:
    """The node of the same version at ``depth`` (Case 2: follow rests; Case 1: itself)."""
    if s.self_rest:
        return node
    while s.depth[node] < depth:
        node = s.child[node, CH_REST]
    return node


@njit(cache=True)
def _agg(s: ArmState, x: int, t: int, j: int) -> tuple[float, float]:
    """sum over the cells in range of (x, t) of gamma^{e_c} (W_c, N_c) at their root versions."""
    d = s.horizon - t
    key = ((s.meta[M_DECISION] * (s.dist.shape[0]) + x) * (s.horizon + 1) + t) * 1025 + j
    h = _slot(key, s.agg_key.shape[0])
    if s.agg_key[h] == key:
        return s.agg_value[h, 0], s.agg_value[h, 1]
    w, n = 0.0, 0.0
    for i in range(s.reach_size[x, t]):
        c = s.reach_list[x, t, i]
        e = max(s.dist[x, c] - 1, 0)
        cw, cn = _arm_value(s, _node_at(s, s.cell_root[c], d + e), t - e, j)
        w += s.gpow[e] * cw
        n += s.gpow[e] * cn
    s.agg_key[h], s.agg_value[h, 0], s.agg_value[h, 1] = key, w, n
    return w, n


@njit(cache=True)
def _list_touched(s: ArmState, b: LazyBelief, x: int, d: int, t: int) -> None:
    """``touched`` = the cells changed on b's path that are in range of (x, t)."""
    count = 0
    for k in range(b.meta[0]):
        c = b.path[k]
        if b.t[c] != k + 1 or s.dist[x, c] > t:
            continue
        e = max(s.dist[x, c] - 1, 0)
        s.touched[count, 0], s.touched[count, 1] = c, _node_at(s, s.node[c], d + e)
        s.touched[count, 2], s.touched[count, 3] = d + e, e
        count += 1
    s.meta[M_TOUCHED] = count


@njit(cache=True)
def _point(s: ArmState, x: int, t: int, j: int) -> tuple[float, float]:
    """(B_t(lambda_j), its subgradient) at the belief of ``touched`` in cell x, t left."""
    w, n = _agg(s, x, t, j)
    value, slope = s.lam[j] * s.total[t] + w, s.total[t] - n
    for i in range(s.meta[M_TOUCHED]):
        c, node, dd, e = s.touched[i, 0], s.touched[i, 1], s.touched[i, 2], s.touched[i, 3]
        cw, cn = _arm_value(s, node, t - e, j)
        rw, rn = _arm_value(s, _node_at(s, s.cell_root[c], dd), t - e, j)
        value += s.gpow[e] * (cw - rw)
        slope -= s.gpow[e] * (cn - rn)
    return value, slope


register_bound_point(ArmStateType, _point)


@njit(cache=True)
def _minimum(s: ArmState, x: int, t: int, start: int) -> tuple[float, int]:
    """(min_j B_t(lambda_j), j): the grid minimum (``arm.grid_minimum`` over :func:`_point`)."""
    return grid_minimum(s, x, t, start)


@njit(cache=True)
def _guess(s: ArmState, x: int, d: int, t: int) -> int:
    """A warm start: the grid point below the t-th largest first-sensing reward R_c (at
    depth d + e_c) of the cells in range (``arm.grid_index_below``)."""
    top = s.stack_f  # column 0: the t largest rewards, decreasing
    for k in range(t):
        top[k, 0] = -1.0
    for i in range(s.reach_size[x, t]):
        c = s.reach_list[x, t, i]
        e = max(s.dist[x, c] - 1, 0)
        keep_largest(top, t, s.reward[_node_at(s, s.node[c], d + e)])
    return grid_index_below(top[t - 1, 0], s.lam[1], s.lam.shape[0] - 1)


@njit(cache=True)
def belief_bound(s: ArmState, b: LazyBelief, x: int, d: int) -> float:
    """U_t(b) (module docstring) at the lazy belief b in cell x at depth d, t = T - d >= 1."""
    t = s.horizon - d
    _list_touched(s, b, x, d, t)
    start = s.last_j[x, t]
    if start < 0:
        start = _guess(s, x, d, t)
    value, j = _minimum(s, x, t, start)
    s.last_j[x, t] = j
    return value


@njit(cache=True)
def sense_arm(s: ArmState, a: int, d: int, z: int) -> int:
    """Move cell a's node to its posterior after sensing at depth d and seeing z; returns
    the old node (for :func:`restore_arm`)."""
    old = s.node[a]
    s.node[a] = s.child[_node_at(s, old, d), 1 + z]
    return old


@njit(cache=True)
def restore_arm(s: ArmState, a: int, old: int) -> None:
    """Undo :func:`sense_arm`."""
    s.node[a] = old


@njit(cache=True)
def reset_arm(s: ArmState, c: int) -> None:
    """Cell c back to its root version."""
    s.node[c] = s.cell_root[c]


_STATES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def arm_state(problem: FactoredProblem, belief: Belief, horizon: int) -> ArmState:
    """The state of one decision at ``belief`` (depth 0) for ``horizon`` decisions.

    Reuses the problem's state for ``horizon`` when its trees are large enough (caches are
    stamped per decision, so nothing is cleared).
    """
    dist = problem.search_model(horizon).dist[belief.x]
    needed = arm_tree_nodes(dist, horizon, problem.stationary)
    states = _STATES.setdefault(problem, {})
    s = states.get(horizon)
    if s is None or _capacity(s) < needed:
        s = states[horizon] = _new_state(problem, horizon, max(needed, 1), 0, CACHE_BITS)
    _prepare(s, np.ascontiguousarray(belief.p, dtype=np.float64), belief.x)
    return s


def empty_arm_state(problem: FactoredProblem, horizon: int) -> ArmState:
    """A state with no trees (for searches that use another bound)."""
    states = _STATES.setdefault(problem, {})
    key = ("empty", horizon)
    if key not in states:
        states[key] = _new_state(problem, horizon, 1, horizon, 0)
    return states[key]


@njit(cache=True)
def _capacity(s: ArmState) -> int:
    return s.depth.shape[0]


@njit(cache=True)
def _root_bound(s: ArmState, b: LazyBelief, x: int) -> float:
    return belief_bound(s, b, x, 0)


def arm_bound(problem: FactoredProblem, belief: Belief, horizon: int) -> float:
    """U_T(b) of the k-step Lagrangian bound at ``belief`` (tests; module docstring)."""
    from mabsense.fast.model.information import root_belief

    s = arm_state(problem, belief, horizon)
    b = root_belief(problem.search_model(horizon), np.array(belief.p))
    return float(_root_bound(s, b, belief.x))


@njit(cache=True)
def arm_row(s: ArmState, b: LazyBelief, x: int, d: int, row: np.ndarray) -> None:
    """row[2, j] = U(b, a_j) = R(b, a_j) + gamma sum_z p(z | b, a_j) U_{t-1}(tau(b, a_j, z)),
    t = T - d decisions left at the lazy belief b in cell x (U = R at t = 1); row[0] and
    row[1] hold s and R of A(x), as for ``node_bounds`` (fast/search/bounds.py)."""
    for j in range(b.n_actions[x]):
        if d + 1 >= s.horizon:
            row[2, j] = row[1, j]
            continue
        a, sv = b.actions[x, j], row[0, j]
        pz0, pz1 = likelihoods(b, sv)
        future = 0.0
        for z in range(2):
            eta = pz0 if z == 0 else pz1
            if eta > 0.0:
                old = touch(b, a, posterior(b, sv, z, eta), d + 1)
                saved = sense_arm(s, a, d, z)
                future += eta * belief_bound(s, b, a, d + 1)
                restore_arm(s, a, saved)
                untouch(b, a, old)
        row[2, j] = row[1, j] + b.gamma * future


def check_trees(trees: object, bound: str) -> str:
    """``trees`` must be one of TREES, and ``"compact"`` needs the ``whittle-k`` bound."""
    if trees not in TREES:
        raise ValueError(f"trees: expected one of {list(TREES)}, got {trees!r}")
    if trees == "compact" and bound != "whittle-k":
        raise ValueError(f"trees: 'compact' computes the whittle-k bound, not {bound!r}")
    return str(trees)


def uses_compact_trees(
    problem: FactoredProblem, horizon: int, code: int, trees: str = "auto"
) -> bool:
    """Whether ``whittle-k`` (code ``code``) is computed on these compact trees: always for
    ``trees="compact"``, never for ``"whittle"``, and for ``"auto"`` when the arm trees of
    fast/search/whittle.py would exceed COMPACT_ABOVE nodes."""
    from mabsense.fast.search.bounds import BOUND_WHITTLE_K

    if trees != "auto":
        return trees == "compact"
    return code == BOUND_WHITTLE_K and problem.cells * (3**horizon - 1) // 2 + 1 > COMPACT_ABOVE
