"""Greedy values: the lower bound V^{pi_G} and the relaxed "upper bounds" of Section IV.

pi_G(b) = argmax_{a in A} R(b, a) (ties to the lowest index, see fast/model/information.py),
and for h remaining decisions

    V^{pi_G}_h(b) = R(b, a_G) + gamma * sum_z p(z | b, a_G) V^{pi_G}_{h-1}(tau(b, a_G, z)),

V_0 = 0, where A is

* A(x) for the original problem P (the agent moves to a_G): :func:`greedy_value`;
* A-hat = all cells for the universal relaxation P_u, or the fixed set
  A-hat_k = union of A(i) over i in F^k({x}) = F^{k+1}({x}) for the k-step
  relaxation P_k (the internal state is dropped, D_Y still moves every cell):
  :func:`relaxed_greedy_value`.

These are float mirrors of ``ValueIteration.greedy_value`` of the reference on
P, P_u and P_k (tests/test_fast_planners.py::test_fast_values_equal_the_exact_values,
within 1e-9; on the 6 x 6 grid, where the relaxed sets are large,
tests/test_fast_6x6.py::test_greedy_values_equal_plain_ones_on_the_grid).  V^{pi_G} <= V*
always (any policy's value is a lower bound).  The paper claims V_u* = V_u^{pi_G}
and V_k* = V_k^{pi_G} (Proposition 1), which would make the relaxed greedy values
upper bounds on V*; that is false in general (tests/problems/two_cells_case1.json
has V_u^{pi_G} < V* at T = 2), so RTBSS with these bounds is a heuristic, and the
tests check only what is true of it (module ``rtbss``).

The upper bound of an action node, used by RTBSS, is

    U(b, a) = R(b, a) + gamma * sum_z p(z | b, a) U_{h-1}(tau(b, a, z)),   U_0 = 0,

with U_h(b) selected by an integer code (the bound's ``code`` in
fast/search/bound_registry.py, the one table of bound names) so that more bounds
plug into the same switch of :func:`node_bounds`
(tests/test_fast_6x6.py::test_rtbss_equals_a_plain_rtbss_on_the_grid checks U and
the pruning against a plain-Python RTBSS):

* ``none`` (0): U = +inf (RTBSS then equals exhaustive search);
* ``pu`` (1): U_h(b) = V_u^{pi_G}_h(b);
* ``pk`` (2): U_h(b) = V_k^{pi_G}_h(b) with k = h - 1 from b's own cell x, i.e.
  the cells within graph distance h of x, A-hat_{h-1} = F^h({x}) (the reading of
  reference/relaxations.py); at a child tau(b, a, z) this is F^{h-1}({a});
* ``whittle`` (3) and ``whittle-k`` (4): U_h(b) = the grid minimum of the Lagrangian
  bound of reference/whittle.py, plain and k-step (fast/search/whittle.py).  These two are
  valid upper bounds on V*, so RTBSS with them is exact (module ``rtbss``).

At h = 2 (the most numerous bounded nodes) ``node_bounds`` reads L and the
one-step U_1 of P_k and of the k-step Lagrangian bound off the children's
one-step rewards (``_step_rewards``) instead of evaluating trees; the sums are
the trees' own, so the values are unchanged
(tests/test_fast_6x6.py::test_rtbss_equals_a_plain_rtbss_on_the_grid replays them
in plain Python, tests/test_fast_whittle.py checks the Lagrangian ones exactly).
At h = 3 in a stationary problem (Case 1, where a cell's reward does not depend
on its age) ``node_bounds`` writes out the two small trees too: U_2 of P_k at the
children (``_two_step_relaxed``: F^2({a})'s rewards gathered once per action, the
three scans of each tree substitute the sensed cells' posterior rewards) and
L = V^{pi_G}_3 (``_greedy_three``), with the scans, tie rule and sums of
evaluate_trees, so again the same values (tests/test_fast_6x6.py::
test_rtbss_equals_a_plain_rtbss_on_the_grid at T = 3 and
test_rtbss_pk_below_the_root_on_the_grid at T = 4).
With more decisions left, BOUND_PK's U in a stationary problem is computed the
same way: ``_three_step_relaxed`` at h = 4 (seven scans of F^3({a})'s gathered
rewards per tree) and ``_deep_relaxed`` at h >= 5 (a depth-first walk that
overwrites and restores the sensed cells' entries).  A sensed cell's posterior
(s, R) at age 0 depends only on its version and z in a stationary problem, so
``_fresh_reward`` memoises it in the memo columns 1 and 2 that such a problem
leaves unused, for cells read at their current version (all the shortcuts above
use it).  Same values again (tests/test_fast_6x6.py::
test_three_step_relaxed_equals_the_tree_on_the_grid compares U and L with
evaluate_trees bit for bit at h = 2..6, at the root and below it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from mabsense.core import check_horizon
from mabsense.fast.model.belief import (
    LazyBelief,
    _likelihoods,
    _posterior,
    check_belief,
    likelihoods,
    posterior,
    predicted_sensed,
)
from mabsense.fast.model.information import (
    TIE_TOLERANCE,
    fill_memo,
    memo_lookup,
    mutual_information,
    root_belief,
    sensing_information,
)
from mabsense.fast.search.bound_registry import (
    BOUND_NONE,
    BOUND_PK,
    BOUND_PU,
    BOUND_WHITTLE,
    BOUND_WHITTLE_K,
)
from mabsense.fast.search.whittle import WhittleState, one_step_bound, whittle_row

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.search_bounds import SearchBounds

__all__ = [
    "BOUND_NONE",
    "BOUND_PK",
    "BOUND_PU",
    "BOUND_WHITTLE",
    "BOUND_WHITTLE_K",
    "greedy_action",
    "greedy_value",
    "relaxed_greedy_value",
]

#: Tree kinds of the greedy-tree kernel.
MODE_GREEDY = 0
MODE_RELAXED = 1
#: Task columns: kind, cell touched first (-1: none; its new p in task_value),
#: start (MODE_GREEDY: the agent's cell; MODE_RELAXED: x of the action set
#: F^radius({x}), M for all cells), radius, depth of the tree's root, horizon h >= 1.
T_MODE, T_CELL, T_START, T_RADIUS, T_DEPTH, T_HORIZON = 0, 1, 2, 3, 4, 5
#: Relaxed action sets of at most this many cells are scanned directly (the fast
#: path of evaluate_trees pays off on larger sets).
SMALL_SET = 8
#: Stack columns: ints (action, next branch z, saved t, saved version), floats
#: (s, R, p(z=0), p(z=1) = column SF_E0 + z, sum of eta * child value, saved p).
SI_A, SI_Z, SI_T, SI_V = 0, 1, 2, 3
SF_S, SF_R, SF_E0, SF_E1, SF_ACC, SF_P = 0, 1, 2, 3, 4, 5


@njit(cache=True)
def evaluate_trees(b: LazyBelief, n_tasks: int) -> None:
    """b.task_out[k] = the greedy value of task k < n_tasks (columns T_*).

    MODE_GREEDY: V^{pi_G}_h in P from the start cell (the greedy action over
    A(x) moves the agent; its children are greedy over A(a_G)).  MODE_RELAXED:
    V^{pi_G}_h of the relaxation whose fixed action set is F^radius({start})
    (every step may sense any of its cells; D_Y still moves every cell, one
    depth per step).

    Iterative depth-first evaluation of the greedy policy tree (at most 2^h - 1
    nodes; a call per node would cost more than the node), with ``touch``,
    ``untouch``, ``memo_lookup`` and ``fill_memo`` written out on local arrays
    (fast/model/belief.py, performance notes).  The sums are taken in the recursive
    order (z = 0 then 1; R + gamma * sum), so the values are those of the
    recursion of eq. (3) with the max replaced by pi_G.

    Relaxed choice over more than SMALL_SET cells, fast path: the best cell
    untouched since the root is the first of ``b.order[d]`` in the set, the
    touched cells are the few on ``b.path``; if the best of these beats every
    other candidate by more than TIE_TOLERANCE, the index-order scan would pick it
    too (it replaces any earlier incumbent and is never replaced), otherwise (a
    near tie) the scan is run
    (tests/test_fast_6x6.py::test_greedy_values_equal_plain_ones_on_the_grid).
    """
    # Locals: this loop runs many nodes per call, so the arrays are read once.
    p, t, version, path, meta = b.p, b.t, b.version, b.path, b.meta
    root_s, root_r, order = b.root_s, b.root_r, b.order
    memo_s, memo_r, memo_v, memo_depth = b.memo_s, b.memo_r, b.memo_v, b.memo_depth
    si, sf, tasks = b.stack_i, b.stack_f, b.tasks
    reach, reach_list, reach_size, actions = b.reach, b.reach_list, b.reach_size, b.actions
    power, w, h_minus, h_plus = b.rest_power, b.sensed, b.noise_minus, b.noise_plus
    m, gamma, q_minus, q_plus = p.shape[0], b.gamma, b.q_minus, b.q_plus
    for k in range(n_tasks):
        mode, cell, start = tasks[k, T_MODE], tasks[k, T_CELL], tasks[k, T_START]
        radius, d0, h = tasks[k, T_RADIUS], tasks[k, T_DEPTH], tasks[k, T_HORIZON]
        if cell >= 0:
            saved = (p[cell], t[cell], version[cell])
            p[cell], t[cell], version[cell] = b.task_value[k], d0, meta[1]
            meta[1] += 1
            path[meta[0]] = cell
            meta[0] += 1
        lv, val, down = 0, 0.0, True
        while True:
            if down:
                # -- choose a_G at level lv (depth dd) -------------------------
                dd = d0 + lv
                col = dd * memo_depth
                here = start if lv == 0 else si[lv - 1, SI_A]
                best, best_s, best_r = -1, 0.0, -np.inf
                scan = True
                if mode == MODE_RELAXED and reach_size[start, radius] > SMALL_SET:
                    other = -np.inf
                    for j in range(m):
                        c = order[dd, j]
                        if reach[start, radius, c] and version[c] == 0:
                            if best >= 0:
                                other = root_r[c, dd]
                                break
                            best, best_s, best_r = c, root_s[c, dd], root_r[c, dd]
                    for j in range(meta[0]):
                        c = path[j]
                        repeated = False
                        for i in range(j):
                            repeated = repeated or path[i] == c
                        if reach[start, radius, c] and not repeated:
                            v = version[c]  # touched: never the root version
                            if memo_v[c, col] == v:
                                s, r = memo_s[c, col], memo_r[c, col]
                            else:  # fill_memo, written out
                                age = dd - t[c]
                                s = predicted_sensed(
                                    p[c], power[c, age, 0], power[c, age, 1], w[c, 0], w[c, 1]
                                )
                                r = sensing_information(s, q_minus, q_plus, h_minus, h_plus)
                                memo_s[c, col], memo_r[c, col], memo_v[c, col] = s, r, v
                            if r > best_r:
                                other = max(other, best_r)
                                best, best_s, best_r = c, s, r
                            else:
                                other = max(other, r)
                    scan = not other < best_r - TIE_TOLERANCE
                    if scan:
                        best, best_s, best_r = -1, 0.0, -np.inf
                if scan:
                    greedy = mode == MODE_GREEDY
                    n_row = b.n_actions[here] if greedy else reach_size[start, radius]
                    for j in range(n_row):
                        c = actions[here, j] if greedy else reach_list[start, radius, j]
                        v = version[c]
                        if v == 0:
                            s, r = root_s[c, dd], root_r[c, dd]
                        elif memo_v[c, col] == v:
                            s, r = memo_s[c, col], memo_r[c, col]
                        else:  # fill_memo, written out
                            age = dd - t[c]
                            s = predicted_sensed(
                                p[c], power[c, age, 0], power[c, age, 1], w[c, 0], w[c, 1]
                            )
                            r = sensing_information(s, q_minus, q_plus, h_minus, h_plus)
                            memo_s[c, col], memo_r[c, col], memo_v[c, col] = s, r, v
                        if r > best_r + TIE_TOLERANCE:
                            best, best_s, best_r = c, s, r
                if lv == h - 1:  # the last decision: V = R
                    val, down = best_r, False
                    continue
                si[lv, SI_A], si[lv, SI_Z] = best, 0
                sf[lv, SF_S], sf[lv, SF_R], sf[lv, SF_ACC] = best_s, best_r, 0.0
                sf[lv, SF_E0], sf[lv, SF_E1] = _likelihoods(best_s, q_minus, q_plus)
            else:
                # -- back from a child with value val --------------------------
                if lv == 0:
                    break
                lv -= 1
                a = si[lv, SI_A]
                p[a], t[a], version[a] = sf[lv, SF_P], si[lv, SI_T], si[lv, SI_V]
                meta[0] -= 1
                z = si[lv, SI_Z]
                sf[lv, SF_ACC] += sf[lv, SF_E0 + z] * val
                si[lv, SI_Z] = z + 1
            # -- next observation branch at level lv, or the node's value --------
            z = si[lv, SI_Z]
            while z < 2 and sf[lv, SF_E0 + z] <= 0.0:
                z += 1
            si[lv, SI_Z] = z
            if z == 2:
                val, down = sf[lv, SF_R] + gamma * sf[lv, SF_ACC], False
                continue
            a = si[lv, SI_A]
            sf[lv, SF_P], si[lv, SI_T], si[lv, SI_V] = p[a], t[a], version[a]
            p[a] = _posterior(sf[lv, SF_S], z, sf[lv, SF_E0 + z], q_minus, q_plus)
            t[a], version[a] = d0 + lv + 1, meta[1]
            meta[1] += 1
            path[meta[0]] = a
            meta[0] += 1
            lv, down = lv + 1, True
        b.task_out[k] = val
        if cell >= 0:
            p[cell], t[cell], version[cell] = saved
            meta[0] -= 1


@njit(cache=True, inline="always")
def _bound_tree(code: int, a: int, h: int, m: int) -> tuple[int, int]:
    """(start, radius) of the relaxation whose greedy value is U_h at a belief in cell a
    (M cells).  BOUND_PU: all cells (row M).  BOUND_PK: A-hat_{h-1} = F^h({a}), every
    cell the agent could still sense in h decisions (k = h - 1).
    """
    if code == BOUND_PU:
        return m, 0
    return a, h


@njit(cache=True, inline="always")
def greedy_index(r: np.ndarray, n: int) -> int:
    """argmax r[:n] in index order with the tie rule (the greedy action's index)."""
    best = 0
    for j in range(1, n):
        if r[j] > r[best] + TIE_TOLERANCE:
            best = j
    return best


@njit(cache=True)
def _step_rewards(
    b: LazyBelief, ws: WhittleState, x: int, d: int, row: np.ndarray, trees: bool
) -> None:
    """ws.step_r[j, z, i] = R(tau(b, a_j, z), c_i), c_i = A(a_j)[i], at depth d + 1.

    The one-step rewards at every child of b, which V^{pi_G}_1 and U_1 at the
    children need when h = 2: a cell c != a_j keeps its version (memo), cell a_j
    has its posterior of age 0, sensed as ``fill_memo`` would (the same bits;
    ``_fresh_reward``, memoised in a stationary problem), or read off its arm
    tree (``trees``: a Whittle state, fast/search/whittle.py, whose nodes hold the same
    bits).  Entries of an impossible z are not written.
    """
    for j in range(b.n_actions[x]):
        a, s = b.actions[x, j], row[0, j]
        pz = likelihoods(b, s)
        here = ws.node[a] if trees else -1
        while trees and ws.depth[here] < d:
            here = ws.child[here, 0]
        for i in range(b.n_actions[a]):
            c = b.actions[a, i]
            if c == a:
                for z in range(2):
                    if pz[z] > 0.0 and trees:
                        ws.step_r[j, z, i] = ws.reward[ws.child[here, 1 + z]]
                    elif pz[z] > 0.0:
                        ws.step_r[j, z, i] = _fresh_reward(b, a, s, z, pz[z])[1]
            else:
                r = memo_lookup(b, c, d + 1)
                value = r[1]
                if not r[2]:
                    value = fill_memo(b, c, d + 1)[1]
                ws.step_r[j, 0, i], ws.step_r[j, 1, i] = value, value


@njit(cache=True)
def _first_max(ws: WhittleState, j: int, z: int, n: int) -> float:
    """The greedy value at one step, R of argmax_i step_r[j, z, i] with the tie rule."""
    best = ws.step_r[j, z, 0]
    for i in range(1, n):
        if ws.step_r[j, z, i] > best + TIE_TOLERANCE:
            best = ws.step_r[j, z, i]
    return best


@njit(cache=True, inline="always")
def _gather(
    b: LazyBelief, a: int, radius: int, d: int, vs: np.ndarray, vr: np.ndarray
) -> tuple[int, int]:
    """(s, R) at depth d of every cell of F^radius({a}) but a into vs, vr (set order).

    Returns the set's size and a's index in it (-1 if absent); a's entry is left
    for the caller, which substitutes its posterior reward per observation.  The
    values are ``memo_lookup``/``fill_memo``'s, as the greedy tree reads them.
    """
    size, ia = b.reach_size[a, radius], -1
    for i in range(size):
        c = b.reach_list[a, radius, i]
        if c == a:
            ia = i
        else:
            cs, cr, found = memo_lookup(b, c, d)
            if not found:
                cs, cr = fill_memo(b, c, d)
            vs[i], vr[i] = cs, cr
    return size, ia


@njit(cache=True)
def _two_step_relaxed(b: LazyBelief, x: int, d: int, row: np.ndarray) -> None:
    """row[2, j] = U(b, a_j) of BOUND_PK at h = 3 in a stationary problem (Case 1).

    U_2 at tau(b, a_j, z) is the relaxed greedy value over S = F^2({a_j}):

        U_2 = R_c* + gamma * sum_z' p(z' | c*) max'_{c in S} R(tau(tau(b, a_j, z), c*, z'), c),

    c* = argmax'_{c in S} R(tau(b, a_j, z), c), where max' and argmax' are the
    index-order scans with the tie rule (TIE_TOLERANCE) of evaluate_trees.  Only
    a_j (then c*) differs from b, and in a stationary problem a cell's reward does
    not depend on its age or the depth (rest_power is the identity, memo_depth =
    0), so S's rewards are gathered once at depth d + 1 and the three scans of
    each tree substitute a_j's posterior reward and then c*'s.  The rewards,
    likelihoods, posteriors and sums are those of the greedy tree, computed the
    same way in the same order, so the values are unchanged
    (tests/test_fast_6x6.py::test_rtbss_equals_a_plain_rtbss_on_the_grid replays
    RTBSS in plain Python at T = 3 and T = 4, where these nodes are bounded).
    """
    n, qm, qp = b.n_actions[x], b.q_minus, b.q_plus
    width = 0
    for j in range(n):
        width = max(width, b.reach_size[b.actions[x, j], 2])
    vs, vr = np.empty(width), np.empty(width)
    for j in range(n):
        a, s = b.actions[x, j], row[0, j]
        size, ia = _gather(b, a, 2, d + 1, vs, vr)
        pz, future = likelihoods(b, s), 0.0
        for z in range(2):
            if not pz[z] > 0.0:
                continue
            if ia >= 0:  # a_j at depth d + 1, age 0
                vs[ia], vr[ia] = _fresh_reward(b, a, s, z, pz[z])
            best, best_r = -1, -np.inf
            for i in range(size):
                if vr[i] > best_r + TIE_TOLERANCE:
                    best, best_r = i, vr[i]
            c, best_s = b.reach_list[a, 2, best], vs[best]
            e, acc = _likelihoods(best_s, qm, qp), 0.0
            for z2 in range(2):
                if e[z2] > 0.0:
                    if best == ia:  # c* at depth d + 2, age 0
                        rc = _sensed_reward(b, c, best_s, z2, e[z2])[1]
                    else:
                        rc = _fresh_reward(b, c, best_s, z2, e[z2])[1]
                    top = -np.inf
                    for i in range(size):
                        r = rc if i == best else vr[i]
                        if r > top + TIE_TOLERANCE:
                            top = r
                    acc += e[z2] * top
            future += pz[z] * (best_r + b.gamma * acc)
        row[2, j] = row[1, j] + b.gamma * future


@njit(cache=True, inline="always")
def _pick(vr: np.ndarray, size: int, i1: int, r1: float, i2: int, r2: float) -> int:
    """The index-order scan with the tie rule over vr[:size], entry i1 (then i2, which
    wins if both) read as r1 (r2): the index of the greedy choice."""
    best, best_r = -1, -np.inf
    for i in range(size):
        r = r2 if i == i2 else (r1 if i == i1 else vr[i])
        if r > best_r + TIE_TOLERANCE:
            best, best_r = i, r
    return best


@njit(cache=True, inline="always")
def _sensed_reward(b: LazyBelief, c: int, s: float, z: int, e: float) -> tuple[float, float]:
    """(s, R) of sensing cell c again right after it was sensed with s and seen z
    (likelihood e): its posterior at age 0, as evaluate_trees' fill_memo computes it."""
    p = _posterior(s, z, e, b.q_minus, b.q_plus)
    s2 = predicted_sensed(
        p, b.rest_power[c, 0, 0], b.rest_power[c, 0, 1], b.sensed[c, 0], b.sensed[c, 1]
    )
    return s2, sensing_information(s2, b.q_minus, b.q_plus, b.noise_minus, b.noise_plus)


@njit(cache=True, inline="always")
def _fresh_reward(b: LazyBelief, c: int, s: float, z: int, e: float) -> tuple[float, float]:
    """``_sensed_reward`` of a cell c whose s is that of its current version, memoised.

    In a stationary problem (memo_depth = 0) the memo uses only column 0, and the
    result depends only on c's version (its s, then z and e = p(z) from s), so with
    T >= 3 columns 1 + z keep it, tagged version + 1 (a zero tag never matches): the
    same bits as computing it (tests/test_fast_6x6.py::
    test_three_step_relaxed_equals_the_tree_on_the_grid).
    """
    if b.memo_depth != 0 or b.horizon < 3:
        return _sensed_reward(b, c, s, z, e)
    col, tag = 1 + z, b.version[c] + 1
    if b.memo_v[c, col] == tag:
        return b.memo_s[c, col], b.memo_r[c, col]
    s2, r2 = _sensed_reward(b, c, s, z, e)
    b.memo_s[c, col], b.memo_r[c, col], b.memo_v[c, col] = s2, r2, tag
    return s2, r2


@njit(cache=True)
def _three_step_relaxed(b: LazyBelief, x: int, d: int, row: np.ndarray) -> None:
    """row[2, j] = U(b, a_j) of BOUND_PK at h = 4 in a stationary problem (Case 1).

    U_3 at b1 = tau(b, a_j, z) is the relaxed greedy value over S = F^3({a_j}):

        U_3 = R(b1, c1) + gamma sum_z1 p(z1 | c1) [R(b2, c2)
              + gamma sum_z2 p(z2 | c2) max'_{c in S} R(tau(b2, c2, z2), c)],

    c1 = argmax'_{c in S} R(b1, c), b2 = tau(b1, c1, z1), c2 = argmax'_{c in S} R(b2, c),
    where max' and argmax' are the index-order scans with the tie rule
    (TIE_TOLERANCE) of evaluate_trees (whose fast path for large sets picks the
    same cell).  As in ``_two_step_relaxed``: only a_j, c1 and c2 differ from b,
    and in a stationary problem a cell's (s, R) does not depend on its age or the
    depth (rest_power is the identity, memo_depth = 0, the root table is the same
    at every depth), so S's rewards are gathered once at depth d + 1 and the seven
    scans of each tree substitute the sensed cells' posterior rewards (the latest
    sensing of a cell wins).  The likelihoods, posteriors, rewards and sums are
    those of the greedy tree, computed the same way in the same order, so the
    values are unchanged (tests/test_fast_6x6.py::
    test_three_step_relaxed_equals_the_tree_on_the_grid compares them with
    evaluate_trees bit for bit, and test_rtbss_pk_below_the_root_on_the_grid
    replays RTBSS in plain Python at T = 4, where the root is such a node).
    """
    n, qm, qp, gamma = b.n_actions[x], b.q_minus, b.q_plus, b.gamma
    width = 0
    for j in range(n):
        width = max(width, b.reach_size[b.actions[x, j], 3])
    vs, vr = np.empty(width), np.empty(width)
    for j in range(n):
        a, s = b.actions[x, j], row[0, j]
        size, ia = _gather(b, a, 3, d + 1, vs, vr)
        pz, future = likelihoods(b, s), 0.0
        for z in range(2):
            if not pz[z] > 0.0:
                continue
            if ia >= 0:  # a_j at depth d + 1, age 0
                vs[ia], vr[ia] = _fresh_reward(b, a, s, z, pz[z])
            i1 = _pick(vr, size, -1, 0.0, -1, 0.0)
            c1, s1 = b.reach_list[a, 3, i1], vs[i1]
            e1, acc1 = _likelihoods(s1, qm, qp), 0.0
            for z1 in range(2):
                if not e1[z1] > 0.0:
                    continue
                if i1 == ia:  # c1 at depth d + 2
                    sc1, rc1 = _sensed_reward(b, c1, s1, z1, e1[z1])
                else:
                    sc1, rc1 = _fresh_reward(b, c1, s1, z1, e1[z1])
                i2 = _pick(vr, size, i1, rc1, -1, 0.0)
                s2, r2 = (sc1, rc1) if i2 == i1 else (vs[i2], vr[i2])
                c2 = b.reach_list[a, 3, i2]
                e2, acc2 = _likelihoods(s2, qm, qp), 0.0
                for z2 in range(2):
                    if e2[z2] > 0.0:
                        if i2 in (i1, ia):  # c2 at depth d + 3
                            rc2 = _sensed_reward(b, c2, s2, z2, e2[z2])[1]
                        else:
                            rc2 = _fresh_reward(b, c2, s2, z2, e2[z2])[1]
                        i3 = _pick(vr, size, i1, rc1, i2, rc2)
                        r3 = rc2 if i3 == i2 else (rc1 if i3 == i1 else vr[i3])
                        acc2 += e2[z2] * r3
                acc1 += e1[z1] * (r2 + gamma * acc2)
            future += pz[z] * (vr[i1] + gamma * acc1)
        row[2, j] = row[1, j] + gamma * future


@njit(cache=True)
def _deep_relaxed(b: LazyBelief, x: int, d: int, row: np.ndarray) -> None:
    """row[2, j] = U(b, a_j) of BOUND_PK at any h >= 2 in a stationary problem (Case 1;
    node_bounds uses it at h >= 5).

    U_{h-1} at tau(b, a_j, z) is the relaxed greedy value over S = F^{h-1}({a_j}),
    the greedy tree of evaluate_trees (MODE_RELAXED) evaluated the way of
    ``_three_step_relaxed``: S's (s, R) are gathered once per action at depth
    d + 1 (in a stationary problem they do not depend on the age or depth), and
    the depth-first walk over the tree overwrites the entry of each sensed cell
    with its posterior (s, R) at age 0 on the way down and restores it on the way
    up, so every scan sees the rewards evaluate_trees reads; the scans (index
    order, tie rule), likelihoods, posteriors and sums (z = 0 then 1, R + gamma *
    sum) are the tree's, so the values are unchanged (tests/test_fast_6x6.py::
    test_three_step_relaxed_equals_the_tree_on_the_grid checks it against
    evaluate_trees bit for bit at h = 2..6).
    """
    n, qm, qp, gamma, hh = b.n_actions[x], b.q_minus, b.q_plus, b.gamma, b.horizon - d - 1
    width = 0
    for j in range(n):
        width = max(width, b.reach_size[b.actions[x, j], hh])
    vs, vr = np.empty(width), np.empty(width)
    picked, branch = np.empty(hh, dtype=np.int64), np.empty(hh, dtype=np.int64)
    e, acc, saved = np.empty((hh, 2)), np.empty(hh), np.empty((hh, 2))
    for j in range(n):
        a, s = b.actions[x, j], row[0, j]
        size, ia = _gather(b, a, hh, d + 1, vs, vr)
        pz, future = likelihoods(b, s), 0.0
        for z in range(2):
            if not pz[z] > 0.0:
                continue
            if ia >= 0:  # a_j at depth d + 1, age 0
                vs[ia], vr[ia] = _fresh_reward(b, a, s, z, pz[z])
            lv, val, down = 0, 0.0, True
            while True:
                if down:
                    i = _pick(vr, size, -1, 0.0, -1, 0.0)
                    if lv == hh - 1:  # the last decision: V = R
                        val, down = vr[i], False
                        continue
                    picked[lv], branch[lv], acc[lv] = i, 0, 0.0
                    e[lv, 0], e[lv, 1] = _likelihoods(vs[i], qm, qp)
                else:  # back from a child with value val
                    if lv == 0:
                        break
                    lv -= 1
                    i = picked[lv]
                    vs[i], vr[i] = saved[lv, 0], saved[lv, 1]
                    acc[lv] += e[lv, branch[lv]] * val
                    branch[lv] += 1
                zz = branch[lv]
                while zz < 2 and e[lv, zz] <= 0.0:
                    zz += 1
                branch[lv] = zz
                i = picked[lv]
                if zz == 2:
                    val, down = vr[i] + gamma * acc[lv], False
                    continue
                saved[lv, 0], saved[lv, 1] = vs[i], vr[i]
                fresh = i != ia  # vs[i] is that of the cell's current version
                for up in range(lv):
                    fresh = fresh and picked[up] != i
                c = b.reach_list[a, hh, i]
                if fresh:
                    vs[i], vr[i] = _fresh_reward(b, c, vs[i], zz, e[lv, zz])
                else:
                    vs[i], vr[i] = _sensed_reward(b, c, vs[i], zz, e[lv, zz])
                lv, down = lv + 1, True
            future += pz[z] * val
        row[2, j] = row[1, j] + gamma * future


@njit(cache=True, inline="always")
def _greedy_scan(b: LazyBelief, here: int, dd: int, c1: int, r1: float, c2: int, r2: float):
    """(index, s, R) of the greedy choice over A(here) at depth dd with the tie rule,
    cell c1 (then c2, which wins if both) at reward r1 (r2), others from the memo;
    s is that of the memo (-1.0 for c1 or c2, whose s the caller holds)."""
    best, best_s, best_r = -1, -1.0, -np.inf
    for j in range(b.n_actions[here]):
        c = b.actions[here, j]
        s = -1.0
        if c == c2:
            r = r2
        elif c == c1:
            r = r1
        else:
            s, r, found = memo_lookup(b, c, dd)
            if not found:
                s, r = 0.0, np.nan
        if r != r:
            s, r = fill_memo(b, c, dd)
        if r > best_r + TIE_TOLERANCE:
            best, best_s, best_r = j, s, r
    return best, best_s, best_r


@njit(cache=True)
def _greedy_three(b: LazyBelief, x: int, d: int, row: np.ndarray) -> float:
    """L(b) = V^{pi_G}_3(b) in a stationary problem, the greedy tree of evaluate_trees
    (MODE_GREEDY, h = 3) written out:

        V_3 = R(b, a_G) + gamma sum_z p(z) [R(b1, c1) + gamma sum_z' p(z') max'_{A(c1)} R(b2, .)],

    b1 = tau(b, a_G, z), c1 = argmax'_{A(a_G)} R(b1, .), b2 = tau(b1, c1, z'), with the
    index-order scans and tie rule of evaluate_trees, the same rewards (a sensed
    cell's posterior at age 0; in a stationary problem its reward at age 1 is the
    same, the memo's), and the same sums in the same order, so the same value
    (tests/test_fast_6x6.py::test_rtbss_equals_a_plain_rtbss_on_the_grid).
    """
    gamma = b.gamma
    ja = greedy_index(row[1], b.n_actions[x])
    a, s = b.actions[x, ja], row[0, ja]
    e, acc = likelihoods(b, s), 0.0
    for z in range(2):
        if not e[z] > 0.0:
            continue
        sa, ra = _fresh_reward(b, a, s, z, e[z])
        j1, s1, r1 = _greedy_scan(b, a, d + 1, a, ra, -1, 0.0)
        c1 = b.actions[a, j1]
        if c1 == a:
            s1 = sa
        e1, acc1 = likelihoods(b, s1), 0.0
        for z1 in range(2):
            if e1[z1] > 0.0 and c1 == a:
                r2 = _sensed_reward(b, c1, s1, z1, e1[z1])[1]
            elif e1[z1] > 0.0:
                r2 = _fresh_reward(b, c1, s1, z1, e1[z1])[1]
            if e1[z1] > 0.0:
                acc1 += e1[z1] * _greedy_scan(b, c1, d + 2, a, ra, c1, r2)[2]
        acc += e[z] * (r1 + gamma * acc1)
    return row[1, ja] + gamma * acc


@njit(cache=True)
def node_bounds(sb: SearchBounds, b: LazyBelief, x: int, d: int, row: np.ndarray) -> float:
    """U(b, a) of every action of cell x into row[2], and L(b) (``sb.lower``) as the result.

    row[0], row[1] hold s and R(b, a) of the actions A(x) at depth d (h = T - d):

        U(b, a) = R(b, a) + gamma * sum_z p(z | b, a) U_{h-1}(tau(b, a, z)),   U_0 = 0,

    with U_{h-1} the bound of the code ``sb.code`` (module docstring), so U(b, a) = R(b, a)
    at h = 1; BOUND_NONE gives +inf.  L(b) = V^{pi_G}_h(b), or -inf without ``sb.lower``.
    ``sb`` is the search's bound bundle (fast/search/search_bounds.py), read once here.
    The switch over bound codes is the ``bounded`` block: BOUND_PU and BOUND_PK add
    relaxed greedy trees (``_bound_tree``), all trees are evaluated in one
    evaluate_trees call; the Whittle codes read ``sb.whittle`` (fast/search/whittle.py,
    which the search keeps at b's cell versions).

    Shortcut at h = 2 (the most numerous nodes): L = R(b, a_G) + gamma sum_z p(z)
    max_{c in A(a_G)} R(tau(b, a_G, z), c), and U_1 at the children of P_k (the
    greedy value over F^1({a}) = A(a)) and of the k-step Whittle bound
    (``one_step_bound``) read the children's one-step rewards of ``_step_rewards``
    instead of greedy trees: the same sums in the same order, so the same values
    (tests/test_fast_6x6.py replays them in plain Python).  Shortcuts in a
    stationary problem: BOUND_PK's U by ``_two_step_relaxed`` (h = 3),
    ``_three_step_relaxed`` (h = 4) and ``_deep_relaxed`` (h >= 5), and L by
    ``_greedy_three`` (h = 3) (module docstring; tests/test_fast_6x6.py::
    test_three_step_relaxed_equals_the_tree_on_the_grid).
    """
    code, lower, ws = sb.code, sb.lower, sb.whittle
    h, n = b.horizon - d, b.n_actions[x]
    two = h == 2
    whittle = code in (BOUND_WHITTLE, BOUND_WHITTLE_K)
    if two and (lower or code in (BOUND_PK, BOUND_WHITTLE_K)):
        _step_rewards(b, ws, x, d, row, whittle)
    k = 0
    greedy_three = lower and h == 3 and b.memo_depth == 0  # _greedy_three
    greedy_tree = lower and h > 2 and not greedy_three  # at h <= 2: the rewards
    if greedy_tree:
        b.tasks[0] = (MODE_GREEDY, -1, x, 0, d, h)
        k = 1
    bounded = code != BOUND_NONE and h > 1
    stepped = two and code in (BOUND_PK, BOUND_WHITTLE_K)
    three = h == 3 and code == BOUND_PK and b.memo_depth == 0  # _two_step_relaxed
    four = h == 4 and code == BOUND_PK and b.memo_depth == 0  # _three_step_relaxed
    deep = h > 4 and code == BOUND_PK and b.memo_depth == 0  # _deep_relaxed
    relaxed = bounded and code < BOUND_WHITTLE and not (stepped or three or four or deep)
    if relaxed:  # U_{h-1}(tau(b, a, z)) for every action a and observation z
        for j in range(n):
            a, s = b.actions[x, j], row[0, j]
            start, radius = _bound_tree(code, a, h - 1, b.p.shape[0])
            pz = likelihoods(b, s)
            for z in range(2):
                if pz[z] > 0.0:
                    b.tasks[k] = (MODE_RELAXED, a, start, radius, d + 1, h - 1)
                    b.task_value[k] = posterior(b, s, z, pz[z])
                    k += 1
    if k > 0:
        evaluate_trees(b, k)
    if bounded and whittle and not stepped:
        whittle_row(ws, b, x, d, row)
    if three:
        _two_step_relaxed(b, x, d, row)
    if four:
        _three_step_relaxed(b, x, d, row)
    if deep:
        _deep_relaxed(b, x, d, row)
    k = 1 if greedy_tree else 0
    for j in range(n):
        if code == BOUND_NONE:
            row[2, j] = np.inf
        elif not bounded:
            row[2, j] = row[1, j]
        elif three or four or deep:
            pass  # row[2] is filled by _two_step_relaxed, _three_step_relaxed, _deep_relaxed
        elif relaxed or stepped:
            pz, future = likelihoods(b, row[0, j]), 0.0
            n_next = b.n_actions[b.actions[x, j]]
            for z in range(2):
                if pz[z] > 0.0:
                    if relaxed:
                        future += pz[z] * b.task_out[k]
                        k += 1
                    elif code == BOUND_PK:
                        future += pz[z] * _first_max(ws, j, z, n_next)
                    else:
                        future += pz[z] * one_step_bound(ws, j, z, n_next)
            row[2, j] = row[1, j] + b.gamma * future
    if greedy_tree:
        return b.task_out[0]
    if greedy_three:
        return _greedy_three(b, x, d, row)
    if not lower:
        return -np.inf
    best = greedy_index(row[1], n)
    if not two:
        return row[1, best]
    pz, future = likelihoods(b, row[0, best]), 0.0
    n_next = b.n_actions[b.actions[x, best]]
    for z in range(2):
        if pz[z] > 0.0:
            future += pz[z] * _first_max(ws, best, z, n_next)
    return row[1, best] + b.gamma * future


@njit(cache=True)
def _one_tree(b: LazyBelief, mode: int, start: int, radius: int, h: int) -> float:
    """The value of one tree task from the root belief (depth 0)."""
    b.tasks[0] = (mode, -1, start, radius, 0, h)
    evaluate_trees(b, 1)
    return b.task_out[0]


def _root(problem: FactoredProblem, belief: Belief, horizon: int) -> LazyBelief:
    """The LazyBelief of ``belief`` at depth 0 for kernels of ``horizon`` decisions."""
    check_belief(problem, belief)
    return root_belief(problem.search_model(horizon), np.array(belief.p))


def greedy_action(problem: FactoredProblem, belief: Belief) -> int:
    """pi_G(b) = argmax_{a in A(x)} R(b, a), ties to the lowest index."""
    rewards = [mutual_information(problem, belief, a) for a in problem.action_set(belief.x)]
    best = 0
    for j, r in enumerate(rewards):
        if r > rewards[best] + TIE_TOLERANCE:
            best = j
    return problem.action_set(belief.x)[best]


def greedy_value(problem: FactoredProblem, belief: Belief, h: int) -> float:
    """V^{pi_G}_h(b): the value of the greedy policy in P for h decisions (Section IV)."""
    check_horizon(h)
    return float(_one_tree(_root(problem, belief, h), MODE_GREEDY, belief.x, 0, h))


def relaxed_greedy_value(
    problem: FactoredProblem, belief: Belief, h: int, k: int | None = None
) -> float:
    """V_u^{pi_G}_h(b) (k None) or V_k^{pi_G}_h(b) with the fixed set A-hat_k of x.

    A-hat_k = F^{k+1}({x}); the reference's ``bounds(momdp, b, h)`` reports
    V_k^{pi_G} with k = h - 1.
    """
    check_horizon(h)
    if k is not None and (isinstance(k, bool) or not isinstance(k, int) or k < 0):
        raise ValueError(f"k: expected an integer >= 0 or None, got {k!r}")
    reach = 0 if k is None else k + 1
    b = _root(problem, belief, max(h, reach))
    start = problem.cells if k is None else belief.x
    return float(_one_tree(b, MODE_RELAXED, start, reach, h))
