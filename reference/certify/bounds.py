"""Enclosures of the RTBSS root bounds U(b0) = max_a U(b0, a) (fast/search/rtbss.py).

    U(b0, a) = R(b0, a) + gamma sum_z p(z | b0, a) U_{T-1}(tau(b0, a, z)),   U_0 = 0,

so U(b0) = V*_1(b0) at T = 1 (every bound code), and at the children:

* ``pu``: U_h = V_u^{pi_G}_h, the greedy value of the universal relaxation;
* ``pk``: U_h = V_k^{pi_G}_h with the action set F^h({a}) of the child's cell a
  (the cells within distance h of a; k = h - 1, reference/relaxations.py);
* ``whittle`` / ``whittle-k``: U_h = the exact grid minimum of the Lagrangian bound,
  plain or k-step from the child's cell (reference/whittle.py ``grid_value``).

These are the exact numbers that the float RTBSS approximates in the records'
``root_bound``.  Greedy choices are certified or hulled (module ``kernels``), the grid
minimum by convexity (module ``arms``).  The exact counterpart is
``exact_mode.exact_root_bound``; tests/test_certify.py checks that every enclosure
contains it (``test_bound_enclosures_contain_the_exact_bounds``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mabsense.reference.certify.arms import arm_trees
from mabsense.reference.certify.exact_mode import BOUND_NAMES
from mabsense.reference.certify.kernels import (
    _difference,
    _relaxed,
    likelihood_bounds,
    posterior_bounds,
    root_tables,
    scale_bounds,
)
from mabsense.reference.certify.model import IntervalModel
from mabsense.reference.certify.rounding import add_dn, add_up, mul_dn, mul_up, sub_up

__all__ = ["RootBound", "root_bound", "root_difference"]


@dataclass(frozen=True)
class RootBound:
    """The enclosure of one root bound and of each U(b0, a).

    Attributes:
        name: the bound code (``pu``, ``pk``, ``whittle``, ``whittle-k``).
        value: (lo, hi) around U(b0) = max_a U(b0, a), nats.
        per_action: {a: (lo, hi)} around U(b0, a).
        uncertified_choices: extra greedy subtrees hulled (0: every greedy choice
            certified; ``kernels.CANDIDATE_BUDGET`` exceeded: trivial enclosure).
    """

    name: str
    value: tuple[float, float]
    per_action: dict[int, tuple[float, float]]
    uncertified_choices: int


def root_bound(model: IntervalModel, name: str) -> RootBound:
    """Enclose the RTBSS root bound ``name`` at b0 = (x0, prior) for T = model.horizon."""
    if name not in BOUND_NAMES:
        raise ValueError(f"bound: expected one of {list(BOUND_NAMES)}, got {name!r}")
    km = model.kernel
    spec, horizon = model.spec, model.horizon
    prior = km.prior
    m = prior.shape[0]
    table = root_tables(km, prior)
    trees = (
        arm_trees(km, prior, horizon - 1) if name.startswith("whittle") and horizon > 1 else None
    )
    variant = "k" if name == "whittle-k" else "plain"
    p = prior.copy()
    t = np.zeros(m, dtype=np.int64)
    touched = np.zeros(m, dtype=np.int64)
    scratch = np.empty((horizon + 1, m, 4))
    budget = np.zeros(1, dtype=np.int64)
    per_action: dict[int, tuple[float, float]] = {}
    for a in spec.actions(spec.x0):
        s_lo, s_hi, r_lo, r_hi = table[a, 0]
        acc_lo, acc_hi = 0.0, 0.0
        if horizon > 1:
            h = horizon - 1
            if name == "pk":
                cells = np.flatnonzero(km.distance[a] <= h).astype(np.int64)
            else:
                cells = np.arange(m, dtype=np.int64)
            for z in (0, 1):
                e_lo, e_hi = likelihood_bounds(km, z, s_lo, s_hi)
                if e_hi <= 0.0:
                    continue
                post = posterior_bounds(km, z, s_lo, s_hi)
                if trees is not None:
                    u_lo, u_hi = trees.child_minimum(a, post, variant)
                else:
                    old = (p[a, 0], p[a, 1], t[a])
                    p[a, 0], p[a, 1], t[a], touched[a] = post[0], post[1], 1, 1
                    u_lo, u_hi = _relaxed(
                        km, p, t, touched, table, cells, len(cells), 1, h, scratch, budget
                    )
                    p[a, 0], p[a, 1], t[a], touched[a] = old[0], old[1], old[2], 0
                acc_lo = add_dn(acc_lo, mul_dn(e_lo, u_lo))
                acc_hi = add_up(acc_hi, mul_up(e_hi, u_hi))
        per_action[a] = (
            add_dn(r_lo, mul_dn(km.gamma[0], acc_lo)),
            add_up(r_hi, mul_up(km.gamma[1], acc_hi)),
        )
    lo = max(v[0] for v in per_action.values())
    hi = max(v[1] for v in per_action.values())
    return RootBound(name, (lo, hi), per_action, int(budget[0]))


def root_difference(
    model: IntervalModel, name: str, optimal: int, q_values: dict[int, tuple[float, float]]
) -> tuple[float, float]:
    """Enclosure of U(b0) - V*(b0) for ``pu`` or ``pk``, with shared steps cancelled.

    For each root action a, U(b0, a) - Q*(b0, a) = gamma sum_z p(z | b0, a) D(tau(b0, a, z))
    with D the greedy-minus-optimal difference at the child (``kernels._difference``:
    exactly 0 where the greedy policy tree of the relaxation is the optimal tree of P).
    With a* = ``optimal`` the certified (unique) optimal action and Q_a = Q*(b0, a),

        U(b0) - V*(b0) = max_a (U(b0, a) - Q_a) + (Q_a - Q_a*)  in
        [Delta_a*, max_a (Delta_a + min(0, Q_a - Q_a*))],

    as Q_a <= Q_a* for every a.  So [0, 0] certifies U(b0) = V*(b0) exactly.
    ``q_values`` are the enclosures of the Q_a.  Requires T >= 2.
    """
    if name not in ("pu", "pk"):
        raise ValueError(f"bound: the difference applies to pu and pk, not {name!r}")
    km = model.kernel
    spec, horizon = model.spec, model.horizon
    if horizon < 2:
        raise ValueError("horizon: the difference needs T >= 2")
    prior = km.prior
    m = prior.shape[0]
    table = root_tables(km, prior)
    p = prior.copy()
    t = np.zeros(m, dtype=np.int64)
    touched = np.zeros(m, dtype=np.int64)
    scratch = np.empty((horizon + 1, m, 4))
    qbuf = np.empty((horizon + 1, km.actions.shape[1], 2))
    counts = np.zeros(1, dtype=np.int64)
    budget = np.zeros(1, dtype=np.int64)
    h = horizon - 1
    deltas: dict[int, tuple[float, float]] = {}
    for a in spec.actions(spec.x0):
        s_lo, s_hi = table[a, 0, 0], table[a, 0, 1]
        if name == "pk":
            cells = np.flatnonzero(km.distance[a] <= h).astype(np.int64)
        else:
            cells = np.arange(m, dtype=np.int64)
        acc_lo, acc_hi = 0.0, 0.0
        for z in (0, 1):
            e_lo, e_hi = likelihood_bounds(km, z, s_lo, s_hi)
            if e_hi <= 0.0:
                continue
            post = posterior_bounds(km, z, s_lo, s_hi)
            old = (p[a, 0], p[a, 1], t[a])
            p[a, 0], p[a, 1], t[a], touched[a] = post[0], post[1], 1, 1
            args = (km, p, t, touched, table, cells, len(cells), int(a), 1, h, scratch, qbuf)
            d_lo, d_hi = _difference(*args, counts, budget)
            p[a, 0], p[a, 1], t[a], touched[a] = old[0], old[1], old[2], 0
            part = scale_bounds(e_lo, e_hi, d_lo, d_hi)
            acc_lo, acc_hi = add_dn(acc_lo, part[0]), add_up(acc_hi, part[1])
        deltas[a] = scale_bounds(km.gamma[0], km.gamma[1], acc_lo, acc_hi)
    star = q_values[optimal]
    lo = deltas[optimal][0]
    hi = max(add_up(deltas[a][1], min(0.0, sub_up(q_values[a][1], star[0]))) for a in deltas)
    return lo, hi
