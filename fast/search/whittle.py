"""The Lagrangian (Whittle) upper bound of reference/whittle.py on factored float beliefs.

Assumptions: a monitoring problem (fast/model/problem.py) with |Z| = 2; the lambda grid
of the reference (:data:`LAMBDAS` of fast/search/arm.py, the float view of
``reference.whittle.lambda_grid(2)``; every point j * 3/4096 is a float exactly).  The
single-cell arm (its tree, the recursion below, the tie rule, the minimiser over the
grid) is fast/search/arm.py; this module holds the full trees of every cell and the
caches of a search.

The bound (reference/whittle.py, eqs. L1-L2).  At a belief in cell x with t
remaining decisions, for every lambda

    B_t(lambda) = lambda * sum_{k<t} gamma^k + sum_c gamma^{e_c} W_c(lambda),
    W_t(q)      = max( R(q) - lambda + gamma sum_z p(z | q) W_{t-1}(q_z),   (sense)
                       gamma W_{t-1}(r_c q) ),                               (rest)

W_0 = 0, where W_c is cell c's single-arm value over its t - e_c remaining
steps after e_c forced rests.  Variant "plain" (code 3): e_c = 0.  Variant "k"
(code 4): e_c = max(d(x, c) - 1, 0), d the graph distance (the agent cannot
sense c earlier); a cell with e_c >= t contributes 0.  Exact ties between
sensing and resting go to the choice with more expected discounted plays N (a
tie is a difference of at most TIE_TOLERANCE), so the subgradient
s = sum_{k<t} gamma^k - sum_c gamma^{e_c} N_c is the reference's left derivative.

Why it is valid.  V*_t(b) <= B_t(lambda) for every lambda and both variants:
reference/whittle.py, notes (i)-(iv) (exactly one cell is sensed per step, so
adding lambda sum_k gamma^k (1 - sum_c u_c(k)) = 0 changes nothing; each cell
alone with its own sensing times only relaxes the problem; cells are
independent given the actions, Case 1 and Case 2 alike).  The bound used is

    U_t(b) = min_j B_t(lambda_j),   lambda_j = j * lambda_max / 1024, j = 0..1024,

the reference's ``LagrangianMinimum.grid_value``: any lambda gives a valid bound,
so the grid minimum is one.  B is convex (note (v)), so its grid minimum sits at
the first grid point with a positive subgradient or just before it
(:func:`_minimum`: ``arm.grid_minimum`` over :func:`_point`, whose math note says why
its result is the grid minimum, as the reference's bisection returns).  In RTBSS
(fast/search/rtbss.py, fast/search/bounds.py) U enters as

    U(b, a) = R(b, a) + gamma * sum_z p(z | b, a) U_{h-1}(tau(b, a, z)),

so U(b, a) >= Q*(b, a) and RTBSS with these bounds is exact (module ``rtbss``).

How it is computed.  Per decision every cell gets its *arm tree* from the root
belief (``arm.grow``, with rests): all its histories over the T steps (rest, or sense
and observe z), in depth-first preorder so that a node's subtree is the contiguous
index range [n, end[n]); in the k variant cell c is sensable only from depth
max(d(x_0, c) - 1, 0) on, when the agent could first sense it.  Every belief of
cell c that a search meets is a node of its tree (the lazy state (p, t) of
fast/model/belief.py; RTBSS tracks it in ``node[c]``, :func:`sense_cell`), and W_c at
depth D' (sensing allowed from D' on) is the value of the node reached from it by
rests.  One backward pass over a subtree at lambda_j gives W and N at every node
in it (``arm.arm_pass``); nodes with one to four steps left are evaluated in place from
their ``tail`` rows (``arm.leaf_value`` .. ``arm.bough_value``, the same bits).
Lazily per grid index j, per decision:

* ``root[c, D', j]``: cells untouched since the root;
* ``agg[x, t, j]`` = sum over the cells in range of gamma^{e_c} W_c(root version)
  (row M: the plain variant), the untouched cells' part of B at any belief in
  cell x with t left, so a belief pays only for the cells its path changed (at
  most T: in Case 1 and Case 2 alike only the sensed cell changes from parent to
  child, :func:`_point`);
* ``slot[s, D', j]``: the version of a cell touched at depth s (stamped with its
  tree node).

The caches are direct-mapped over j (``CACHE_SLOTS``) and stamped, so a decision
starts without clearing them.  The minimiser search (:func:`_minimum`) starts
from the last minimiser found in the same cell with t left (the sibling z - 1's for
z >= 1), else from :func:`_guess`.  At t = 1 both variants have a closed form:
B_1(lambda) = lambda + sum_c max(R_c - lambda, 0) is convex with minimum R_max on
[R_2, R_max], so the grid minimum is at floor(R_max / step) or the next point
(``arm.grid_index_below``; :func:`one_step_bound`, used by fast/search/bounds.py at
h = 2, and :func:`_closed_form_plain1`).

Tests: tests/test_fast_whittle.py (``test_bound_equals_the_exact_grid_minimum``,
``test_search_bounds_equal_the_exact_ones``, ``test_search_bounds_at_five_steps``,
``test_closed_forms_with_tied_rewards``, ``test_one_cache_slot``,
``test_rtbss_whittle_is_optimal``, ``test_counterexamples``, ``test_the_6x6_grid``,
``test_warm_start_does_not_change_the_minimum``, ``test_one_cell_by_hand``) and
tests/test_arm.py (the arm module alone).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, types
from numba.experimental import structref

from mabsense.core import check_horizon
from mabsense.fast.model.belief import LazyBelief, check_belief
from mabsense.fast.search.arm import (
    ARM_FIELDS,
    CH_REST,
    LAMBDAS,
    OBSERVATIONS,
    arm_arrays,
    arm_pass,
    bough_value,
    branch_value,
    fill_tails,
    grid_index_below,
    grid_minimum,
    grow,
    keep_largest,
    leaf_value,
    register_bound_point,
    twig_value,
)
from mabsense.reference.whittle import GRID_POINTS

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = [
    "LAMBDAS",
    "VARIANTS",
    "WhittleMinimum",
    "WhittlePoint",
    "WhittleState",
    "search_state",
    "whittle_bound",
    "whittle_curve",
    "whittle_point",
]

#: The variants of reference/whittle.py.
VARIANTS = ("plain", "k")
#: Slots of ``meta``: decision id (stamps ``root`` and ``agg``), id offset of this
#: decision's tree nodes (stamps ``slot``), number of ``touched`` rows.
M_DECISION, M_BASE, M_TOUCHED = 0, 1, 2
#: Columns of ``touched``: cell, its version's tree node at depth D', slot (touch depth), D'.
TC_CELL, TC_NODE, TC_SLOT, TC_DEPTH = 0, 1, 2, 3
#: Columns of the caches ``root``, ``agg``, ``slot``: W, N and the stamp (a float, so
#: that one entry is one cache line's worth of neighbours).
C_W, C_N, C_STAMP, C_TAG = 0, 1, 2, 3
#: The caches are direct-mapped over lambda: grid index j lives in entry j & (slots - 1)
#: (tagged with j) of CACHE_SLOTS entries, a power of 2, read when a state is made (tests
#: set 1 to evict at every collision).  A search meets few lambdas per (cell, depth) or
#: (x, t), so this keeps the caches small enough to stay in cache (the grid would not).
CACHE_SLOTS = 64
#: Largest number of arm-tree nodes of a state (M (3^T - 1) / 2 at most).
MAX_TREE_NODES = 4_000_000

#: Fields of a WhittleState (see the class docstring): the arm trees' (arm.ARM_FIELDS),
#: then the bound's.
WHITTLE_FIELDS = (
    *ARM_FIELDS,
    "k_variant",
    "lam",
    "total",
    "gpow",
    "dist",
    "actions",
    "n_actions",
    "reach_list",
    "reach_size",
    "tail",
    "cell_root",
    "root_chain",
    "node",
    "root",
    "agg",
    "slot",
    "touched",
    "touched_g",
    "last_j",
    "slot_mask",
    "step_r",
    "meta",
)


@structref.register
class WhittleStateType(types.StructRef):
    """The numba type of :class:`WhittleState`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class WhittleState(structref.StructRefProxy):
    """Per-decision arm trees and lazy per-lambda caches of the Lagrangian bound.

    Model: ``horizon`` T, ``k_variant``, ``gamma``, ``lam`` (the grid),
    ``total[t]`` = sum_{k<t} gamma^k, ``gpow[e]`` = gamma^e, ``dist[x, c]`` the graph
    distance of the SearchModel (fast/model/problem.py; T + 1 beyond T), its noise,
    chains, rest powers and action and reach tables.

    Arm trees (one per cell, with rests, the layout of fast/search/arm.py): ``depth``,
    ``reward`` R (-inf where not sensable) and ``eta`` p(z) of sensing at the node,
    ``child`` (rest, z = 0, z = 1), ``end`` (subtree range end), ``tail`` (the rows of
    ``arm.fill_tails``), ``scratch`` (a subtree pass, ``arm.arm_pass``), ``stack_*``
    (``arm.grow``'s stack, and :func:`_guess`'s list), ``self_rest`` False;
    ``cell_root[c]`` the root node of cell c, ``root_chain[c, D]`` its node at depth D
    by rests only, ``node[c]`` the node of the cell's current version in a search.

    Caches ``root[c, D, k]``, ``agg[x, t, k]`` (row M: plain variant) and
    ``slot[s, D, k]``, k = j & ``slot_mask``: (W, N, stamp, j) in columns C_*,
    valid where stamp and j match (stamps: the decision id; for ``slot``, M_BASE +
    the node).  ``touched``/``touched_g`` the changed cells
    of the belief being bounded and gamma^{e_c}, ``last_j[x, z, t]`` the warm
    starts, ``step_r`` the one-step rewards at a node's children (fast/search/bounds.py),
    ``meta`` the M_* slots.  Built by :func:`search_state`; a state for another
    bound (variant None) has empty trees and caches and only ``step_r``.
    """


structref.define_proxy(WhittleState, WhittleStateType, list(WHITTLE_FIELDS))


@njit(cache=True)
def _make_state(fields: tuple) -> WhittleState:
    """The WhittleState of ``fields`` (WHITTLE_FIELDS order), built in a cached kernel: no process
    compiles the proxy's constructor (fast/model/belief.py, start-up)."""
    return WhittleState(*fields)


# -- arm trees (fast/search/arm.py) --------------------------------------------


@njit(cache=True)
def _prepare(ws: WhittleState, p: np.ndarray, x0: int) -> None:
    """Start a decision at marginals p in cell x0: new stamps, arm trees, warm starts.

    Cell c's tree (``arm.grow``) starts at the root belief (p_c, age 0) at depth 0 and has
    every rest child; in the k variant it is sensable from depth max(d(x0, c) - 1, 0) on.
    """
    m, horizon = p.shape[0], ws.horizon
    ws.meta[M_DECISION] += 1
    ws.meta[M_BASE] += ws.depth.shape[0]
    n = 0
    for c in range(m):
        first = max(ws.dist[x0, c] - 1, 0) if ws.k_variant else 0
        ws.cell_root[c] = n
        n = grow(ws, c, p[c], 0, 0, first, True, n)
        node = ws.cell_root[c]
        for d in range(horizon):
            ws.root_chain[c, d] = node
            if d + 1 < horizon:
                node = ws.child[node, CH_REST]
        ws.node[c] = ws.cell_root[c]
    fill_tails(ws, 0, n)
    ws.last_j[:, :, :] = -1
    ws.meta[M_TOUCHED] = 0


@njit(cache=True)
def _fill_root(ws: WhittleState, c: int, d: int, j: int) -> None:
    """root[c, D, j] for D = d..T-1 (one pass over the depth-d node's subtree)."""
    n0 = ws.root_chain[c, d]
    arm_pass(ws, n0, ws.lam[j])
    stamp, k = float(ws.meta[M_DECISION]), j & ws.slot_mask
    for dd in range(d, ws.horizon):
        n = ws.root_chain[c, dd]
        ws.root[c, dd, k, C_W] = ws.scratch[n - n0, 0, 0]
        ws.root[c, dd, k, C_N] = ws.scratch[n - n0, 0, 1]
        ws.root[c, dd, k, C_STAMP], ws.root[c, dd, k, C_TAG] = stamp, j


@njit(cache=True)
def _fill_slot(ws: WhittleState, slot: int, n0: int, d: int, j: int) -> None:
    """slot[slot, D, j] for D = d..T-1, n0 the node at depth d of the version."""
    arm_pass(ws, n0, ws.lam[j])
    base, n, k = ws.meta[M_BASE], n0, j & ws.slot_mask
    for dd in range(d, ws.horizon):
        ws.slot[slot, dd, k, C_W] = ws.scratch[n - n0, 0, 0]
        ws.slot[slot, dd, k, C_N] = ws.scratch[n - n0, 0, 1]
        ws.slot[slot, dd, k, C_STAMP], ws.slot[slot, dd, k, C_TAG] = base + n, j
        if dd + 1 < ws.horizon:
            n = ws.child[n, CH_REST]


@njit(cache=True)
def _fill_agg(ws: WhittleState, row: int, x: int, t: int, j: int) -> None:
    """agg[row, t, j]: sum_c gamma^{e_c} (W_c, N_c) of the root versions (docstring).

    Nodes with one to four steps left are evaluated in place from ``tail``
    (``arm.leaf_value`` .. ``arm.bough_value``: a few flops on rows that stay in cache),
    deeper ones by a cached subtree pass.
    """
    d, horizon, lam, gamma = ws.horizon - t, ws.horizon, ws.lam[j], ws.gamma
    stamp, k = float(ws.meta[M_DECISION]), j & ws.slot_mask
    k_variant = ws.k_variant
    size = ws.reach_size[x, t] if k_variant else ws.cell_root.shape[0]
    w, n = 0.0, 0.0
    for i in range(size):
        c = ws.reach_list[x, t, i] if k_variant else i
        e = max(ws.dist[x, c] - 1, 0) if k_variant else 0
        dd = d + e
        node = ws.root_chain[c, dd]
        if dd + 1 == horizon:
            cw, cn = leaf_value(lam, ws.tail[node, 0])
        elif dd + 2 == horizon:
            cw, cn = twig_value(lam, gamma, ws.tail, node)
        elif dd + 3 == horizon:
            cw, cn = branch_value(lam, gamma, ws.tail, ws.child, node)
        elif dd + 4 == horizon:
            cw, cn = bough_value(lam, gamma, ws.tail, ws.child, node)
        else:
            if ws.root[c, dd, k, C_STAMP] != stamp or ws.root[c, dd, k, C_TAG] != j:
                _fill_root(ws, c, dd, j)
            cw, cn = ws.root[c, dd, k, C_W], ws.root[c, dd, k, C_N]
        w += ws.gpow[e] * cw
        n += ws.gpow[e] * cn
    ws.agg[row, t, k, C_W], ws.agg[row, t, k, C_N] = w, n
    ws.agg[row, t, k, C_STAMP], ws.agg[row, t, k, C_TAG] = stamp, j


@njit(cache=True)
def _point(ws: WhittleState, x: int, t: int, j: int) -> tuple[float, float]:
    """(B_t(lambda_j), its subgradient) at the belief described by ``touched`` (eq. L1).

    B = lambda total[t] + agg[x, t, j] + sum over touched cells of
    gamma^{e_c} (W_c(version) - W_c(root version)); the slope likewise with N.
    """
    row = x if ws.k_variant else ws.cell_root.shape[0]
    k, stamp = j & ws.slot_mask, float(ws.meta[M_DECISION])
    if ws.agg[row, t, k, C_STAMP] != stamp or ws.agg[row, t, k, C_TAG] != j:
        _fill_agg(ws, row, x, t, j)
    lam, gamma, horizon = ws.lam[j], ws.gamma, ws.horizon
    value = lam * ws.total[t] + ws.agg[row, t, k, C_W]
    slope = ws.total[t] - ws.agg[row, t, k, C_N]
    base = ws.meta[M_BASE]
    for i in range(ws.meta[M_TOUCHED]):
        c, node = ws.touched[i, TC_CELL], ws.touched[i, TC_NODE]
        slot, d = ws.touched[i, TC_SLOT], ws.touched[i, TC_DEPTH]
        old = ws.root_chain[c, d]
        if d + 1 == horizon:
            w, n = leaf_value(lam, ws.tail[node, 0])
            w0, n0 = leaf_value(lam, ws.tail[old, 0])
        elif d + 2 == horizon:
            w, n = twig_value(lam, gamma, ws.tail, node)
            w0, n0 = twig_value(lam, gamma, ws.tail, old)
        elif d + 3 == horizon:
            w, n = branch_value(lam, gamma, ws.tail, ws.child, node)
            w0, n0 = branch_value(lam, gamma, ws.tail, ws.child, old)
        elif d + 4 == horizon:
            w, n = bough_value(lam, gamma, ws.tail, ws.child, node)
            w0, n0 = bough_value(lam, gamma, ws.tail, ws.child, old)
        else:
            if ws.slot[slot, d, k, C_STAMP] != base + node or ws.slot[slot, d, k, C_TAG] != j:
                _fill_slot(ws, slot, node, d, j)
            w, n = ws.slot[slot, d, k, C_W], ws.slot[slot, d, k, C_N]
            if ws.root[c, d, k, C_STAMP] != stamp or ws.root[c, d, k, C_TAG] != j:
                _fill_root(ws, c, d, j)  # evicted since agg[x, t, j] was filled
            w0, n0 = ws.root[c, d, k, C_W], ws.root[c, d, k, C_N]
        g = ws.touched_g[i]
        value += g * (w - w0)
        slope -= g * (n - n0)
    return value, slope


register_bound_point(WhittleStateType, _point)


@njit(cache=True)
def _minimum(ws: WhittleState, x: int, t: int, start: int) -> tuple[float, int]:
    """(min_j B_t(lambda_j), the j attaining it) from the warm start ``start``: the grid
    minimum (``arm.grid_minimum`` over :func:`_point`)."""
    return grid_minimum(ws, x, t, start)


# -- bounds inside a search ----------------------------------------------------


@njit(cache=True)
def _list_touched(ws: WhittleState, b: LazyBelief, x: int, d: int, t: int, a: int) -> None:
    """``touched`` = the current versions of the cells touched on b's path (but cell a)
    that are in range of a belief in cell x at depth d with t steps left.

    A path entry k (touched at depth k + 1) is current when t[c] = k + 1; each row
    holds the cell, its tree node at depth D' = d + e_c (reached by rests), its slot
    k + 1 and D', and ``touched_g`` gamma^{e_c}.
    """
    count = 0
    for k in range(b.meta[0]):
        c = b.path[k]
        if b.t[c] != k + 1 or c == a:
            continue
        e = max(ws.dist[x, c] - 1, 0) if ws.k_variant else 0
        if e >= t:
            continue
        n = ws.node[c]
        while ws.depth[n] < d + e:  # the node reached by rests
            n = ws.child[n, CH_REST]
        ws.touched[count, TC_CELL], ws.touched[count, TC_NODE] = c, n
        ws.touched[count, TC_SLOT], ws.touched[count, TC_DEPTH] = k + 1, d + e
        ws.touched_g[count] = ws.gpow[e]
        count += 1
    ws.meta[M_TOUCHED] = count


@njit(cache=True)
def _closed_form_plain1(ws: WhittleState, b: LazyBelief, a: int, d: int) -> float:
    """U_1 of the plain variant at depth d = T - 1 (``touched`` listed, cell a last).

    B_1(lambda) = lambda + sum_c max(R_c - lambda, 0) over all cells: the grid minimum
    is at floor(R_max / step) or the next point (as :func:`one_step_bound`), both
    evaluated by :func:`_point`.  R_max is the largest reward of the touched cells
    and of the first untouched cell in the root's order at depth d
    (``LazyBelief.order``, whose rewards ``root_r`` are the tree's bit for bit).
    """
    r_max = 0.0
    for i in range(ws.meta[M_TOUCHED]):
        r_max = max(r_max, ws.reward[ws.touched[i, TC_NODE]])
    for i in range(b.order.shape[1]):
        c = b.order[d, i]
        if b.version[c] == 0 and c != a:
            r_max = max(r_max, b.root_r[c, d])
            break
    j = grid_index_below(r_max, ws.lam[1], ws.lam.shape[0] - 2)
    v0 = _point(ws, a, 1, j)[0]
    v1 = _point(ws, a, 1, j + 1)[0]
    return min(v0, v1)


@njit(cache=True)
def _guess(ws: WhittleState, b: LazyBelief, x: int, d: int, t: int) -> int:
    """A warm start for the minimiser: the grid point below the t-th largest reward
    R_c (sensing c at depth d + e_c) over the cells in range (``arm.grid_index_below``;
    measured within a grid step of the minimiser in most cases).
    ``touched`` must be listed, the sensed cell last (their nodes replace the root
    versions).  Used where no earlier minimiser for (x, z, t) is known.
    """
    top = ws.stack_f  # column 0: the t largest rewards, in decreasing order
    for k in range(t):
        top[k, 0] = -1.0
    k_variant = ws.k_variant
    size = ws.reach_size[x, t] if k_variant else ws.cell_root.shape[0]
    sensed = ws.touched[ws.meta[M_TOUCHED] - 1, TC_CELL]
    for i in range(size + ws.meta[M_TOUCHED]):
        if i < size:
            c = ws.reach_list[x, t, i] if k_variant else i
            if b.version[c] != 0 or c == sensed:
                continue
            e = max(ws.dist[x, c] - 1, 0) if k_variant else 0
            r = ws.reward[ws.root_chain[c, d + e]]
        else:
            r = ws.reward[ws.touched[i - size, TC_NODE]]
        keep_largest(top, t, r)
    return grid_index_below(top[t - 1, 0], ws.lam[1], ws.lam.shape[0] - 1)


@njit(cache=True)
def child_bound(ws: WhittleState, b: LazyBelief, a: int, z: int, d: int, sensed: int) -> float:
    """U_t(tau(b, a, z)) at depth d (t = T - d >= 1), cell a's new version at node ``sensed``."""
    t = ws.horizon - d
    _list_touched(ws, b, a, d, t, a)
    i = ws.meta[M_TOUCHED]
    ws.touched[i, TC_CELL], ws.touched[i, TC_NODE] = a, sensed
    ws.touched[i, TC_SLOT], ws.touched[i, TC_DEPTH] = d, d
    ws.touched_g[i] = 1.0
    ws.meta[M_TOUCHED] = i + 1
    if t == 1:
        return _closed_form_plain1(ws, b, a, d)
    start = ws.last_j[a, z - 1, t] if z >= 1 else -1  # the sibling just searched
    if start < 0:
        start = ws.last_j[a, z, t]
    if start < 0:
        start = _guess(ws, b, a, d, t)
    value, j = _minimum(ws, a, t, start)
    ws.last_j[a, z, t] = j
    return value


@njit(cache=True)
def whittle_row(ws: WhittleState, b: LazyBelief, x: int, d: int, row: np.ndarray) -> None:
    """row[2, j] = U(b, a_j) = R(b, a_j) + gamma sum_z p(z | b, a_j) U_{h-1}(tau(b, a_j, z)).

    b is in cell x at depth d with h = T - d >= 2 decisions left; row[0], row[1]
    hold s and R of the actions A(x) (fast/search/bounds.py ``node_bounds``, which handles
    the k variant at h = 2 with :func:`one_step_bound`).
    """
    for j in range(ws.n_actions[x]):
        a = ws.actions[x, j]
        here = ws.node[a]
        while ws.depth[here] < d:
            here = ws.child[here, CH_REST]
        future = 0.0
        for z in range(OBSERVATIONS):
            eta = ws.eta[here, z]
            if eta > 0.0:
                future += eta * child_bound(ws, b, a, z, d + 1, ws.child[here, 1 + z])
        row[2, j] = row[1, j] + ws.gamma * future


@njit(cache=True)
def one_step_bound(ws: WhittleState, j: int, z: int, n: int) -> float:
    """U_1 of the k variant at tau(b, a_j, z), from its rewards R_i = ``step_r[j, z, :n]``
    of sensing the cells of A(a_j) (fast/search/bounds.py).

    B_1(lambda) = lambda + sum_i max(R_i - lambda, 0) (e_c = 0 exactly on
    A(a) = F^1({a})) is convex with minimum R_max on [R_2, R_max], so its grid
    minimum is at floor(R_max / step) or the next grid point.
    """
    top = 0.0
    for i in range(n):
        top = max(top, ws.step_r[j, z, i])
    k = grid_index_below(top, ws.lam[1], ws.lam.shape[0] - 2)
    best = np.inf
    for jj in range(k, k + 2):
        lam = ws.lam[jj]
        value = lam
        for i in range(n):
            r = ws.step_r[j, z, i]
            if r > lam:
                value += r - lam
        best = min(best, value)
    return best


@njit(cache=True)
def sense_cell(ws: WhittleState, a: int, d: int, z: int) -> int:
    """Move cell a's tracked node to its posterior after sensing at depth d and seeing z;
    returns the old node (for :func:`restore_cell`)."""
    old = ws.node[a]
    n = old
    while ws.depth[n] < d:
        n = ws.child[n, CH_REST]
    ws.node[a] = ws.child[n, 1 + z]
    return old


@njit(cache=True)
def restore_cell(ws: WhittleState, a: int, old: int) -> None:
    """Undo :func:`sense_cell`."""
    ws.node[a] = old


# -- at a root belief (tests, reports) -----------------------------------------


@njit(cache=True)
def _root_point(ws: WhittleState, x: int, j: int) -> tuple[float, float]:
    """(B_T(lambda_j), subgradient) at the state's root belief (in cell x)."""
    ws.meta[M_TOUCHED] = 0
    return _point(ws, x, ws.horizon, j)


@njit(cache=True)
def _root_curve(ws: WhittleState, x: int, values: np.ndarray, slopes: np.ndarray) -> None:
    """B_T and its subgradient at every grid point, at the state's root belief."""
    ws.meta[M_TOUCHED] = 0
    for j in range(values.shape[0]):
        values[j], slopes[j] = _point(ws, x, ws.horizon, j)


@njit(cache=True)
def _root_minimum(ws: WhittleState, x: int, start: int) -> tuple[float, int]:
    """(U_T, its grid index) at the state's root belief, searched from ``start``."""
    ws.meta[M_TOUCHED] = 0
    return _minimum(ws, x, ws.horizon, start)


def _new_state(problem: FactoredProblem, horizon: int, variant: str | None) -> WhittleState:
    """Allocate a state for ``horizon`` decisions (caches sized M x T x 1025); variant
    None: only the two-step scratch ``step_r`` (no trees, empty caches)."""
    model = problem.search_model(horizon)
    m = problem.cells
    slots = CACHE_SLOTS if variant is not None else 0
    if slots & (slots - 1):
        raise ValueError(f"CACHE_SLOTS: expected a power of 2, got {slots}")
    per_cell = (3**horizon - 1) // 2 if variant is not None else 0
    capacity = m * per_cell + 1  # and the dummy node (arm.fill_tails)
    if capacity > MAX_TREE_NODES:
        raise ValueError(
            f"horizon: the arm trees of {m} cells at T = {horizon} would have {capacity} nodes "
            f"(at most {MAX_TREE_NODES}); the Whittle bounds grow as 3^T per cell"
        )
    n_obs = OBSERVATIONS
    powers = problem.gamma ** np.arange(horizon + 1, dtype=np.float64)
    width = model.actions.shape[1]
    fields = arm_arrays(model, capacity, per_cell, False, horizon)
    tail = np.zeros((capacity, 2 * n_obs + 2))
    tail[-1] = -np.inf  # the dummy: never sensed, no children (eta 0)
    tail[-1, 1 : 1 + n_obs] = 0.0
    fields.update(
        k_variant=variant == "k",
        lam=np.array(LAMBDAS),
        total=np.concatenate(([0.0], np.cumsum(powers[:horizon]))),
        gpow=powers,
        dist=model.dist,
        actions=model.actions,
        n_actions=model.n_actions,
        reach_list=model.reach_list,
        reach_size=model.reach_size,
        tail=tail,
        cell_root=np.zeros(m, dtype=np.int64),
        root_chain=np.zeros((m, horizon), dtype=np.int64),
        node=np.zeros(m, dtype=np.int64),
        root=np.full((m, horizon, slots, 4), -1.0),
        agg=np.full((m + 1, horizon + 1, slots, 4), -1.0),
        slot=np.full((horizon + 1, horizon, slots, 4), -1.0),
        touched=np.zeros((horizon + 2, 4), dtype=np.int64),
        touched_g=np.zeros(horizon + 2),
        last_j=np.zeros((m, n_obs, horizon + 1), dtype=np.int64),
        slot_mask=max(slots - 1, 0),
        step_r=np.zeros((width, n_obs, width)),
        meta=np.zeros(3, dtype=np.int64),
    )
    return _make_state(tuple(fields[name] for name in WHITTLE_FIELDS))


#: States kept per problem (weakly) and (horizon, k variant): the caches are
#: allocated once and reused by stamps.
_STATES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def search_state(
    problem: FactoredProblem, belief: Belief, horizon: int, variant: str | None
) -> WhittleState:
    """The state for one decision at ``belief`` (depth 0) with ``horizon`` decisions.

    Reuses the problem's state for (horizon, variant, CACHE_SLOTS) and rebuilds its
    arm trees.  ``variant`` None: the state of searches with another bound (only its
    two-step scratch ``step_r`` is used, by fast/search/bounds.py).
    """
    if variant is not None and variant not in VARIANTS:
        raise ValueError(f"variant: expected one of {VARIANTS}, got {variant!r}")
    states = _STATES.setdefault(problem, {})
    key = (horizon, variant, CACHE_SLOTS)
    ws = states.get(key)
    if ws is None:
        ws = states[key] = _new_state(problem, horizon, variant)
    if variant is None:
        return ws
    _prepare(ws, np.ascontiguousarray(belief.p, dtype=np.float64), belief.x)
    return ws


@dataclass(frozen=True)
class WhittlePoint:
    """B_t(lambda_j) and its subgradient (the reference's ``BoundPoint`` in floats)."""

    index: int
    lam: float
    value: float
    slope: float


@dataclass(frozen=True)
class WhittleMinimum:
    """min_j B_t(lambda_j) (the reference's ``grid_value``) and a j attaining it."""

    value: float
    index: int
    lam: float


def _checked(problem: FactoredProblem, belief: Belief, horizon: int, variant: str) -> WhittleState:
    check_horizon(horizon)
    check_belief(problem, belief)
    return search_state(problem, belief, horizon, variant)


def whittle_point(
    problem: FactoredProblem, belief: Belief, horizon: int, index: int, variant: str = "plain"
) -> WhittlePoint:
    """B_t(lambda_j) of eq. (L1) and its subgradient at ``belief``, t = ``horizon``.

    ``index`` is j in 0..1024 (lambda_j = LAMBDAS[j]).
    """
    if isinstance(index, bool) or not isinstance(index, int | np.integer):
        raise ValueError(f"index: expected an integer grid index, got {index!r}")
    if not 0 <= index < LAMBDAS.shape[0]:
        raise ValueError(f"index: {index} is not in 0..{LAMBDAS.shape[0] - 1}")
    ws = _checked(problem, belief, horizon, variant)
    value, slope = _root_point(ws, belief.x, int(index))
    return WhittlePoint(int(index), float(LAMBDAS[index]), float(value), float(slope))


def whittle_curve(
    problem: FactoredProblem, belief: Belief, horizon: int, variant: str = "plain"
) -> tuple[np.ndarray, np.ndarray]:
    """B_t(lambda_j) and its subgradient at every grid point (``LAMBDAS``), t = ``horizon``.

    min(values) is the grid minimum by definition (what :func:`whittle_bound` finds
    by search).
    """
    ws = _checked(problem, belief, horizon, variant)
    values, slopes = np.empty(LAMBDAS.shape[0]), np.empty(LAMBDAS.shape[0])
    _root_curve(ws, belief.x, values, slopes)
    return values, slopes


def whittle_bound(
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    variant: str = "plain",
    start: int = GRID_POINTS // 2,
) -> WhittleMinimum:
    """U_t(b) = min_j B_t(lambda_j), the valid upper bound on V*_t(b), t = ``horizon``.

    Searched as inside RTBSS, from the warm start ``start`` (any start gives the
    same minimum).
    """
    if isinstance(start, bool) or not isinstance(start, int) or not 0 <= start <= GRID_POINTS:
        raise ValueError(f"start: expected a grid index in 0..{GRID_POINTS}, got {start!r}")
    ws = _checked(problem, belief, horizon, variant)
    value, index = _root_minimum(ws, belief.x, start)
    return WhittleMinimum(float(value), int(index), float(LAMBDAS[index]))
