"""The reward R(b, a) = I(Y'; Z' | a) of eq. (2) on factored beliefs, in nats.

By the Corollary (eq. 10) only the sensed cell matters, and by the symmetry of
mutual information (the form reference/information.py uses)

    R(b, a) = H(Z') - sum_{y'_a} p(y'_a) H(Z' | y'_a)
            = h(p(z' = 1 | a, b)) - s h(q_plus) - (1 - s) h(q_minus),

with s = p(y'_a = 1 | a, b) and h the binary entropy; so 0 <= R <= ln 2.
tests/test_fast_belief.py checks it against the exact reference within 1e-12.

In the search kernels (lazy beliefs, fast/model/belief.py) R(b, a) of a cell untouched
since the root is read from tables built once per decision, and that of a touched
cell from a memo keyed by the cell's version (:func:`memo_lookup`, :func:`fill_memo`).

Ties.  The exact reference breaks exact ties between rewards (and values) in
favour of the lowest action index.  In floats an exact tie can show up as a
difference of a few ulps, so every argmax in fast/ scans the actions in index
order and lets an action replace the incumbent only if it is larger by more than
:data:`TIE_TOLERANCE`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from mabsense.fast.model.belief import LazyBelief, _check_action, predicted_sensed

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem, SearchModel

__all__ = ["TIE_TOLERANCE", "binary_entropy", "mutual_information", "sensing_information"]

#: An action beats the incumbent only if its value is larger by more than this.
TIE_TOLERANCE = 1e-12
#: Widths of the greedy-tree kernel's work arrays (fast/search/bounds.py).
STACK_INTS, STACK_FLOATS, TASK_FIELDS = 4, 6, 6


@njit(cache=True, inline="always")
def binary_entropy(p: float) -> float:
    """h(p) = -p ln p - (1 - p) ln(1 - p) in nats, with 0 ln 0 = 0."""
    q = 1.0 - p
    out = 0.0
    if p > 0.0 and q > 0.0:
        out = -p * math.log(p) - q * math.log(q)
    return out


@njit(cache=True, inline="always")
def sensing_information(
    s: float, q_minus: float, q_plus: float, noise_minus: float, noise_plus: float
) -> float:
    """I(Y'_a; Z') = h(p(z' = 1)) - s h(q_plus) - (1 - s) h(q_minus) (eqs. 2, 10, 12).

    ``noise_minus`` = h(q_minus) = H(Z' | y'_a = 0), ``noise_plus`` = h(q_plus).
    """
    pz1 = s * (1.0 - q_plus) + (1.0 - s) * q_minus
    return binary_entropy(pz1) - s * noise_plus - (1.0 - s) * noise_minus


@njit(cache=True)
def root_belief(model: SearchModel, p: np.ndarray) -> LazyBelief:
    """The LazyBelief of marginals p at depth 0 in ``model`` (fast/model/belief.py).

    ``root_s/root_r`` hold every cell's (s, R) at every depth d < T in the root
    version, so a search reads them for every cell untouched since the root;
    they are exactly the values :func:`fill_memo` would compute.
    """
    m, horizon = p.shape[0], model.horizon
    root_s, root_r = np.empty((m, horizon)), np.empty((m, horizon))
    for i in range(m):
        w01, w11 = model.sensed[i, 0], model.sensed[i, 1]
        for d in range(horizon):
            r0, r1 = model.rest_power[i, d, 0], model.rest_power[i, d, 1]
            s = predicted_sensed(p[i], r0, r1, w01, w11)
            root_s[i, d] = s
            root_r[i, d] = sensing_information(
                s, model.q_minus, model.q_plus, model.noise_minus, model.noise_plus
            )
    order = np.empty((horizon, m), dtype=np.int64)
    for d in range(horizon):
        order[d] = np.argsort(-root_r[:, d], kind="mergesort")
    memo_depth = 0 if model.stationary else 1
    return LazyBelief(
        model.horizon,
        model.actions,
        model.n_actions,
        model.sensed,
        model.rest_power,
        model.reach,
        model.reach_list,
        model.reach_size,
        memo_depth,
        model.q_minus,
        model.q_plus,
        model.noise_minus,
        model.noise_plus,
        model.gamma,
        p.copy(),
        p.copy(),
        np.zeros(m, dtype=np.int64),
        np.zeros(m, dtype=np.int64),
        np.zeros(horizon + 1, dtype=np.int64),
        np.array([0, 1], dtype=np.int64),
        root_s,
        root_r,
        np.zeros((m, horizon)),
        np.zeros((m, horizon)),
        np.zeros((m, horizon), dtype=np.int64),
        order,
        np.zeros((horizon + 1, STACK_INTS), dtype=np.int64),
        np.zeros((horizon + 1, STACK_FLOATS)),
        np.zeros((2 * model.actions.shape[1] + 1, TASK_FIELDS), dtype=np.int64),
        np.zeros(2 * model.actions.shape[1] + 1),
        np.zeros(2 * model.actions.shape[1] + 1),
    )


@njit(cache=True)
def fill_memo(b: LazyBelief, a: int, d: int) -> tuple[float, float]:
    """(s, R(b, a)) of sensing a touched cell a at depth d, computed and memoised.

    s = w_a(r_a^{d - t_a}(p_a)) and R from eqs. (10) and (12) (module docstring); the
    memo keeps them while cell a keeps its version.
    """
    age = d - b.t[a]
    s = predicted_sensed(
        b.p[a], b.rest_power[a, age, 0], b.rest_power[a, age, 1], b.sensed[a, 0], b.sensed[a, 1]
    )
    r = sensing_information(s, b.q_minus, b.q_plus, b.noise_minus, b.noise_plus)
    col = d * b.memo_depth
    b.memo_s[a, col], b.memo_r[a, col], b.memo_v[a, col] = s, r, b.version[a]
    return s, r


@njit(cache=True, inline="always")
def memo_lookup(b: LazyBelief, a: int, d: int) -> tuple[float, float, bool]:
    """(s, R(b, a), found) of sensing cell a at depth d from the root table (a cell
    untouched since the root) or the memo; when not found, call :func:`fill_memo`.

    Split from fill_memo on purpose: an inline helper with no call inside costs
    nothing (fast/model/belief.py, performance notes).
    """
    v = b.version[a]
    if v == 0:
        return b.root_s[a, d], b.root_r[a, d], True
    col = d * b.memo_depth
    if b.memo_v[a, col] == v:
        return b.memo_s[a, col], b.memo_r[a, col], True
    return 0.0, 0.0, False


def mutual_information(problem: FactoredProblem, belief: Belief, a: int) -> float:
    """R(b, a) = I(Y'; Z' | a) of eq. (2), in nats: I(Y'_a; Z') by eq. (10).

    Raises ValueError for an action not in A(x) or a belief that does not fit the problem.
    """
    _check_action(problem, belief, a)
    s = predicted_sensed(float(belief.p[a]), 0.0, 1.0, *problem.sensed[a])
    return float(
        sensing_information(
            s,
            problem.q_minus,
            problem.q_plus,
            binary_entropy(problem.q_minus),
            binary_entropy(problem.q_plus),
        )
    )
