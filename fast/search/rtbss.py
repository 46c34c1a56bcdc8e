"""RTBSS: branch-and-bound search of eq. (3) (Ross et al. 2008, Algorithm 3.2).

Assumptions: factored beliefs (fast/model/problem.py); U and L from fast/search/bounds.py;
full-depth search (the tree is always expanded to depth T, as in the paper).

Ross et al.'s Expand(b, d): if d = 0 return L(b); sort A by U(b, a) decreasing;
L_T(b) <- -inf; for i = 1.. while U(b, a_i) > L_T(b):
L_T(b, a_i) <- R(b, a_i) + gamma sum_z p(z | b, a_i) Expand(tau(b, a_i, z), d - 1),
L_T(b) <- max(L_T(b), L_T(b, a_i)); return L_T(b).  Our variant, with h = T - depth
remaining decisions at b:

* Leaves.  The search always reaches depth T, where L(b) = V_0 = 0 is exact.
* L enters once per node: with ``lower=True`` the running best starts at
  L_T(b) = L(b) = V^{pi_G}_h(b) with the greedy action as the incumbent, and that
  incumbent is returned if no expanded action beats it.  Exact when U is a valid
  bound (U(b, a) >= Q*(b, a)): by induction every expanded action gets its exact
  Q*, so each action either was expanded and did not beat L (Q* <= L) or was cut
  with Q* <= U(b, a) <= L; hence V*(b) <= L = V^{pi_G}_h(b) <= V*(b), and the greedy
  action is optimal.  With ``lower=False``, L_T(b) starts at -inf.
* U enters in the sort and the cut: U(b, a) = R(b, a) + gamma sum_z p(z | b, a)
  U_{h-1}(tau(b, a, z)) with U_0 = 0 and U_h from the bound code (fast/search/bounds.py:
  none = +inf, pu = V_u^{pi_G}_h, pk = V_k^{pi_G}_h with k = h - 1 from the child's
  own cell, whittle / whittle-k = the grid minimum of the Lagrangian bound, plain
  or k-step from the child's own cell, fast/search/whittle.py).  With a Whittle code the
  search moves each touched cell's arm-tree node along with its lazy belief
  (``sense_cell``/``restore_cell`` next to ``touch``/``untouch``).
  Actions are sorted by U decreasing, ties by index (a stable sort), and expanded while
  U(b, a_i) > L_T(b), strictly: the first failure prunes the rest, as U is sorted.
  At h = 1, U(b, a) = R(b, a) = Q_1(b, a) (no bound code changes the last step), so
  with ``lower`` every last-step action is cut (L_T(b) = max_a R(b, a) already)
  and V_1 is exact.
* An expanded action replaces the incumbent only if it is larger by more than
  TIE_TOLERANCE (exact ties stay with the earlier action, fast/model/information.py).

What is checked.  tests/test_fast_planners.py::test_fast_values_equal_the_exact_values:
with ``bound="none"`` the value is V* and the counts are those of exhaustive
search; with ``pu``/``pk`` the greedy bounds are not valid in general
(fast/search/bounds.py), so it asserts only V^{pi_G} <= value = the Q the search computed
for the returned action <= Q*(b, action) <= V* (every value RTBSS returns is the
value of a policy it can follow); with ``whittle``/``whittle-k`` (valid bounds) the
value is V* and the action is exactly optimal, there and in
tests/test_fast_whittle.py (``test_rtbss_whittle_is_optimal``,
``test_counterexamples``; ``test_search_bounds_equal_the_exact_ones`` checks every
recorded U(b, a) against the exact bound).
tests/test_fast_6x6.py::test_rtbss_equals_a_plain_rtbss_on_the_grid replays this
docstring in plain Python on the 6 x 6 grid: same value, action, expanded and pruned counts.

Counts follow fast/search/exhaustive.py: an action node is a (b, a) that was expanded
(Q evaluated); a pruned action is counted separately (``pruned_nodes``); the
belief nodes are the root and the children of expanded action nodes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from mabsense.fast.model.belief import LazyBelief, likelihoods, posterior, touch, untouch
from mabsense.fast.model.information import TIE_TOLERANCE, fill_memo, memo_lookup
from mabsense.fast.search.bound_registry import (
    BOUND_NONE,
    BOUND_WHITTLE,
    BOUND_WHITTLE_K,
    bound_by_code,
    bound_code,
)
from mabsense.fast.search.bounds import greedy_index, node_bounds
from mabsense.fast.search.decision import Decision
from mabsense.fast.search.exhaustive import SearchResult, run_search, tree_decision
from mabsense.fast.search.search_bounds import SearchBounds, search_bounds
from mabsense.fast.search.tree import (
    ACTION,
    ACTION_NODES,
    BAD_BOUNDS,
    BELIEF,
    BELIEF_NODES,
    PRUNED_NODES,
    Trace,
    add_node,
)
from mabsense.fast.search.whittle import restore_cell, sense_cell

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = ["decision", "search"]

#: Rows of Trace.rows[d]: s, R, U(b, a), searched Q; row 4 holds L(b) in column 0.
S_ROW, R_ROW, U_ROW, Q_ROW, L_ROW = 0, 1, 2, 3, 4


@njit(cache=True, inline="always")
def _sort_by_bound(u: np.ndarray, order: np.ndarray, n: int) -> None:
    """order[:n] = indices of u[:n] by decreasing u, ties by index (insertion sort)."""
    for k in range(n):
        i = k
        while i > 0 and u[order[i - 1]] < u[k]:
            order[i] = order[i - 1]
            i -= 1
        order[i] = k


@njit(cache=True, inline="always")
def _count_bad_bounds(tr: Trace, d: int, n: int, code: int, lower: bool, value: float) -> None:
    """Count bounds that are not numbers: a cut on NaN (or on a spurious inf) is arbitrary.

    U(b, a) must be a real number, or +inf for BOUND_NONE; L(b) a real number, or
    -inf without ``lower``.  Checked by tests/test_fast_planners.py::
    test_rtbss_refuses_bounds_that_are_not_numbers.
    """
    for j in range(n):
        u = tr.rows[d, U_ROW, j]
        if np.isnan(u) or u == -np.inf or (u == np.inf and code != BOUND_NONE):
            tr.counts[BAD_BOUNDS] += 1
    if np.isnan(value) or value == np.inf or (lower and value == -np.inf):
        tr.counts[BAD_BOUNDS] += 1


@njit(cache=True)
def _prune(b: LazyBelief, tr: Trace, x: int, d: int, k: int, me: int) -> None:
    """Count (and record) the actions order[d][k:] as pruned."""
    n = b.n_actions[x]
    tr.counts[PRUNED_NODES] += n - k
    if tr.on:
        for kk in range(k, n):
            j = tr.order[d, kk]
            cut = add_node(tr, ACTION, me, d, b.actions[x, j], -1, np.nan)
            tr.upper[cut] = tr.rows[d, U_ROW, j]
            tr.pruned[cut] = True


@njit(cache=True)
def _expand(b: LazyBelief, tr: Trace, x: int, d: int, sb: SearchBounds, me: int) -> float:
    """L_T(b) at a lazy belief of depth d in cell x, h = T - d >= 1 (module docstring).

    Leaves s, R, U and the searched Q (NaN if not expanded) of each action in
    tr.rows[d], L(b) in tr.rows[d, 4, 0] and the chosen index in tr.best[d].
    ``sb`` is the search's bound bundle (fast/search/search_bounds.py).  Fields are read
    where they are used (fast/model/belief.py, performance notes).  With a Whittle
    bound, ``sb.whittle`` follows every touch (``sense_cell``).
    """
    code, lower = sb.code, sb.lower
    h, n = b.horizon - d, b.n_actions[x]
    for j in range(n):
        a = b.actions[x, j]
        s, r, found = memo_lookup(b, a, d)
        if not found:
            s, r = fill_memo(b, a, d)
        tr.rows[d, S_ROW, j], tr.rows[d, R_ROW, j], tr.rows[d, Q_ROW, j] = s, r, np.nan
    value = node_bounds(sb, b, x, d, tr.rows[d])  # U(b, a) into U_ROW; L(b)
    _count_bad_bounds(tr, d, n, code, lower, value)
    arg = greedy_index(tr.rows[d, R_ROW], n) if lower else -1
    tr.rows[d, L_ROW, 0] = value
    _sort_by_bound(tr.rows[d, U_ROW], tr.order[d], n)
    if tr.on:
        tr.lower[me] = value if lower else np.nan
        tr.upper[me] = tr.rows[d, U_ROW, tr.order[d, 0]]
    whittle = code in (BOUND_WHITTLE, BOUND_WHITTLE_K)
    for k in range(n):
        j = tr.order[d, k]
        if not tr.rows[d, U_ROW, j] > value:  # U sorted: later actions have U <= L_T(b) too
            _prune(b, tr, x, d, k, me)
            break
        a, s = b.actions[x, j], tr.rows[d, S_ROW, j]
        tr.counts[ACTION_NODES] += 1
        node = add_node(tr, ACTION, me, d, a, -1, np.nan) if tr.on else -1
        pz0, pz1 = likelihoods(b, s)
        future = 0.0
        for z in range(2):
            eta = pz0 if z == 0 else pz1
            if eta > 0.0:
                tr.counts[BELIEF_NODES] += 1
                child = add_node(tr, BELIEF, node, d + 1, a, z, eta) if tr.on else -1
                below = 0.0
                if h > 1:
                    old = touch(b, a, posterior(b, s, z, eta), d + 1)
                    saved = sense_cell(sb.whittle, a, d, z) if whittle else 0
                    below = _expand(b, tr, a, d + 1, sb, child)
                    if whittle:
                        restore_cell(sb.whittle, a, saved)
                    untouch(b, a, old)
                    future += eta * below
                if tr.on:
                    tr.value[child] = below
        q = tr.rows[d, R_ROW, j] + b.gamma * future
        tr.rows[d, Q_ROW, j] = q
        if tr.on:
            tr.value[node] = q
            tr.upper[node] = tr.rows[d, U_ROW, j]
        if q > value + TIE_TOLERANCE:
            value, arg = q, j
    tr.best[d] = arg
    return value


def search(
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    code: int,
    lower: bool,
    record: bool = False,
) -> tuple[SearchResult, dict]:
    """Run RTBSS at ``belief`` (inputs already checked); returns the result and root stats.

    ``q_values`` holds the searched Q of every expanded root action, and for the
    greedy incumbent, when it was returned without being expanded, its greedy
    value L(b) (the value the search returns for it).  The stats hold
    ``upper_bounds`` {a: U(b, a)}, ``root_bound`` U(b) = max_a U(b, a),
    ``lower_bound`` L(b) (None without ``lower``), ``pruned_actions`` (root
    actions not expanded) and ``pruned_nodes``.
    """

    def kernel(b: LazyBelief, t: Trace, me: int) -> float:
        sb = search_bounds(problem, belief, horizon, code, lower)  # timed with the search
        return _expand(b, t, belief.x, 0, sb, me)

    value, tr, rec, seconds = run_search(problem, belief, horizon, record, kernel)
    if tr.counts[BAD_BOUNDS]:
        name = bound_by_code(code).name
        raise FloatingPointError(
            f"RTBSS: {int(tr.counts[BAD_BOUNDS])} bounds were NaN or infinite (bound={name!r}, "
            f"belief {belief!r}); a decision cut on them would be arbitrary"
        )
    actions = problem.action_set(belief.x)
    rows, counts = tr.rows[0], tr.counts
    chosen = actions[int(tr.best[0])]
    searched = {a: float(rows[Q_ROW, j]) for j, a in enumerate(actions)}
    q_values = {a: q for a, q in searched.items() if not np.isnan(q)}
    if chosen not in q_values:
        q_values[chosen] = float(rows[L_ROW, 0])
    upper = {a: float(rows[U_ROW, j]) for j, a in enumerate(actions)}
    stats = {
        "upper_bounds": upper,
        "root_bound": max(upper.values()),
        "lower_bound": float(rows[L_ROW, 0]) if lower else None,
        "pruned_actions": [a for a, q in searched.items() if np.isnan(q)],
        "pruned_nodes": int(counts[PRUNED_NODES]),
    }
    result = SearchResult(
        action=chosen,
        value=float(value),
        q_values=q_values,
        belief_nodes=int(counts[BELIEF_NODES]),
        action_nodes=int(counts[ACTION_NODES]),
        pruned_nodes=int(counts[PRUNED_NODES]),
        seconds=seconds,
        trace=rec,
    )
    return result, stats


def decision(
    problem: FactoredProblem, belief: Belief, horizon: int, *, bound: str, lower: str, tree: bool
) -> Decision:
    """RTBSS's Decision at ``belief`` (``RTBSS.search``; inputs checked by ``plan``) with the
    bound named ``bound`` and the lower bound ``lower`` ("greedy" or "none"); the root stats
    of :func:`search`."""
    result, stats = search(problem, belief, horizon, bound_code(bound), lower == "greedy", tree)
    return tree_decision(result, stats, tree)
