"""Enclosures of the Lagrangian (Whittle) grid minimum of reference/whittle.py, in numba.

At a belief with t decisions left in cell x (eqs. L1-L2 of reference/whittle.py):

    B(lambda) = lambda sum_{k<t} gamma^k + sum_c gamma^{e_c} W_c(lambda),
    W(q)      = max( R(w q) - lambda + gamma sum_z p(z | w q) W(q_z),   (sense)
                     gamma W(r q) ),                                  (rest), W = 0 at 0 steps,

e_c = 0 (plain) or max(d(x, c) - 1, 0) (k variant; cells with e_c >= t contribute 0),
W_c taken at the node reached by e_c rests.  Each cell's *arm tree* holds every
history (rest, or sense and see z) of its marginal over the t steps, with the
enclosures of R and p(z | .) at each node (module ``kernels`` for the formulas); a
backward pass at lambda gives W at every node, the max of two enclosures being an
enclosure.  The bound RTBSS uses is the grid minimum min_j B(lambda_j),
lambda_j = j * (3/4) / 1024 (reference/whittle.py ``lambda_grid(2)``; every lambda_j is
a float exactly).

Enclosing a grid minimum (:func:`_grid_minimum`).  B is convex in lambda (note (v) of
reference/whittle.py), so j -> B_j = B(lambda_j) is a convex sequence: its differences
never decrease.  If B_{j1} <= B_{j1 - 1} then B_j >= B_{j1} for every j < j1; if
B_{j2} <= B_{j2 + 1} then B_j >= B_{j2} for every j > j2.  So when both are certified
(the upper end of one enclosure at most the lower end of the other), or j1 = 0 and
j2 = 1024, min_j B_j = min_{j1 <= j <= j2} B_j, enclosed by [min lo, min hi].  The
window starts at the argmin of the enclosures' midpoints (found by bisection on their
differences; any start is correct) and grows until both ends are certified.

Tests: tests/test_certify.py::test_bound_enclosures_contain_the_exact_bounds (against
``lagrangian_minimum(...).grid_value``, exactly).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mabsense.reference.certify.kernels import (
    likelihood_bounds,
    posterior_bounds,
    reward_bounds,
    sensed_bounds,
)
from mabsense.reference.certify.rounding import add_dn, add_up, mul_dn, mul_up, sub_dn, sub_up
from mabsense.reference.whittle import GRID_POINTS, lambda_grid

__all__ = ["LAMBDAS", "ArmTrees", "arm_trees", "grid_minimum"]

#: lambda_j = j * 3/4096, j = 0..1024, as floats (exact).
LAMBDAS = np.array([float(v) for v in lambda_grid(2)])
LAMBDAS.flags.writeable = False
assert all(float(v) == v for v in lambda_grid(2)), "every grid point is a float exactly"
#: Columns of an arm-tree node: R lo, R hi, p(z=0) lo, hi, p(z=1) lo, hi.
N_FIELDS = 6
#: Children of an arm-tree node: rest, z = 0, z = 1 (-1: none).
N_CHILDREN = 3


@njit(cache=True)
def _tree_size(steps: int) -> int:
    """Nodes of a full arm tree over ``steps`` steps: (3^(steps + 1) - 1) / 2."""
    return (3 ** (steps + 1) - 1) // 2


@njit(cache=True)
def build_tree(km, c, p_lo, p_hi, age, steps, fields, children, left, start) -> int:
    """Write the arm tree of cell c (marginal p, ``age`` rests pending, ``steps`` steps)
    at rows start.. of the arrays, breadth first (children after parents); returns
    the row after the last node.  ``left[n]`` is the number of steps left at node n.
    """
    size = _tree_size(steps)
    belief = np.empty((size, 2))
    ages = np.empty(size, dtype=np.int64)
    belief[0, 0], belief[0, 1], ages[0] = p_lo, p_hi, age
    left[start] = steps
    end = 1
    for k in range(size):
        if k >= end:
            break
        n = start + k
        children[n, 0], children[n, 1], children[n, 2] = -1, -1, -1
        if left[n] == 0:
            continue
        s = sensed_bounds(km, c, belief[k, 0], belief[k, 1], ages[k])
        r = reward_bounds(km, s[0], s[1])
        fields[n, 0], fields[n, 1] = r[0], r[1]
        # rest: the same marginal, one more step of r pending
        belief[end, 0], belief[end, 1], ages[end] = belief[k, 0], belief[k, 1], ages[k] + 1
        children[n, 0] = start + end
        left[start + end] = left[n] - 1
        end += 1
        for z in range(2):
            e = likelihood_bounds(km, z, s[0], s[1])
            fields[n, 2 + 2 * z], fields[n, 3 + 2 * z] = e[0], e[1]
            if e[1] > 0.0:
                post = posterior_bounds(km, z, s[0], s[1])
                belief[end, 0], belief[end, 1], ages[end] = post[0], post[1], 0
                children[n, 1 + z] = start + end
                left[start + end] = left[n] - 1
                end += 1
    return start + end


@njit(cache=True)
def arm_pass(km, lam, fields, children, left, start, end, w) -> None:
    """w[n] = enclosure of W(lambda) at every node n in [start, end) (module docstring)."""
    g_lo, g_hi = km.gamma[0], km.gamma[1]
    for n in range(end - 1, start - 1, -1):
        if left[n] == 0:
            w[n, 0], w[n, 1] = 0.0, 0.0
            continue
        acc_lo, acc_hi = 0.0, 0.0
        for z in range(2):
            child = children[n, 1 + z]
            if child >= 0:
                acc_lo = add_dn(acc_lo, mul_dn(fields[n, 2 + 2 * z], w[child, 0]))
                acc_hi = add_up(acc_hi, mul_up(fields[n, 3 + 2 * z], w[child, 1]))
        sense_lo = add_dn(sub_dn(fields[n, 0], lam), mul_dn(g_lo, acc_lo))
        sense_hi = add_up(sub_up(fields[n, 1], lam), mul_up(g_hi, acc_hi))
        rest = children[n, 0]
        rest_lo, rest_hi = mul_dn(g_lo, w[rest, 0]), mul_up(g_hi, w[rest, 1])
        w[n, 0], w[n, 1] = max(max(sense_lo, rest_lo), 0.0), max(sense_hi, rest_hi)


@njit(cache=True)
def _point(km, j, t, earliest, trees, fields, children, left, w, cache, stamp):
    """Enclosure of B_t(lambda_j) at a belief whose cells' arm trees are ``trees``.

    trees[c] = (start, end) of cell c's tree (t steps, its current marginal);
    earliest[c] = e_c.  Untouched cells' W at their rest nodes are memoised in
    cache[c, j, e] (valid where stamp[c, j] == 1).
    """
    lam = LAMBDAS[j]
    lo = mul_dn(lam, km.discounts[t, 0])
    hi = mul_up(lam, km.discounts[t, 1])
    for c in range(trees.shape[0]):
        e = earliest[c]
        if e >= t:
            continue
        start, end = trees[c, 0], trees[c, 1]
        cached = trees[c, 2] == 1
        if cached and stamp[c, j] == 1:
            w_lo, w_hi = cache[c, j, e, 0], cache[c, j, e, 1]
        else:
            arm_pass(km, lam, fields, children, left, start, end, w)
            node = start
            for k in range(t + 1):
                if cached:
                    cache[c, j, k, 0], cache[c, j, k, 1] = w[node, 0], w[node, 1]
                if k == e:
                    w_lo, w_hi = w[node, 0], w[node, 1]
                if k < t:
                    node = children[node, 0]
            if cached:
                stamp[c, j] = 1
        lo = add_dn(lo, mul_dn(km.gamma_power[e, 0], w_lo))
        hi = add_up(hi, mul_up(km.gamma_power[e, 1], w_hi))
    return lo, hi


@njit(cache=True)
def _grid_minimum(km, t, earliest, trees, fields, children, left, w, cache, stamp):
    """Enclosure of min_j B_t(lambda_j) (module docstring): (lo, hi, j1, j2)."""
    last = LAMBDAS.shape[0] - 1
    values = np.full((last + 1, 2), np.nan)
    args = (km, t, earliest, trees, fields, children, left, w, cache, stamp, values)
    lo, hi = 0, last
    while lo < hi:  # first j whose midpoint difference to j + 1 is > 0
        mid = (lo + hi) // 2
        a0, a1 = _memo_point(mid, *args)
        b0, b1 = _memo_point(mid + 1, *args)
        if (b0 + b1) - (a0 + a1) > 0.0:
            hi = mid
        else:
            lo = mid + 1
    j1 = j2 = lo
    while j1 > 0:
        if _memo_point(j1, *args)[1] <= _memo_point(j1 - 1, *args)[0]:
            break
        j1 -= 1
    while j2 < last:
        if _memo_point(j2, *args)[1] <= _memo_point(j2 + 1, *args)[0]:
            break
        j2 += 1
    out_lo, out_hi = np.inf, np.inf
    for j in range(j1, j2 + 1):
        v = _memo_point(j, *args)
        out_lo, out_hi = min(out_lo, v[0]), min(out_hi, v[1])
    return out_lo, out_hi, j1, j2


@njit(cache=True)
def _memo_point(j, km, t, earliest, trees, fields, children, left, w, cache, stamp, values):
    """B_t(lambda_j) from ``values`` (NaN: not yet evaluated), evaluating it once."""
    if np.isnan(values[j, 0]):
        b = _point(km, j, t, earliest, trees, fields, children, left, w, cache, stamp)
        values[j, 0], values[j, 1] = b[0], b[1]
    return values[j, 0], values[j, 1]


class ArmTrees:
    """The arm trees of every cell at one decision, and the memo of their W.

    Built by :func:`arm_trees` from the root belief: every cell's tree at depth 1
    (its marginal after one step of rest, t = T - 1 steps), shared by every child of
    the root, plus the sensed cell's own tree at each child.
    """

    def __init__(self, km, prior: np.ndarray, steps: int, extra: int) -> None:
        m = prior.shape[0]
        per = _tree_size(steps)
        rows = per * (m + extra)
        self.km, self.steps, self.m = km, steps, m
        self.fields = np.zeros((rows, N_FIELDS))
        self.children = np.full((rows, N_CHILDREN), -1, dtype=np.int64)
        self.left = np.zeros(rows, dtype=np.int64)
        self.w = np.zeros((rows, 2))
        self.trees = np.zeros((m, 3), dtype=np.int64)  # start, end, cached flag
        end = 0
        for c in range(m):
            new = build_tree(
                km,
                c,
                prior[c, 0],
                prior[c, 1],
                1,
                steps,
                self.fields,
                self.children,
                self.left,
                end,
            )
            self.trees[c] = (end, new, 1)
            end = new
        self.end = end
        self.cache = np.zeros((m, LAMBDAS.shape[0], steps + 1, 2))
        self.stamp = np.zeros((m, LAMBDAS.shape[0]), dtype=np.int64)

    def child_minimum(self, cell: int, post: tuple[float, float], variant: str) -> np.ndarray:
        """Enclosure of the grid minimum at the root's child in ``cell`` whose marginal
        of ``cell`` is ``post`` (sensed, age 0) and every other cell rested once."""
        km, t = self.km, self.steps
        end = build_tree(
            km, cell, post[0], post[1], 0, t, self.fields, self.children, self.left, self.end
        )
        trees = self.trees.copy()
        trees[cell] = (self.end, end, 0)
        if variant == "k":
            earliest = np.maximum(km.distance[cell] - 1, 0)
        else:
            earliest = np.zeros(self.m, dtype=np.int64)
        lo, hi, _, _ = _grid_minimum(
            km,
            t,
            earliest,
            trees,
            self.fields,
            self.children,
            self.left,
            self.w,
            self.cache,
            self.stamp,
        )
        return np.array([lo, hi])


def arm_trees(km, prior: np.ndarray, steps: int) -> ArmTrees:
    """The arm trees of a decision at the root belief ``prior`` for ``steps`` = T - 1."""
    return ArmTrees(km, prior, steps, 1)


def grid_minimum(trees: ArmTrees, cell: int, post: tuple[float, float], variant: str):
    """Enclosure (2,) of the Lagrangian grid minimum at one child of the root."""
    return trees.child_minimum(cell, post, variant)


assert LAMBDAS.shape[0] == GRID_POINTS + 1
