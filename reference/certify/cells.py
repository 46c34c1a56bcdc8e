"""Interval kernels on n-state cells with a |Z|-ary sensor: V*(b0) and every Q*(b0, a).

Assumptions: a monitoring problem in the general form (module ``model``,
:class:`~mabsense.reference.certify.model.CellsModel`): factored beliefs (Corollary,
eqs. 9-10), cell i with n_i values and a likelihood p(z' | y'_i) over |Z| readings,
action a = move to cell a and sense Y_a.  Every number is a pair (lo, hi) of floats
around the exact value, built only from the operations of module ``rounding`` (Lemmas
1-3 there), so every result encloses the exact number of reference/
(value_iteration.py, factored/value_iteration.py) on the same problem.  Binary problems
use module ``kernels`` (one number per cell, tighter and faster); this module is its
counterpart for a distribution per cell.

For h = T - d decisions left at a belief of depth d in cell x, sensing cell a whose
marginal p was set k = d - t_a steps ago (at the prior, t_a = 0):

    s_j    = sum_y p_y (r_a^k w_a)(y -> j)                        (predictive)
    u_zj   = s_j p(z | j),        eta_z = sum_j u_zj               (eqs. 1, 12)
    R      = sum_z f(eta_z) - sum_j s_j H(Z' | j),  f(x) = -x ln x  (eq. 2)
    p'_zj  = u_zj / (u_zj + sum_{i != j} u_zi)                     (eq. 1)
    Q      = R + gamma sum_z eta_z V(tau(b, a, z)),  V = max_a Q     (eq. 3)

Why each step encloses (checked by tests/test_certify_cells.py against the exact
reference and arb):

V1 (sums of products).  s_j, u_zj, eta_z and the noise term sum_j s_j H(Z' | j) are
   sums of products of non-negative numbers, each increasing in every factor: the sum
   of the products of the lower ends, every operation rounded down (Lemma 1), is below
   the exact value, and the same with the upper ends rounded up is above.  An exact 0
   factor gives an exact 0 (module ``rounding``), so impossible states stay impossible.
   The upper end of a probability is clamped to 1.
V2 (posterior).  g(u, v) = u / (u + v) on u, v >= 0 with u + v > 0 increases in u and
   decreases in v (dg/du = v / (u + v)^2 >= 0, dg/dv = -u / (u + v)^2 <= 0).  With
   u = u_zj and v = sum_{i != j} u_zi in their enclosures (V1), p'_zj lies in
   [g(u_lo, v_hi), g(u_hi, v_lo)]; each numerator is rounded toward and each
   denominator away from the bound (Lemma 1).  u_hi = 0 is an exact 0.
V3 (reward).  sum_z f(eta_z) is enclosed term by term (Lemma 3 on [eta_lo, eta_hi]),
   the noise term by V1, and 0 <= I(Y'_a; Z') <= H(Z') <= ln |Z|, so the ends are
   clamped to [0, ln |Z|] (``max_info`` encloses ln |Z|, from arb).  The entropies
   H(Z' | j) of the likelihood rows are enclosed once from arb (module ``model``).
V4 (search).  max and sums of enclosures are enclosures; an observation whose
   probability encloses only 0 is no branch (as in the reference), one whose
   enclosure merely reaches 0 is kept with weight [0, eta_hi], valid as V >= 0.

A cell's belief is the enclosure of its marginal when last set and its age k; the
chain r_a^k w_a is enclosed once from its exact product (``model.sense_powers``), so a
rest of any length costs one enclosed matrix, as the rest powers of module ``kernels``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mabsense.reference.certify.rounding import (
    add_dn,
    add_up,
    div_dn,
    div_up,
    mul_dn,
    mul_up,
    neg_xlogx_bounds,
    sub_dn,
    sub_up,
)

__all__ = ["exhaustive_root", "predict", "root_tables", "sense"]


@njit(cache=True)
def predict(km, c: int, p: np.ndarray, age: int, out: np.ndarray) -> None:
    """out[j] encloses s_j = sum_y p_y (r_c^age w_c)(y -> j), p enclosing a marginal (V1)."""
    n = km.n_states[c]
    k = km.sense_power
    for j in range(n):
        lo, hi = 0.0, 0.0
        for y in range(n):
            lo = add_dn(lo, mul_dn(p[y, 0], k[c, age, y, j, 0]))
            hi = add_up(hi, mul_up(p[y, 1], k[c, age, y, j, 1]))
        out[j, 0], out[j, 1] = lo, min(hi, 1.0)


@njit(cache=True)
def sense(
    km, c: int, s: np.ndarray, eta: np.ndarray, post: np.ndarray, rest: np.ndarray
) -> tuple[float, float]:
    """Sensing cell c at the predictive s: eta[z] encloses p(z' = z | a, b) (V1),
    post[z] the posterior after z (V2); returns the enclosure of R = I(Y'_c; Z') (V3).
    ``rest`` is scratch (n_c x 2)."""
    n, nz = km.n_states[c], km.like.shape[2]
    like = km.like
    ent_lo, ent_hi = 0.0, 0.0
    for z in range(nz):
        e_lo, e_hi = 0.0, 0.0
        for j in range(n):
            u_lo = mul_dn(s[j, 0], like[c, j, z, 0])
            u_hi = mul_up(s[j, 1], like[c, j, z, 1])
            post[z, j, 0], post[z, j, 1] = u_lo, u_hi
            e_lo, e_hi = add_dn(e_lo, u_lo), add_up(e_hi, u_hi)
        eta[z, 0], eta[z, 1] = e_lo, min(e_hi, 1.0)
        f = neg_xlogx_bounds(e_lo, min(e_hi, 1.0))
        ent_lo, ent_hi = add_dn(ent_lo, f[0]), add_up(ent_hi, f[1])
        for j in range(n):  # v = sum_{i != j} u_zi, before the u are replaced
            v_lo, v_hi = 0.0, 0.0
            for i in range(n):
                if i != j:
                    v_lo, v_hi = add_dn(v_lo, post[z, i, 0]), add_up(v_hi, post[z, i, 1])
            rest[j, 0], rest[j, 1] = v_lo, v_hi
        for j in range(n):
            u_lo, u_hi = post[z, j, 0], post[z, j, 1]
            lo = div_dn(u_lo, add_up(u_lo, rest[j, 1])) if u_lo > 0.0 else 0.0
            if u_hi == 0.0:
                hi = 0.0
            else:
                den = add_dn(u_hi, rest[j, 0])
                hi = div_up(u_hi, den) if den > 0.0 else 1.0
            post[z, j, 0], post[z, j, 1] = max(lo, 0.0), min(hi, 1.0)
    noise_lo, noise_hi = 0.0, 0.0
    for j in range(n):
        noise_lo = add_dn(noise_lo, mul_dn(s[j, 0], km.noise[c, j, 0]))
        noise_hi = add_up(noise_hi, mul_up(s[j, 1], km.noise[c, j, 1]))
    lo = max(sub_dn(ent_lo, noise_hi), 0.0)  # <= R <= ln |Z| <= max_info[1]
    hi = min(sub_up(ent_hi, noise_lo), km.max_info[1])
    return lo, hi


@njit(cache=True)
def root_tables(km, prior: np.ndarray):
    """For every cell c and depth d, sensing c untouched since b0: eta, the posteriors
    and R (tables (m, T, Z, 2), (m, T, Z, N, 2), (m, T, 2))."""
    m, horizon, n, nz = prior.shape[0], km.horizon, prior.shape[1], km.like.shape[2]
    s = np.zeros((n, 2))
    table_e = np.zeros((m, horizon, nz, 2))
    table_p = np.zeros((m, horizon, nz, n, 2))
    table_r = np.zeros((m, horizon, 2))
    rest = np.zeros((n, 2))
    for c in range(m):
        for d in range(horizon):
            predict(km, c, prior[c], d, s)
            r = sense(km, c, s, table_e[c, d], table_p[c, d], rest)
            table_r[c, d, 0], table_r[c, d, 1] = r[0], r[1]
    return table_e, table_p, table_r


@njit(cache=True)
def _value(km, p, t, touched, tables, x, d, q_out, counts, record, buffers):
    """Enclosure of V*_h at the current belief (cell x, depth d, h = T - d >= 1), V4.

    ``p[c]`` encloses cell c's marginal when last set (at depth t[c]); at depth
    ``record`` the enclosures of Q*(b, a_j) go to q_out[j]; counts[0] counts action
    nodes.  ``buffers`` = (s, eta, post, saved, rest), one slice per depth.
    """
    table_e, table_p, table_r = tables
    sbuf, ebuf, pbuf, saved, rest = buffers
    h = km.horizon - d
    best_lo, best_hi = -np.inf, -np.inf
    for j in range(km.n_actions[x]):
        a = km.actions[x, j]
        n = km.n_states[a]
        counts[0] += 1
        if touched[a] == 0:
            eta, post = table_e[a, d], table_p[a, d]
            r_lo, r_hi = table_r[a, d, 0], table_r[a, d, 1]
        else:
            predict(km, a, p[a], d - t[a], sbuf[d])
            eta, post = ebuf[d], pbuf[d]
            r_lo, r_hi = sense(km, a, sbuf[d], eta, post, rest)
        acc_lo, acc_hi = 0.0, 0.0
        if h > 1:
            for z in range(eta.shape[0]):
                if eta[z, 1] > 0.0:
                    saved[d, :n] = p[a, :n]
                    old_t = t[a]
                    p[a, :n] = post[z, :n]
                    t[a] = d + 1
                    touched[a] += 1
                    v_lo, v_hi = _value(
                        km, p, t, touched, tables, a, d + 1, q_out, counts, record, buffers
                    )
                    touched[a] -= 1
                    p[a, :n] = saved[d, :n]
                    t[a] = old_t
                    acc_lo = add_dn(acc_lo, mul_dn(eta[z, 0], v_lo))
                    acc_hi = add_up(acc_hi, mul_up(eta[z, 1], v_hi))
        q_lo = add_dn(r_lo, mul_dn(km.gamma[0], acc_lo))
        q_hi = add_up(r_hi, mul_up(km.gamma[1], acc_hi))
        if d == record:
            q_out[j, 0], q_out[j, 1] = q_lo, q_hi
        best_lo, best_hi = max(best_lo, q_lo), max(best_hi, q_hi)
    return best_lo, best_hi


def _buffers(km, prior: np.ndarray):
    horizon, n, nz = km.horizon, prior.shape[1], km.like.shape[2]
    return (
        np.zeros((horizon + 1, n, 2)),
        np.zeros((horizon + 1, nz, 2)),
        np.zeros((horizon + 1, nz, n, 2)),
        np.zeros((horizon + 1, n, 2)),
        np.zeros((n, 2)),
    )


def exhaustive_root(km, prior: np.ndarray, x0: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Enclosures of V*_T(b0) (shape (2,)) and of Q*_T(b0, a) for a in A(x0) (shape (n, 2)).

    b0 = (x0, prior), ``prior[c, y]`` enclosing b0(Y_c = y); also returns the number of
    action nodes evaluated.  Entered from Python only, as ``kernels.exhaustive_root``
    (numba issue #6713).
    """
    m = prior.shape[0]
    p = prior.copy()
    t = np.zeros(m, dtype=np.int64)
    touched = np.zeros(m, dtype=np.int64)
    tables = root_tables(km, prior)
    q_out = np.empty((km.n_actions[x0], 2))
    counts = np.zeros(1, dtype=np.int64)
    buffers = _buffers(km, prior)
    v_lo, v_hi = _value(km, p, t, touched, tables, int(x0), 0, q_out, counts, 0, buffers)
    return np.array([v_lo, v_hi]), q_out, int(counts[0])
