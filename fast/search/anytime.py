"""Anytime planning with a certified gap: best-first search of the belief tree with L <= V* <= U.

Assumptions: factored beliefs (fast/model/problem.py); U from a *valid* bound code of
fast/search/bounds.py (``node_bounds``; the Lagrangian bounds of fast/search/whittle.py,
default ``whittle-k``: a name of ``bound_registry.VALID_BOUNDS``); L from the exact
expected value of a default policy (greedy pi_G, or the index policy of
fast/search/index.py) below the frontier.  The search is
AEMS2 (Ross, Pineau, Paquet and Chaib-draa 2008) on the finite-horizon tree of eq. (3).

The tree.  A *belief node* n (depth d, cell x, h = T - d decisions left) is the root or
a child tau(b, a, z) with p(z | b, a) > 0.  When it is created it is *evaluated*: for
every a in A(x) the bound code gives

    U(n, a) = R(n, a) + gamma sum_z p(z | n, a) U_{h-1}(tau(n, a, z))   >= Q*(n, a)

(``node_bounds``), and the default policy's exact value L_pi(n) = V^pi_h(n) (pi_G's
greedy tree of fast/search/bounds.py, or ``index.policy_value``).  A node with h <=
EXACT_H = 2 is instead *solved* when created: U(n, a) = L(n, a) = Q*_h(n, a) by the
depth-first recursion of eq. (3) (at most 50 rewards), so it is a closed leaf; the
action nodes those recursions evaluate are counted apart (``solved_action_nodes``).  A
node at depth T is a leaf with U = L = 0.  An *expanded node* is an action node (n, a)
whose children tau(n, a, z), one per z with p(z | n, a) > 0, were created and evaluated;
``action_nodes`` counts them and ``belief_nodes`` counts the belief nodes created, root
and depth-T leaves included (the convention of fast/search/exhaustive.py).  After an
expansion the path to the root is backed up:

    U(n, a) <- min(U(n, a), R(n, a) + gamma sum_z p(z) U(child_z))      (a expanded)
    L(n, a)  = R(n, a) + gamma sum_z p(z) L(child_z)                      (a expanded)
    U(n)    <- min(U(n), max_a U(n, a)),   L(n) <- max(L(n), L_pi(n), max_a L(n, a)).

Where to expand (AEMS2).  A node is *closed* when h <= 1 or U(n) - L(n) <= TIE_TOLERANCE
(1e-12 nats; every solved node is).  Its error is e(n) = 0 when
closed; else, with a_U = argmax_a U(n, a) (lowest index on ties), e(n) = U(n) - L(n) if
(n, a_U) is not expanded, and gamma max_z p(z | n, a_U) e(child_z) if it is.  So e(root)
is the largest contribution gamma^d prod p(z) (U - L) of a frontier node reached by
following a_U, and each iteration descends from the root along a_U and the child of
largest p(z) e(child) to that frontier pair (n, a_U), expands it and backs up its path.

Stopping rules, checked before every expansion, whichever comes first:

1. ``gap``: U(root) - L(root) <= gap (absolute, nats), or U(root) - L(root) <=
   relative_gap * U(root);
2. the root is closed (e(root) = 0: nothing on the a_U paths is left to expand), which
   is how ``gap = 0`` ends: U(root) - L(root) <= 1e-12 up to float rounding;
3. ``max_nodes``: the next expansion could exceed ``max_nodes`` belief nodes (it adds at
   most two);
4. ``time_limit``: the wall time since the search started (set-up included) is at least
   ``time_limit`` seconds, checked between batches of expansions sized to take about
   1 / 20 of the time spent so far, at most 50 ms and at most the time left (the first
   batch is 8 expansions); one expansion is never interrupted, so a run can overshoot
   by one batch and never stops before its root is evaluated.  Without a time limit
   batches are 256 expansions and then at least four times the last one.

Without ``time_limit`` the search is deterministic (batches do not change the sequence
of expansions); with it, where it stops depends on the machine.

The answer is the root action of largest lower bound: L(root, a) over the expanded root
actions and L_pi(root) for the policy's own action (ties, within TIE_TOLERANCE, to the
lowest index); ``value`` = ``lower`` = L(root) - e, ``upper`` = U(root) + e, ``gap`` =
``upper`` - ``lower``, where e = ROUNDING (T + 1) (|U_0| + 1) bounds the float rounding of
L and U (fast/search/certificate.py: so L <= U and the claim L <= V* <= U hold as
printed, degenerate problems included), and the gap rule 1 reads this widened bracket
(U - L <= max(gap, relative_gap (U + e)) - 2 e, or U - L <= 0 when that is negative).

Why it is valid (tests/test_anytime.py).  (i) Every L(n) is the exact expected value of
a policy that follows the tree's best-L action at expanded nodes and pi below them, so
L(n) <= V*_h(n).  (ii) U(n, a) >= Q*(n, a) when created (the bound's proof:
reference/whittle.py notes (i)-(iv) for the Lagrangian bounds), and the backup keeps it:
if U(child) >= V*(child) then R + gamma sum p U(child) >= Q*(n, a); so U(n) >= V*(n).
(iii) Hence L(root) <= V*(root) <= U(root) after every expansion, and the returned action
a has Q*(root, a) >= L(root, a) = L(root) >= V* - gap.  With gap 0 the run ends when the
root is closed (at the latest when every a_U path is expanded down to solved nodes,
where the bounds are exact), so value = V* and the action is optimal up to the 1e-12
tie tolerance (``test_gap_zero_equals_exhaustive_search``,
``test_gap_zero_equals_the_exact_reference``).  The tree is finite (depth T), so the
search ends without a time limit.  All of this is float64 arithmetic: "exact" means the
float value of the exact recursion, as for exhaustive search.

Implementation.  Flat arrays (:class:`AnytimeTree`, a numba structref) indexed by belief
node, with per-action rows s, R, U(n, a), L(n, a) and children; capacity starts at 1024
nodes and doubles up to ``max_nodes`` (trees up to REUSE_CAPACITY nodes are kept for the
problem's next decision).  To evaluate a node the kernel sets the search's one
LazyBelief (and the Lagrangian state's arm-tree nodes, ``sense_cell``) to the node's
belief by resetting the touched cells to the root and touching the cells of its path
from the root (at most T), then calls ``node_bounds`` as RTBSS does, with the search's
one bound bundle (fast/search/search_bounds.py).  Where the arm
trees of fast/search/whittle.py would exceed ``arms.COMPACT_ABOVE`` = 1e6 nodes
(M (3^T - 1) / 2: 6 x 6 at T = 10, 20 x 20 from T = 8), ``whittle-k`` comes from the
compact trees of fast/search/arms.py instead (the same values,
tests/test_anytime_arms.py); ``stats["bound_trees"]`` says which.
"""

from __future__ import annotations

import math
import time
import weakref
from pathlib import Path
from typing import TYPE_CHECKING

import networkx as nx
import numpy as np
from numba import njit, types
from numba.experimental import structref

from mabsense.fast.model.belief import LazyBelief, likelihoods, posterior, touch, untouch
from mabsense.fast.model.information import TIE_TOLERANCE, fill_memo, memo_lookup, root_belief
from mabsense.fast.search.arms import (
    ArmState,
    arm_row,
    arm_state,
    empty_arm_state,
    reset_arm,
    restore_arm,
    sense_arm,
    uses_compact_trees,
)
from mabsense.fast.search.bound_registry import BOUND_NONE, bound_named, valid_bound_code
from mabsense.fast.search.bounds import greedy_index, node_bounds
from mabsense.fast.search.certificate import rounding_slack
from mabsense.fast.search.decision import Decision
from mabsense.fast.search.index import IndexState, index_choice, new_index_state, policy_value
from mabsense.fast.search.search_bounds import SearchBounds, search_bounds
from mabsense.fast.search.tree import Trace, new_trace
from mabsense.fast.search.whittle import restore_cell, sense_cell

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = ["STOP_REASONS", "AnytimeTree", "plot_trace", "search"]
#: Why a search stopped (``Decision.stats["stopped"]``), by kernel code.
STOP_REASONS = {1: "gap", 2: "closed", 3: "max_nodes", 4: "time_limit"}
_RUNNING, _GAP, _CLOSED, _FULL, _TIME = 0, 1, 2, 3, 4
#: Children slots: not expanded, or no child (p(z | b, a) = 0).
NOT_EXPANDED, NO_CHILD = -1, -2
#: Slots of ``meta``: belief nodes used, expansions, the settings' bound code (the kernels
#: read the bundle's), greedy policy, track the arm nodes of fast/search/whittle.py, use the
#: compact arm trees of fast/search/arms.py.
M_NODES, M_EXPANDED, M_CODE, M_GREEDY, M_TRACK, M_ARMS, M_SOLVED, M_EXACT = range(8)
#: Belief nodes with at most this many decisions left are solved exactly when created
#: (eq. 3 by depth-first recursion: U = L = V*_h), so they are closed leaves of the tree.
EXACT_H = 2
#: Trees up to this capacity are kept per problem and horizon and reused by the next
#: decision (larger ones are freed with the decision).
REUSE_CAPACITY = 1 << 14
#: First capacity of the tree (belief nodes); it doubles up to ``max_nodes``.
FIRST_CAPACITY = 1024
#: Longest batch between two looks at the clock (seconds).
MAX_SLICE = 0.05


# -- the tree (numba) -------------------------------------------------------------------

#: Fields of an AnytimeTree: per belief node, per (node, action), then scratch.
TREE_FIELDS = (
    "parent",
    "slot",
    "obs",
    "eta",
    "depth",
    "cell",
    "post",
    "upper",
    "lower",
    "policy",
    "err",
    "s",
    "r",
    "uq",
    "lq",
    "child",
    "row",
    "path",
    "meta",
)
#: The fields sized by the capacity (the first 16).
_PER_NODE = 16


@structref.register
class AnytimeTreeType(types.StructRef):
    """The numba type of :class:`AnytimeTree`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class AnytimeTree(structref.StructRefProxy):
    """The search tree as flat arrays (module docstring).

    Belief node n: ``parent`` node, ``slot`` (the action index j at the parent),
    ``obs`` z, ``eta`` p(z | parent, a), ``depth``, ``cell`` x, ``post`` = P(Y_x = 1)
    after the update (the lazy value its path touches), ``upper`` U(n), ``lower`` L(n),
    ``policy`` L_pi(n), ``err`` e(n).  Per action j of A(x): ``s`` = p(y'_a = 1 | n, a),
    ``r`` R(n, a), ``uq`` U(n, a) (-inf past |A(x)|), ``lq`` L(n, a) (-inf until
    expanded), ``child[n, j, z]`` (NOT_EXPANDED, NO_CHILD or the child's id).  Scratch:
    ``row`` (the rows node_bounds reads and writes), ``path`` (node ids by depth);
    ``meta`` the M_* slots.
    """


structref.define_proxy(AnytimeTree, AnytimeTreeType, list(TREE_FIELDS))


@njit(cache=True)
def _make_tree(fields: tuple) -> AnytimeTree:
    """The AnytimeTree of ``fields`` (TREE_FIELDS order), built in a cached kernel: no process
    compiles the proxy's constructor (fast/model/belief.py, start-up)."""
    return AnytimeTree(*fields)


def _new_tree(capacity: int, width: int, horizon: int, meta: np.ndarray) -> AnytimeTree:
    node = lambda dtype=np.float64: np.zeros(capacity, dtype=dtype)  # noqa: E731
    return _make_tree(
        (
            node(np.int64),
            node(np.int64),
            node(np.int64),
            node(),
            node(np.int64),
            node(np.int64),
            node(),
            node(),
            node(),
            node(),
            node(),
            np.zeros((capacity, width)),
            np.zeros((capacity, width)),
            np.zeros((capacity, width)),
            np.zeros((capacity, width)),
            np.zeros((capacity, width, 2), dtype=np.int64),
            np.zeros((5, width)),
            np.zeros(horizon + 1, dtype=np.int64),
            meta,
        )
    )


@njit(cache=True)
def _fields(tr: AnytimeTree) -> tuple:
    return (
        tr.parent,
        tr.slot,
        tr.obs,
        tr.eta,
        tr.depth,
        tr.cell,
        tr.post,
        tr.upper,
        tr.lower,
        tr.policy,
        tr.err,
        tr.s,
        tr.r,
        tr.uq,
        tr.lq,
        tr.child,
        tr.row,
        tr.path,
        tr.meta,
    )


def _grow(tr: AnytimeTree, capacity: int) -> AnytimeTree:
    """A copy of ``tr`` with room for ``capacity`` belief nodes."""
    arrays = list(_fields(tr))
    used = int(arrays[-1][M_NODES])
    for i in range(_PER_NODE):
        grown = np.zeros((capacity, *arrays[i].shape[1:]), dtype=arrays[i].dtype)
        grown[:used] = arrays[i][:used]
        arrays[i] = grown
    return _make_tree(tuple(arrays))


@njit(cache=True)
def _reset(tr: AnytimeTree, b: LazyBelief, sb: SearchBounds, arms: ArmState) -> None:
    """Back to the root belief: every touched cell to its root version (and arm nodes)."""
    track, compact = tr.meta[M_TRACK] == 1, tr.meta[M_ARMS] == 1
    ws = sb.whittle
    for k in range(b.meta[0]):
        c = b.path[k]
        b.p[c], b.t[c], b.version[c] = b.root_p[c], 0, 0
        if track:
            ws.node[c] = ws.cell_root[c]
        if compact:
            reset_arm(arms, c)
    b.meta[0] = 0


@njit(cache=True)
def _goto(tr: AnytimeTree, b: LazyBelief, sb: SearchBounds, arms: ArmState, n: int) -> None:
    """Set b (and the arm nodes) to belief node n: touch its path from the root."""
    track, compact = tr.meta[M_TRACK] == 1, tr.meta[M_ARMS] == 1
    _reset(tr, b, sb, arms)
    k = n
    while k > 0:
        tr.path[tr.depth[k]] = k
        k = tr.parent[k]
    for dd in range(1, tr.depth[n] + 1):
        k = tr.path[dd]
        touch(b, tr.cell[k], tr.post[k], dd)
        if track:
            sense_cell(sb.whittle, tr.cell[k], dd - 1, tr.obs[k])
        if compact:
            sense_arm(arms, tr.cell[k], dd - 1, tr.obs[k])


@njit(cache=True)
def _refresh(tr: AnytimeTree, b: LazyBelief, n: int) -> None:
    """Back up U(n, a), L(n, a), U(n), L(n) and e(n) from n's children (module docstring)."""
    x, gamma = tr.cell[n], b.gamma
    up, lo = -np.inf, tr.policy[n]
    best_j, best_u = -1, -np.inf
    for j in range(b.n_actions[x]):
        if tr.child[n, j, 0] != NOT_EXPANDED:
            fu, fl = 0.0, 0.0
            for z in range(2):
                c = tr.child[n, j, z]
                if c >= 0:
                    fu += tr.eta[c] * tr.upper[c]
                    fl += tr.eta[c] * tr.lower[c]
            tr.uq[n, j] = min(tr.uq[n, j], tr.r[n, j] + gamma * fu)
            tr.lq[n, j] = tr.r[n, j] + gamma * fl
        lo = max(lo, tr.lq[n, j])  # -inf until expanded, Q* at a solved node
        up = max(up, tr.uq[n, j])
        if tr.uq[n, j] > best_u:
            best_j, best_u = j, tr.uq[n, j]
    tr.upper[n] = min(tr.upper[n], up)
    tr.lower[n] = max(tr.lower[n], lo)
    if b.horizon - tr.depth[n] <= 1 or tr.upper[n] - tr.lower[n] <= TIE_TOLERANCE:
        tr.err[n] = 0.0
    elif tr.child[n, best_j, 0] == NOT_EXPANDED:
        tr.err[n] = tr.upper[n] - tr.lower[n]
    else:
        e = 0.0
        for z in range(2):
            c = tr.child[n, best_j, z]
            if c >= 0:
                e = max(e, tr.eta[c] * tr.err[c])
        tr.err[n] = gamma * e


@njit(cache=True)
def _exact_value(b: LazyBelief, x: int, d: int, counts: np.ndarray) -> float:
    """V*_h(b) of eq. (3) at the lazy belief b in cell x at depth d, h = T - d >= 1, by
    depth-first recursion (as fast/search/exhaustive.py); counts[M_SOLVED] += action nodes.

    Entered only with typed (never literal) arguments: numba issue #6713.
    """
    best = -np.inf
    for j in range(b.n_actions[x]):
        a = b.actions[x, j]
        s, r, found = memo_lookup(b, a, d)
        if not found:
            s, r = fill_memo(b, a, d)
        counts[M_SOLVED] += 1
        future = 0.0
        if d + 1 < b.horizon:
            pz0, pz1 = likelihoods(b, s)
            for z in range(2):
                eta = pz0 if z == 0 else pz1
                if eta > 0.0:
                    old = touch(b, a, posterior(b, s, z, eta), d + 1)
                    future += eta * _exact_value(b, a, d + 1, counts)
                    untouch(b, a, old)
        best = max(best, r + b.gamma * future)
    return best


@njit(cache=True)
def _solve(tr: AnytimeTree, b: LazyBelief, n: int) -> None:
    """A new node n with h <= EXACT_H: U(n, a) = L(n, a) = Q*_h(n, a) for every action."""
    d, x = tr.depth[n], tr.cell[n]
    for j in range(b.n_actions[x]):
        a, s = b.actions[x, j], tr.s[n, j]
        future = 0.0
        tr.meta[M_SOLVED] += 1
        if d + 1 < b.horizon:
            pz0, pz1 = likelihoods(b, s)
            for z in range(2):
                eta = pz0 if z == 0 else pz1
                if eta > 0.0:
                    old = touch(b, a, posterior(b, s, z, eta), d + 1)
                    future += eta * _exact_value(b, a, d + 1, tr.meta)
                    untouch(b, a, old)
        tr.uq[n, j] = tr.lq[n, j] = tr.r[n, j] + b.gamma * future


@njit(cache=True)
def _evaluate(
    tr: AnytimeTree,
    b: LazyBelief,
    sb: SearchBounds,
    arms: ArmState,
    ix: IndexState,
    off: Trace,
    n: int,
) -> None:
    """U(n, a), R(n, a), s and L_pi(n) of a new belief node n, whose belief b holds."""
    d, x = tr.depth[n], tr.cell[n]
    width = tr.s.shape[1]
    for j in range(width):
        tr.child[n, j, 0], tr.child[n, j, 1] = NOT_EXPANDED, NOT_EXPANDED
        tr.lq[n, j], tr.uq[n, j] = -np.inf, -np.inf
    tr.upper[n], tr.lower[n] = np.inf, -np.inf
    if d == b.horizon:  # a leaf: V_0 = 0
        tr.upper[n], tr.lower[n], tr.policy[n], tr.err[n] = 0.0, 0.0, 0.0, 0.0
        return
    row = tr.row
    for j in range(b.n_actions[x]):
        s, r, found = memo_lookup(b, b.actions[x, j], d)
        if not found:
            s, r = fill_memo(b, b.actions[x, j], d)
        row[0, j], row[1, j] = s, r
        tr.s[n, j], tr.r[n, j] = s, r
    if b.horizon - d <= tr.meta[M_EXACT]:  # closed at once: V*_h by recursion
        _solve(tr, b, n)
        tr.policy[n] = -np.inf
        for j in range(b.n_actions[x]):
            tr.policy[n] = max(tr.policy[n], tr.lq[n, j])  # V*_h
        _refresh(tr, b, n)
        return
    greedy, compact = tr.meta[M_GREEDY] == 1, tr.meta[M_ARMS] == 1
    value = node_bounds(sb, b, x, d, row)  # sb.code: BOUND_NONE with the compact trees
    if compact:
        arm_row(arms, b, x, d, row)
    if not greedy:
        value = policy_value(b, ix, off, x, d, np.int64(-1))  # no literal: numba #6713
    for j in range(b.n_actions[x]):
        tr.s[n, j], tr.r[n, j], tr.uq[n, j] = row[0, j], row[1, j], row[2, j]
    tr.policy[n] = value
    _refresh(tr, b, n)


@njit(cache=True)
def _new_node(
    tr: AnytimeTree, parent: int, j: int, z: int, eta: float, d: int, x: int, p: float
) -> int:
    n = tr.meta[M_NODES]
    tr.meta[M_NODES] += 1
    tr.parent[n], tr.slot[n], tr.obs[n], tr.eta[n] = parent, j, z, eta
    tr.depth[n], tr.cell[n], tr.post[n] = d, x, p
    return n


@njit(cache=True)
def _expand(
    tr: AnytimeTree,
    b: LazyBelief,
    sb: SearchBounds,
    arms: ArmState,
    ix: IndexState,
    off: Trace,
    n: int,
    j: int,
) -> None:
    """Create and evaluate the children tau(n, a_j, z) of positive probability."""
    track, compact = tr.meta[M_TRACK] == 1, tr.meta[M_ARMS] == 1
    _goto(tr, b, sb, arms, n)
    d, x = tr.depth[n], tr.cell[n]
    a, s = b.actions[x, j], tr.s[n, j]
    pz0, pz1 = likelihoods(b, s)
    for z in range(2):
        eta = pz0 if z == 0 else pz1
        if not eta > 0.0:
            tr.child[n, j, z] = NO_CHILD
            continue
        p = posterior(b, s, z, eta)
        c = _new_node(tr, n, j, z, eta, d + 1, a, p)
        tr.child[n, j, z] = c
        old = touch(b, a, p, d + 1)
        saved = sense_cell(sb.whittle, a, d, z) if track else 0
        kept = sense_arm(arms, a, d, z) if compact else 0
        _evaluate(tr, b, sb, arms, ix, off, c)
        if track:
            restore_cell(sb.whittle, a, saved)
        if compact:
            restore_arm(arms, a, kept)
        untouch(b, a, old)
    tr.meta[M_EXPANDED] += 1


@njit(cache=True)
def _select(tr: AnytimeTree, b: LazyBelief) -> tuple[int, int]:
    """The frontier pair (n, a_U(n)) of largest error: descend along a_U and p(z) e(child)."""
    n = 0
    while True:
        x = tr.cell[n]
        best_j, best_u = 0, -np.inf
        for j in range(b.n_actions[x]):
            if tr.uq[n, j] > best_u:
                best_j, best_u = j, tr.uq[n, j]
        if tr.child[n, best_j, 0] == NOT_EXPANDED:
            return n, best_j
        nxt, e = -1, -1.0
        for z in range(2):
            c = tr.child[n, best_j, z]
            if c >= 0 and tr.eta[c] * tr.err[c] > e:
                nxt, e = c, tr.eta[c] * tr.err[c]
        n = nxt


@njit(cache=True)
def _run(
    tr: AnytimeTree,
    b: LazyBelief,
    sb: SearchBounds,
    arms: ArmState,
    ix: IndexState,
    off: Trace,
    budget: int,
    gap: float,
    relative: float,
    capacity: int,
    slack: float,
) -> tuple[int, float, float, int, int]:
    """At most ``budget`` expansions; returns (why it stopped (0: budget spent), L(root),
    U(root), belief nodes, expansions).  The gap rule reads the bracket widened by
    ``slack`` (fast/search/certificate.py)."""
    reason = _RUNNING
    for _ in range(budget):
        target = max(gap, relative * (tr.upper[0] + slack)) - 2.0 * slack
        if tr.upper[0] - tr.lower[0] <= max(target, 0.0):
            reason = _GAP
            break
        if tr.err[0] <= 0.0:
            reason = _CLOSED
            break
        if tr.meta[M_NODES] + 2 > capacity:
            reason = _FULL
            break
        n, j = _select(tr, b)
        _expand(tr, b, sb, arms, ix, off, n, j)
        k = n
        while k >= 0:
            _refresh(tr, b, k)
            k = tr.parent[k]
    return reason, tr.lower[0], tr.upper[0], tr.meta[M_NODES], tr.meta[M_EXPANDED]


@njit(cache=True)
def _start(
    tr: AnytimeTree,
    b: LazyBelief,
    sb: SearchBounds,
    arms: ArmState,
    ix: IndexState,
    off: Trace,
    x: int,
) -> None:
    """Create and evaluate the root (cell x, depth 0)."""
    n = _new_node(tr, -1, -1, -1, 1.0, 0, x, 0.0)
    _evaluate(tr, b, sb, arms, ix, off, n)


@njit(cache=True)
def _policy_choice(
    tr: AnytimeTree, b: LazyBelief, sb: SearchBounds, arms: ArmState, ix: IndexState
) -> int:
    """The default policy's action index at the root."""
    _reset(tr, b, sb, arms)
    x = tr.cell[0]
    if tr.meta[M_GREEDY] == 1:
        return greedy_index(tr.r[0], b.n_actions[x])
    return index_choice(b, ix, x, 0)


@njit(cache=True)
def _status(tr: AnytimeTree) -> tuple[float, float, int, int]:
    """(L(root), U(root), belief nodes, expansions)."""
    return tr.lower[0], tr.upper[0], tr.meta[M_NODES], tr.meta[M_EXPANDED]


# -- the planner (Python) -------------------------------------------------------------


#: Per problem: {(horizon, "tree"): (tree, capacity), ("index", horizon, H): state}.
_SCRATCH: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _tree_for(
    problem: FactoredProblem, horizon: int, max_nodes: int, meta: np.ndarray
) -> tuple[AnytimeTree, int]:
    """An empty tree (a kept one when there is one) and the capacity to search with."""
    kept = _SCRATCH.setdefault(problem, {}).get((horizon, "tree"))
    width = problem.actions.shape[1]
    if kept is None:
        capacity = min(max_nodes, FIRST_CAPACITY)
        tr = _new_tree(capacity, width, horizon, meta)
        _keep(problem, horizon, tr, capacity)
        return tr, capacity
    tr, capacity = kept
    _set_meta(tr, meta)
    return tr, min(capacity, max_nodes)


def _keep(problem: FactoredProblem, horizon: int, tr: AnytimeTree, capacity: int) -> None:
    if capacity <= REUSE_CAPACITY:
        _SCRATCH.setdefault(problem, {})[(horizon, "tree")] = (tr, capacity)


def _index_state_for(problem: FactoredProblem, model: object, lookahead: int) -> IndexState:
    """The problem's index state for (horizon, lookahead), its cache emptied."""
    key = ("index", model.horizon, lookahead)
    states = _SCRATCH.setdefault(problem, {})
    if key not in states:
        states[key] = new_index_state(model, lookahead)
    ix = states[key]
    _clear_index(ix)
    return ix


@njit(cache=True)
def _set_meta(tr: AnytimeTree, meta: np.ndarray) -> None:
    tr.meta[:] = meta


@njit(cache=True)
def _clear_index(ix: IndexState) -> None:
    ix.stamp[:, :] = 0
    ix.counts[0] = 0


def _slice(elapsed: float, limit: float | None) -> float:
    """Seconds the next batch should take (module docstring, rule 4)."""
    wanted = min(max(elapsed / 20.0, 2e-4), MAX_SLICE)
    if limit is not None:
        wanted = min(wanted, max(limit - elapsed, 0.0))
    return wanted


def search(
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    *,
    bound: str,
    policy: str,
    lookahead: int,
    gap: float,
    relative_gap: float,
    time_limit: float | None,
    max_nodes: int,
    trees: str,
    tree: bool,
) -> Decision:
    """Run the anytime search at ``belief`` (``Anytime.search``, whose fields these are;
    inputs checked by ``plan``); a Decision whose stats hold ``lower``, ``upper``, ``gap``,
    ``stopped`` and the ``trace``."""
    start = time.perf_counter()
    code = valid_bound_code(bound)
    greedy = policy == "greedy"
    model = problem.search_model(horizon)
    b = root_belief(model, np.array(belief.p))
    bounded = horizon > EXACT_H  # else the root is solved at once and needs no bound
    compact = bounded and uses_compact_trees(problem, horizon, code, trees)
    # With the compact trees (or no bound) node_bounds gives U = +inf and L, and arm_row U.
    searched = code if bounded and not compact else BOUND_NONE
    sb = search_bounds(problem, belief, horizon, searched, greedy)
    track = bound_named(bound).whittle is not None and searched != BOUND_NONE
    arms = arm_state(problem, belief, horizon) if compact else empty_arm_state(problem, horizon)
    ix = _index_state_for(problem, model, 1 if greedy else lookahead)
    off = new_trace(horizon, model.actions.shape[1])
    meta = np.array(
        [0, 0, code, int(greedy), int(track), int(compact), 0, EXACT_H],
        dtype=np.int64,
    )
    tr, capacity = _tree_for(problem, horizon, max_nodes, meta)
    _start(tr, b, sb, arms, ix, off, belief.x)
    trace = [(time.perf_counter() - start, *_status(tr))]
    slack = rounding_slack(horizon, trace[0][2])
    budget, reason = (8 if time_limit is not None else 256), _RUNNING
    while True:
        before = time.perf_counter()
        done_before = trace[-1][4]
        reason, *status = _run(tr, b, sb, arms, ix, off, budget, gap, relative_gap, capacity, slack)
        now = time.perf_counter()
        trace.append((now - start, *status))
        if reason == _FULL and capacity < max_nodes:
            capacity = min(2 * capacity, max_nodes)
            tr = _grow(tr, capacity)
            _keep(problem, horizon, tr, capacity)
            continue
        if reason != _RUNNING:
            break
        if time_limit is not None and now - start >= time_limit:
            reason = _TIME
            break
        per = (now - before) / max(trace[-1][4] - done_before, 1)
        budget = max(1, min(int(_slice(now - start, time_limit) / per), 1 << 20))
        if time_limit is None:
            budget = max(budget, 4 * (trace[-1][4] - done_before))
    policy_j = int(_policy_choice(tr, b, sb, arms, ix))
    seconds = time.perf_counter() - start
    d = _decision(tr, problem, belief, policy_j, seconds, reason, trace, tree, slack)
    d.stats["bound_trees"] = "compact (arms.py)" if compact else "whittle.py"
    if not bounded:
        d.stats["bound_trees"] = "none (solved at the root)"
    return d


def _decision(
    tr: AnytimeTree,
    problem: FactoredProblem,
    belief: Belief,
    policy_j: int,
    seconds: float,
    reason: int,
    trace: list[tuple],
    tree: bool,
    slack: float,
) -> Decision:
    """The answer (module docstring): the root action of largest L(root, a); every
    reported L (the root's, the actions', the policy's, the trace's) less ``slack`` and
    every U plus it (fast/search/certificate.py)."""
    f = dict(zip(TREE_FIELDS, _fields(tr), strict=True))
    actions = problem.action_set(belief.x)
    # L(root, a): expanded or solved root actions; the policy's action at L_pi otherwise
    known = {
        j: float(q) - slack for j, q in enumerate(f["lq"][0, : len(actions)]) if math.isfinite(q)
    }
    policy_value = float(f["policy"][0]) - slack
    candidates = dict(known)
    candidates.setdefault(policy_j, policy_value)
    best_j, best = -1, -math.inf
    for j in range(len(actions)):
        if candidates.get(j, -math.inf) > best + TIE_TOLERANCE:
            best_j, best = j, candidates[j]
    lower, upper = float(f["lower"][0]) - slack, float(f["upper"][0]) + slack
    q_values = {actions[j]: q for j, q in candidates.items()}
    return Decision(
        action=actions[best_j],
        value=lower,
        q_values=q_values,
        belief_nodes=int(f["meta"][M_NODES]),
        action_nodes=int(f["meta"][M_EXPANDED]),
        seconds=seconds,
        tree=_graph(f, problem, slack) if tree else None,
        stats={
            "lower": lower,
            "upper": upper,
            "gap": upper - lower,
            "stopped": STOP_REASONS[reason],
            "policy_action": actions[policy_j],
            "policy_value": policy_value,
            "upper_bounds": {a: float(f["uq"][0, j]) + slack for j, a in enumerate(actions)},
            "solved_action_nodes": int(f["meta"][M_SOLVED]),
            "root_bound": upper,
            "trace": [
                (float(t), float(lo) - slack, float(up) + slack, int(n))
                for t, lo, up, n, _ in trace
            ],
        },
    )


def _graph(f: dict[str, np.ndarray], problem: FactoredProblem, slack: float) -> nx.DiGraph:
    """The tree as a DiGraph (fast/search/tree.py attributes): belief nodes keep their ids
    (0 the root) with ``lower``, ``upper``, ``value`` = L (the bracket widened by
    ``slack``, as the answer's) and ``error`` e(n); every action of
    an evaluated node is an action node with ``upper`` U(n, a), ``reward`` R(n, a),
    ``expanded``, and ``lower`` = ``value`` = L(n, a) when expanded."""
    nodes = int(f["meta"][M_NODES])
    horizon = len(f["path"]) - 1
    g = nx.DiGraph()
    for n in range(nodes):
        attrs: dict[str, object] = {
            "kind": "belief",
            "depth": int(f["depth"][n]),
            "x": int(f["cell"][n]),
            "lower": float(f["lower"][n]) - slack,
            "upper": float(f["upper"][n]) + slack,
            "value": float(f["lower"][n]) - slack,
            "error": float(f["err"][n]),
        }
        if n > 0:
            attrs.update(
                action=int(f["cell"][n]),
                observation=int(f["obs"][n]),
                probability=float(f["eta"][n]),
            )
        g.add_node(n, **attrs)
    next_id = nodes
    for n in range(nodes):
        if f["depth"][n] == horizon:
            continue
        for j, a in enumerate(problem.action_set(int(f["cell"][n]))):
            children = [int(c) for c in f["child"][n, j] if c >= 0]
            attrs = {
                "kind": "action",
                "depth": int(f["depth"][n]),
                "action": a,
                "pruned": False,
                "expanded": bool(f["child"][n, j, 0] != NOT_EXPANDED),
                "upper": float(f["uq"][n, j]),
                "reward": float(f["r"][n, j]),
            }
            if math.isfinite(f["lq"][n, j]):  # expanded, or solved (h <= EXACT_H)
                attrs["lower"] = attrs["value"] = float(f["lq"][n, j])
            g.add_node(next_id, **attrs)
            g.add_edge(n, next_id)
            for c in children:
                g.add_edge(next_id, c)
            next_id += 1
    return g


def plot_trace(trace: list[tuple], path: str | Path, title: str = "") -> None:
    """Plot L and U at the root against time (ms, log scale) to ``path`` (PNG).

    ``trace`` is ``Decision.stats["trace"]``: (seconds, L, U, belief nodes) rows.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [max(row[0], 1e-6) * 1e3 for row in trace]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.step(t, [row[2] for row in trace], where="post", label="U (upper bound)")
    ax.step(t, [row[1] for row in trace], where="post", label="L (lower bound)")
    ax.set_xscale("log")
    ax.set_xlabel("time since the search started (ms)")
    ax.set_ylabel("value at the root (nats)")
    last = trace[-1]
    ax.set_title(title or f"gap {last[2] - last[1]:.3g} nats, {last[3]} belief nodes")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
