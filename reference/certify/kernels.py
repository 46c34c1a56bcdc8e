"""Interval kernels: enclosures of V*, Q*(b0, a) and the RTBSS root bounds, in numba.

Assumptions: a monitoring problem (module ``model``): factored beliefs, binary cells,
|Z| = 2, action a = move to cell a and sense Y_a.  Every number is a pair (lo, hi) of
floats around the exact value, built only from the operations of module ``rounding``
(Lemmas 1-3 there), so every result is a rigorous enclosure of the exact number of
reference/ (value_iteration.py, relaxations.py, whittle.py) on the same problem.

The recursions are those of the reference, applied to enclosures.  For h = T - d
decisions left at a belief b of depth d in cell x:

    s     = w_a(r_a^n(p_a))                (n = d - t_a steps of rest since cell a was set)
    eta_z = (1 - s) p(z | 0) + s p(z | 1)                                     (eq. 12)
    R     = f(eta_0) + f(eta_1) - ((1 - s) H(Z'|0) + s H(Z'|1)),  f(x) = -x ln x  (eq. 2)
    p'_z  = s p(z | 1) / eta_z                                                (eq. 1)
    Q     = R + gamma sum_z eta_z V(tau(b, a, z)),  V = max_a Q               (eq. 3)

Each step is monotone in its enclosed inputs (``rounding.mix_bounds``; the posterior
increases with s and p(z | 1) and decreases with p(z | 0)), so it is evaluated at the
matching ends; max and sums of enclosures are enclosures.  An observation whose
probability encloses only 0 is no branch (as in the reference); one whose enclosure
merely reaches 0 is kept with weight in [0, eta_hi], which is valid as V >= 0.

Greedy values (the paper's bounds, relaxations.py).  pi_G takes argmax_c R(b, c) with
exact ties to the lowest index.  With enclosures the argmax is *certified* when one
candidate's lower end beats every other upper end; otherwise every cell whose upper
end reaches the best lower end is a candidate, the exact choice is among them, and the
enclosure of V^{pi_G} is the hull over the candidates' subtrees (``_relaxed``).  A
budget (:data:`CANDIDATE_BUDGET`) caps such branching; past it the kernel returns
the trivial enclosure [0, ln 2 sum_k gamma^k], which the caller refines (arb, exact).

Lagrangian bound (whittle.py, eqs. L1-L2).  W_c(lambda) = max(sense, rest) per arm
node, exactly as the reference's arm value iteration, over each cell's arm tree; the
grid minimum min_j B(lambda_j) is enclosed by convexity (note (v) of whittle.py): B
restricted to the equally spaced grid is a convex sequence, so if B_{j1} <= B_{j1-1}
and B_{j2} <= B_{j2+1} are certified (upper end of one below the lower end of the
other), the minimum over the whole grid is the minimum over [j1, j2], enclosed by
[min lo, min hi] (``_grid_minimum``).  The window starts at the float-midpoint argmin
found by bisection and grows until both ends are certified or reach the grid's ends.

Tests: tests/test_certify.py (``test_enclosures_contain_the_exact_values``,
``test_bound_enclosures_contain_the_exact_bounds``, ``test_fast_values_lie_inside``)
and tests/test_certify_rounding.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mabsense.reference.certify.rounding import (
    LN2,
    add_dn,
    add_up,
    div_dn,
    div_up,
    mix_bounds,
    mul_dn,
    mul_up,
    neg_xlogx_bounds,
    sub_dn,
    sub_up,
)

__all__ = [
    "CANDIDATE_BUDGET",
    "exhaustive_root",
    "greedy_minus_optimal",
    "relaxed_greedy_root",
    "scale_bounds",
]

#: Largest number of extra subtrees (uncertified greedy choices) one greedy value may
#: branch into before the kernel gives up with the trivial enclosure.
CANDIDATE_BUDGET = 256
#: Columns of the per-cell tables: s lower, s upper, R lower, R upper.
S_LO, S_HI, R_LO, R_HI = 0, 1, 2, 3


# -- one cell ------------------------------------------------------------------------


@njit(cache=True)
def reward_bounds(km, s_lo: float, s_hi: float) -> tuple[float, float]:
    """R = I(Y'_a; Z') enclosed from s = p(y'_a = 1 | a, b) in [s_lo, s_hi] (eq. 2)."""
    e0 = mix_bounds(
        s_lo, s_hi, km.like[0, 0, 0], km.like[0, 0, 1], km.like[0, 1, 0], km.like[0, 1, 1]
    )
    e1 = mix_bounds(
        s_lo, s_hi, km.like[1, 0, 0], km.like[1, 0, 1], km.like[1, 1, 0], km.like[1, 1, 1]
    )
    f0 = neg_xlogx_bounds(e0[0], min(e0[1], 1.0))
    f1 = neg_xlogx_bounds(e1[0], min(e1[1], 1.0))
    noise = mix_bounds(s_lo, s_hi, km.noise[0, 0], km.noise[0, 1], km.noise[1, 0], km.noise[1, 1])
    lo = sub_dn(add_dn(f0[0], f1[0]), noise[1])
    hi = sub_up(add_up(f0[1], f1[1]), noise[0])
    return max(lo, 0.0), min(hi, LN2[1])


@njit(cache=True)
def sensed_bounds(km, c: int, p_lo: float, p_hi: float, age: int) -> tuple[float, float]:
    """s = w_c(r_c^age(p)) enclosed, p = P(Y_c = 1) in [p_lo, p_hi] age steps ago."""
    rp = km.rest_power
    q = mix_bounds(
        p_lo, p_hi, rp[c, age, 0, 0], rp[c, age, 0, 1], rp[c, age, 1, 0], rp[c, age, 1, 1]
    )
    w = km.sensed
    s = mix_bounds(q[0], min(q[1], 1.0), w[c, 0, 0], w[c, 0, 1], w[c, 1, 0], w[c, 1, 1])
    return s[0], min(s[1], 1.0)


@njit(cache=True)
def rested_bounds(km, c: int, p_lo: float, p_hi: float, age: int) -> tuple[float, float]:
    """r_c^age(p) enclosed: the marginal of cell c after ``age`` steps of rest."""
    rp = km.rest_power
    q = mix_bounds(
        p_lo, p_hi, rp[c, age, 0, 0], rp[c, age, 0, 1], rp[c, age, 1, 0], rp[c, age, 1, 1]
    )
    return q[0], min(q[1], 1.0)


@njit(cache=True)
def likelihood_bounds(km, z: int, s_lo: float, s_hi: float) -> tuple[float, float]:
    """p(z' = z | a, b) = (1 - s) p(z | 0) + s p(z | 1) enclosed (eq. 12)."""
    e = mix_bounds(
        s_lo, s_hi, km.like[z, 0, 0], km.like[z, 0, 1], km.like[z, 1, 0], km.like[z, 1, 1]
    )
    return e[0], min(e[1], 1.0)


@njit(cache=True)
def posterior_bounds(km, z: int, s_lo: float, s_hi: float) -> tuple[float, float]:
    """P(y'_a = 1 | z', a, b) = s p(z|1) / ((1 - s) p(z|0) + s p(z|1)) enclosed (eq. 1).

    Increasing in s and p(z|1), decreasing in p(z|0): the lower end is taken at
    (s_lo, p(z|1)_lo, p(z|0)_hi), the upper at (s_hi, p(z|1)_hi, p(z|0)_lo), each
    numerator rounded toward and each denominator away from the bound (Lemma 1).
    """
    l0, l1 = km.like[z, 0], km.like[z, 1]
    num = mul_dn(s_lo, l1[0])
    den = add_up(mul_up(sub_up(1.0, s_lo), l0[1]), mul_up(s_lo, l1[0]))
    lo = div_dn(num, den) if num > 0.0 else 0.0
    num = mul_up(s_hi, l1[1])
    den = add_dn(mul_dn(max(sub_dn(1.0, s_hi), 0.0), l0[0]), mul_dn(s_hi, l1[1]))
    hi = div_up(num, den) if den > 0.0 else 1.0
    return max(lo, 0.0), min(hi, 1.0)


@njit(cache=True)
def root_tables(km, prior: np.ndarray) -> np.ndarray:
    """table[c, d] = (s_lo, s_hi, R_lo, R_hi) of sensing cell c at depth d, untouched."""
    m, horizon = prior.shape[0], km.horizon
    table = np.empty((m, horizon, 4))
    for c in range(m):
        for d in range(horizon):
            s = sensed_bounds(km, c, prior[c, 0], prior[c, 1], d)
            r = reward_bounds(km, s[0], s[1])
            table[c, d, 0], table[c, d, 1], table[c, d, 2], table[c, d, 3] = s[0], s[1], r[0], r[1]
    return table


@njit(cache=True)
def cell_bounds(
    km, p: np.ndarray, t: np.ndarray, touched: np.ndarray, table: np.ndarray, c: int, d: int
) -> tuple[float, float, float, float]:
    """(s_lo, s_hi, R_lo, R_hi) of sensing cell c at depth d in the current belief."""
    if touched[c] == 0:
        return table[c, d, 0], table[c, d, 1], table[c, d, 2], table[c, d, 3]
    s = sensed_bounds(km, c, p[c, 0], p[c, 1], d - t[c])
    r = reward_bounds(km, s[0], s[1])
    return s[0], s[1], r[0], r[1]


# -- V* and Q*(b0, a): exhaustive search -----------------------------------------------


@njit(cache=True)
def _value(km, p, t, touched, table, x, d, q_out, counts, record):
    """Enclosure of V*_h at the current belief (cell x, depth d, h = T - d >= 1).

    At depth ``record`` the enclosures of Q*(b, a_j) go to q_out[j].  counts[0] counts
    action nodes.
    """
    h = km.horizon - d
    best_lo, best_hi = -np.inf, -np.inf
    for j in range(km.n_actions[x]):
        a = km.actions[x, j]
        s_lo, s_hi, r_lo, r_hi = cell_bounds(km, p, t, touched, table, a, d)
        counts[0] += 1
        acc_lo, acc_hi = 0.0, 0.0
        if h > 1:
            for z in range(2):
                e_lo, e_hi = likelihood_bounds(km, z, s_lo, s_hi)
                if e_hi > 0.0:
                    post = posterior_bounds(km, z, s_lo, s_hi)
                    old_lo, old_hi, old_t = p[a, 0], p[a, 1], t[a]
                    p[a, 0], p[a, 1], t[a] = post[0], post[1], d + 1
                    touched[a] += 1
                    v_lo, v_hi = _value(km, p, t, touched, table, a, d + 1, q_out, counts, record)
                    touched[a] -= 1
                    p[a, 0], p[a, 1], t[a] = old_lo, old_hi, old_t
                    acc_lo = add_dn(acc_lo, mul_dn(e_lo, v_lo))
                    acc_hi = add_up(acc_hi, mul_up(e_hi, v_hi))
        q_lo = add_dn(r_lo, mul_dn(km.gamma[0], acc_lo))
        q_hi = add_up(r_hi, mul_up(km.gamma[1], acc_hi))
        if d == record:
            q_out[j, 0], q_out[j, 1] = q_lo, q_hi
        best_lo, best_hi = max(best_lo, q_lo), max(best_hi, q_hi)
    return best_lo, best_hi


def exhaustive_root(km, prior: np.ndarray, x0: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Enclosures of V*_T(b0) (shape (2,)) and of Q*_T(b0, a) for a in A(x0) (shape (n, 2)).

    b0 = (x0, prior); also returns the number of action nodes evaluated.  Recursive
    kernels are entered from Python only (a literal argument from jitted code would
    compile a second signature, and numba's cache of recursive functions with two
    signatures segfaults: numba issue #6713, as in fast/search/exhaustive.py).
    """
    m = prior.shape[0]
    p = prior.copy()
    t = np.zeros(m, dtype=np.int64)
    touched = np.zeros(m, dtype=np.int64)
    table = root_tables(km, prior)
    q_out = np.empty((km.n_actions[x0], 2))
    counts = np.zeros(1, dtype=np.int64)
    v_lo, v_hi = _value(km, p, t, touched, table, int(x0), 0, q_out, counts, 0)
    return np.array([v_lo, v_hi]), q_out, int(counts[0])


# -- greedy values of the relaxations (pu, pk) -----------------------------------------


@njit(cache=True)
def _scan_cells(km, p, t, touched, table, cells, n_cells, d, scratch):
    """Enclose the sensing bounds of cells[:n_cells] at depth d into scratch[d, i] as
    (s_lo, s_hi, r_lo, r_hi) (``cell_bounds``); returns the best lower end of the rewards,
    max_i r_lo (the candidates of a greedy choice are the cells whose r_hi reaches it)."""
    best_lo = -np.inf
    for i in range(n_cells):
        s_lo, s_hi, r_lo, r_hi = cell_bounds(km, p, t, touched, table, cells[i], d)
        scratch[d, i, 0] = s_lo
        scratch[d, i, 1] = s_hi
        scratch[d, i, 2] = r_lo
        scratch[d, i, 3] = r_hi
        best_lo = max(best_lo, r_lo)
    return best_lo


@njit(cache=True)
def _relaxed(km, p, t, touched, table, cells, n_cells, d, h, scratch, budget):
    """Enclosure of V^{pi_G}_h of the relaxation with the fixed action set cells[:n_cells].

    The belief is the current one at depth d; D_Y moves every cell (the rest chains),
    the sensed one by w and the Bayes update.  Uncertified argmax: hull over candidates
    (module docstring); budget[0] counts the extra subtrees, past CANDIDATE_BUDGET the
    result is the trivial enclosure.
    """
    if h == 0:
        return 0.0, 0.0
    best_lo = _scan_cells(km, p, t, touched, table, cells, n_cells, d, scratch)
    out_lo, out_hi = np.inf, -np.inf
    first = True
    for i in range(n_cells):
        if scratch[d, i, 3] < best_lo:
            continue
        if not first:
            budget[0] += 1
            if budget[0] > CANDIDATE_BUDGET:
                return 0.0, mul_up(LN2[1], km.discounts[h, 1])
        first = False
        c = cells[i]
        s_lo, s_hi = scratch[d, i, 0], scratch[d, i, 1]
        acc_lo, acc_hi = 0.0, 0.0
        if h > 1:
            for z in range(2):
                e_lo, e_hi = likelihood_bounds(km, z, s_lo, s_hi)
                if e_hi > 0.0:
                    post = posterior_bounds(km, z, s_lo, s_hi)
                    old_lo, old_hi, old_t = p[c, 0], p[c, 1], t[c]
                    p[c, 0], p[c, 1], t[c] = post[0], post[1], d + 1
                    touched[c] += 1
                    v_lo, v_hi = _relaxed(
                        km, p, t, touched, table, cells, n_cells, d + 1, h - 1, scratch, budget
                    )
                    touched[c] -= 1
                    p[c, 0], p[c, 1], t[c] = old_lo, old_hi, old_t
                    acc_lo = add_dn(acc_lo, mul_dn(e_lo, v_lo))
                    acc_hi = add_up(acc_hi, mul_up(e_hi, v_hi))
        v_lo = add_dn(scratch[d, i, 2], mul_dn(km.gamma[0], acc_lo))
        v_hi = add_up(scratch[d, i, 3], mul_up(km.gamma[1], acc_hi))
        out_lo, out_hi = min(out_lo, v_lo), max(out_hi, v_hi)
    return out_lo, out_hi


def relaxed_greedy_root(km, prior: np.ndarray, x0: int, radius: int, horizon: int):
    """Enclosure of V^{pi_G}_horizon(b0) of P_u (radius < 0) or of the relaxation whose
    action set is the cells within graph distance ``radius`` of x0 (P_k with k = radius - 1).

    Returns (enclosure (2,), extra subtrees used by uncertified greedy choices).
    """
    m = prior.shape[0]
    cells = np.array(
        [c for c in range(m) if radius < 0 or km.distance[x0, c] <= radius], dtype=np.int64
    )
    p = prior.copy()
    t = np.zeros(m, dtype=np.int64)
    touched = np.zeros(m, dtype=np.int64)
    table = root_tables(km, prior)
    scratch = np.empty((km.horizon + 1, m, 4))
    budget = np.zeros(1, dtype=np.int64)
    lo, hi = _relaxed(km, p, t, touched, table, cells, len(cells), 0, horizon, scratch, budget)
    return np.array([lo, hi]), int(budget[0])


# -- greedy value minus optimal value, with shared steps cancelled exactly -------------


@njit(cache=True)
def scale_bounds(k_lo: float, k_hi: float, v_lo: float, v_hi: float) -> tuple[float, float]:
    """Enclosure of k v for k in [k_lo, k_hi] with k >= 0 and v of any sign."""
    lo = mul_dn(k_lo, v_lo) if v_lo >= 0.0 else mul_dn(k_hi, v_lo)
    hi = mul_up(k_hi, v_hi) if v_hi >= 0.0 else mul_up(k_lo, v_hi)
    return lo, hi


@njit(cache=True)
def _difference(km, p, t, touched, table, cells, n_cells, x, d, h, scratch, qbuf, counts, budget):
    """Enclosure of V^{pi_G}_h(b) - V*_h(b): the greedy value of the relaxation with
    action set cells[:n_cells] minus the optimal value of P from cell x, at the current
    belief (depth d).

    Where the greedy choice is certified (one candidate) and equals the certified
    optimal action of P (one candidate), both values are R(b, c) + gamma sum_z p(z | b, c)
    (value of the child) with the same R, the same p(z | b, c) and the same children,
    so their difference is exactly gamma sum_z p(z | b, c) (difference at the child):
    R cancels, and a difference that is 0 at every leaf stays exactly [0, 0] (products
    and sums with an exact 0 are exact, module ``rounding``).  Elsewhere the difference
    is that of the two enclosures.  So an exact 0 means identical policy trees, hence
    V^{pi_G}_h(b) = V*_h(b) exactly.
    """
    if h == 0:
        return 0.0, 0.0
    best_lo = _scan_cells(km, p, t, touched, table, cells, n_cells, d, scratch)
    greedy, index, found = -1, -1, 0
    for i in range(n_cells):
        if scratch[d, i, 3] >= best_lo:
            greedy, index, found = cells[i], i, found + 1
    v_lo, v_hi = _value(km, p, t, touched, table, x, d, qbuf[d], counts, d)
    optimal, chosen = -1, 0
    for j in range(km.n_actions[x]):
        if qbuf[d, j, 1] >= v_lo:
            optimal, chosen = km.actions[x, j], chosen + 1
    if found == 1 and chosen == 1 and optimal == greedy:
        s_lo, s_hi = scratch[d, index, 0], scratch[d, index, 1]
        acc_lo, acc_hi = 0.0, 0.0
        for z in range(2):
            e_lo, e_hi = likelihood_bounds(km, z, s_lo, s_hi)
            if e_hi > 0.0:
                post = posterior_bounds(km, z, s_lo, s_hi)
                c = greedy
                old_lo, old_hi, old_t = p[c, 0], p[c, 1], t[c]
                p[c, 0], p[c, 1], t[c] = post[0], post[1], d + 1
                touched[c] += 1
                dl, dh = _difference(
                    km,
                    p,
                    t,
                    touched,
                    table,
                    cells,
                    n_cells,
                    c,
                    d + 1,
                    h - 1,
                    scratch,
                    qbuf,
                    counts,
                    budget,
                )
                touched[c] -= 1
                p[c, 0], p[c, 1], t[c] = old_lo, old_hi, old_t
                part = scale_bounds(e_lo, e_hi, dl, dh)
                acc_lo, acc_hi = add_dn(acc_lo, part[0]), add_up(acc_hi, part[1])
        return scale_bounds(km.gamma[0], km.gamma[1], acc_lo, acc_hi)
    u_lo, u_hi = _relaxed(km, p, t, touched, table, cells, n_cells, d, h, scratch, budget)
    return sub_dn(u_lo, v_hi), sub_up(u_hi, v_lo)


def greedy_minus_optimal(km, prior: np.ndarray, x0: int, radius: int, horizon: int):
    """Enclosure of V^{pi_G}_horizon(b0) - V*_horizon(b0) (``_difference``), with the
    action set of :func:`relaxed_greedy_root` (radius < 0: every cell, P_u)."""
    m = prior.shape[0]
    cells = np.array(
        [c for c in range(m) if radius < 0 or km.distance[x0, c] <= radius], dtype=np.int64
    )
    p = prior.copy()
    t = np.zeros(m, dtype=np.int64)
    touched = np.zeros(m, dtype=np.int64)
    table = root_tables(km, prior)
    scratch = np.empty((km.horizon + 1, m, 4))
    qbuf = np.empty((km.horizon + 1, km.actions.shape[1], 2))
    counts = np.zeros(1, dtype=np.int64)
    budget = np.zeros(1, dtype=np.int64)
    args = (km, p, t, touched, table, cells, len(cells), int(x0), 0, horizon, scratch, qbuf)
    lo, hi = _difference(*args, counts, budget)
    return np.array([lo, hi]), int(budget[0])
