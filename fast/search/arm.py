"""One cell's arm of the Lagrangian (Whittle) bound: its tree, its value at lambda, the minimiser.

Assumptions: a monitoring problem (fast/model/problem.py) whose cells are independent
given the actions (reference/whittle.py, note (i)); |Z| = :data:`OBSERVATIONS` = 2, the
model's ``observations`` (checked by :func:`arm_arrays`; :func:`cell_observe` and
:func:`cell_posterior` are the binary sensor of eq. 12); a cell's belief is the lazy
state (q, age) of fast/model/belief.py, read only through the cell helpers below
(:func:`cell_predict`, :func:`cell_observe`, :func:`cell_posterior`, :func:`cell_reward`:
predict, likelihood, posterior, reward).

This module is the single-arm problem (reference/whittle.py, eq. L2) once, for its three
users: fast/search/whittle.py (full trees inside RTBSS and the anytime planner),
fast/search/arms.py (compact trees for large grids) and fast/search/index.py (the
per-cell Whittle index).  They keep their own storage and caches (structrefs
``WhittleState``, ``ArmState``, ``IndexState``), each holding the fields of
:data:`ARM_FIELDS` with the layout below, and call the functions here, which numba
compiles for each of the three types.

The tree.  :func:`grow` appends one cell's tree in depth-first preorder (a node's
subtree is the id range [n, end[n]), children after their parent).  A node at depth D
(steps left k = T - D) holds ``depth``, ``reward`` R = I(Y'_c; Z') of eq. (10) at its
predictive belief (-inf before the first step the cell may be sensed: sensing is then
never chosen), ``eta[n, z]`` = p(z | node) and ``child[n]`` = [rest, z_0, ...,
z_{|Z|-1}] (-1: none): the posterior children of the observations of positive
probability (eq. 1), and the rest child (the same (q, age + 1)) when grown with rests.
Two ways to read a Case 1 tree grown without rests (a rest leaves the marginal
unchanged): with ``self_rest`` (the compact trees of fast/search/arms.py) it stands for
every history that differs only in rests, a node's rest being the same node with one
step less; without (the index, fast/search/index.py) a node with no rest child rests at
value 0, which in Case 1 is the stopping form W_k = max(0, S_k) (proved there).

The recursion (eq. L2; reference/whittle.py ``arm_solution``).  At a charge lambda per
sensing, with W_0 = N_0 = 0,

    sense_k(n) = ( R(n) - lambda + gamma sum_z eta_z W_{k-1}(child_z),
                   1 + gamma sum_z eta_z N_{k-1}(child_z) ),
    rest_k(n)  = gamma (W_{k-1}, N_{k-1})(rest child; n itself with self_rest; 0 if none),
    (W_k, N_k)(n) = the better of the two (:func:`choose`),

N the expected discounted number of plays.  W_k is the arm's optimal value (finite
tree, backward induction) and W_k(lambda) = max over arm policies of (R_pi - lambda
N_pi), so it is convex and piecewise linear in lambda with -N as a subgradient
(reference/whittle.py, note (v)).  :func:`arm_pass` evaluates every node of a subtree
backward over its id range; with ``self_rest`` each node gets every k = 1..T - D
(``scratch[i, k]``), else only its own k = T - D (``scratch[i, 0]``).  The sums run
over z in increasing order from 0.0, the arithmetic of the unrolled forms.

The tie rule.  :func:`choose` takes sensing when it is better by more than
TIE_TOLERANCE, or within TIE_TOLERANCE of resting with at least as many plays: a tie
goes to more plays N.  Among the policies attaining W at lambda that is the one with
the largest N, whose line R - lambda N is the supporting line of slope -N_max, the left
derivative of W at lambda; so s = sum_{k<t} gamma^k - sum_c gamma^{e_c} N_c is the left
derivative of B, as the reference's exact ``compare(...) == 0 and plays >=`` rule makes it
(tests/test_fast_whittle.py ``test_bound_equals_the_exact_grid_minimum`` compares B and
s with ``LagrangianRelaxation.evaluate``; ``test_closed_forms_with_tied_rewards`` holds
exact ties; tests/test_arm.py ``test_tie_goes_to_more_plays``).

The last steps.  A tree with rests may also carry ``tail`` rows (:func:`fill_tails`: R,
eta, and at two steps left the children's R); :func:`leaf_value`, :func:`twig_value`,
:func:`branch_value` and :func:`bough_value` evaluate a node with one to four steps left
from them in place, unrolled, with the arithmetic of :func:`arm_pass`, so both give the
same bits (tests/test_arm.py ``test_short_values_equal_the_pass``).  They are
branch-free, so reading ``tail`` costs no reference count; the caller picks the form by
the steps left (a dispatch inside would cost one, fast/model/belief.py notes).
fast/search/whittle.py reads most values so.

The minimiser (:func:`grid_minimum`).  Its only input is the state's method
``bound_point(x, t, j)`` = (B_t(lambda_j), its subgradient) (:func:`register_bound_point`);
it returns (min_j B_t(lambda_j), a j attaining it).  Why that is the grid minimum: B is
convex (note (v)), so its left derivatives do not
decrease along the grid, and the last grid point has slope sum_k gamma^k > 0 (note
(vi)).  Let j* be the first grid index with slope > TIE_TOLERANCE.  For i < j* the
left derivative at lambda_i is <= 0, so by convexity B does not increase from
lambda_{i-1} to lambda_i, and B(lambda_{j*-1}) <= B(lambda_i) for all i < j*; for i > j*
the right derivative at lambda_{j*} is >= the left one, > 0, so B(lambda_i) >=
B(lambda_{j*}).  (A slope in (0, TIE_TOLERANCE] counts as 0: B moves by at most
TIE_TOLERANCE times the grid step there, below 1e-15 nats.)  Hence the grid
minimum is min(B(j* - 1), B(j*)), which is what the reference's bisection returns
(``LagrangianMinimum.grid_value``).  The search gallops from a warm start (steps 1, 2, 4,
...) to a bracket lo < j* <= hi, then probes the two grid points around where the
supporting lines at lo and hi meet (B is piecewise linear, so near the minimum this is
usually exact), bisecting whenever a step fails to halve the bracket; every probe keeps
the bracket, so the result does not depend on the warm start
(tests/test_fast_whittle.py ``test_warm_start_does_not_change_the_minimum``,
tests/test_arm.py ``test_grid_minimum_of_convex_curves``).

The index (:func:`indifference_charge`): the charge at which sensing now and resting now
are equally good at a tree's root, by bisection on the sign of sense - rest
(fast/search/index.py, whose docstring has the theory).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit, types
from numba.core.extending import overload_method

from mabsense.fast.model.belief import _likelihoods, _posterior, predicted_sensed
from mabsense.fast.model.information import TIE_TOLERANCE, sensing_information
from mabsense.reference.whittle import lambda_grid

if TYPE_CHECKING:
    from collections.abc import Callable

    from mabsense.fast.model.problem import SearchModel
    from mabsense.fast.search.arms import ArmState
    from mabsense.fast.search.index import IndexState
    from mabsense.fast.search.whittle import WhittleState

    #: The states that hold arm trees (the fields of ARM_FIELDS).
    ArmHolder = WhittleState | ArmState | IndexState
    #: (state, x, t, j) -> (B_t(lambda_j), its subgradient), the minimiser's input.
    BoundPoint = Callable[[ArmHolder, int, int, int], tuple[float, float]]

__all__ = [
    "ARM_FIELDS",
    "CH_REST",
    "LAMBDAS",
    "OBSERVATIONS",
    "arm_arrays",
    "arm_pass",
    "bough_value",
    "branch_value",
    "cell_observe",
    "cell_posterior",
    "cell_predict",
    "cell_reward",
    "choose",
    "fill_tails",
    "grid_index_below",
    "grid_minimum",
    "grow",
    "indifference_charge",
    "keep_largest",
    "leaf_value",
    "register_bound_point",
    "twig_value",
]

#: The reference's grid for |Z| = 2, lambda_j = j * (3/4) / 1024, as floats (exact).
LAMBDAS = np.array([float(v) for v in lambda_grid(2)])
LAMBDAS.flags.writeable = False
#: Children column of the rest child; column 1 + z is the posterior child of z.
CH_REST = 0
#: |Z|, the child columns after the rest's: a constant of the compiled walks, so that
#: their loops over z unroll (a trip count read from the arrays measured 1.4x slower in
#: :func:`arm_pass` and 1.8x in the unrolled last steps, :func:`twig_value` and the
#: forms above it, on whittle_curve at T = 3).  Another |Z| needs walks compiled for it.
OBSERVATIONS = 2

#: Fields every state that holds arm trees has (module docstring): the cell model of the
#: SearchModel, the trees, the pass's scratch and the growth stack.
ARM_FIELDS = (
    "horizon",
    "gamma",
    "q_minus",
    "q_plus",
    "noise_minus",
    "noise_plus",
    "sensed",
    "rest_power",
    "self_rest",
    "depth",
    "reward",
    "eta",
    "child",
    "end",
    "scratch",
    "stack_i",
    "stack_f",
)


def arm_arrays(
    model: SearchModel, capacity: int, scratch_rows: int, self_rest: bool, stack_steps: int
) -> dict[str, object]:
    """The :data:`ARM_FIELDS` of a state: room for ``capacity`` nodes, a pass over
    ``scratch_rows`` nodes (every k with ``self_rest``), a stack for trees of
    ``stack_steps`` steps.  Raises ValueError unless the model's |Z| is OBSERVATIONS."""
    n_obs = model.observations
    if n_obs != OBSERVATIONS:
        raise ValueError(f"observations: the arm trees are compiled for |Z| = 2, got {n_obs}")
    columns = model.horizon + 1 if self_rest else 1
    stack = n_obs * stack_steps + 2  # preorder: at most |Z| pending siblings per level
    return {
        "horizon": model.horizon,
        "gamma": model.gamma,
        "q_minus": model.q_minus,
        "q_plus": model.q_plus,
        "noise_minus": model.noise_minus,
        "noise_plus": model.noise_plus,
        "sensed": model.sensed,
        "rest_power": model.rest_power,
        "self_rest": self_rest,
        "depth": np.zeros(capacity, dtype=np.int64),
        "reward": np.zeros(capacity),
        "eta": np.zeros((capacity, n_obs)),
        "child": np.full((capacity, 1 + n_obs), -1, dtype=np.int64),
        "end": np.zeros(capacity, dtype=np.int64),
        "scratch": np.zeros((max(scratch_rows, 1), columns, 2)),
        "stack_i": np.zeros((stack, 4), dtype=np.int64),
        "stack_f": np.zeros((stack, 3)),
    }


# -- one cell: the only place the walk reads a cell's model ------------------------------


@njit(cache=True, inline="always")
def cell_predict(s: ArmHolder, c: int, q: float, age: int) -> float:
    """s_c = p(y'_c = 1) when cell c, at P(Y_c = 1) = q ``age`` rests ago, is sensed now:
    the rest chain r_c^age then w_c (``predicted_sensed``, the bits a search computes)."""
    return predicted_sensed(
        q, s.rest_power[c, age, 0], s.rest_power[c, age, 1], s.sensed[c, 0], s.sensed[c, 1]
    )


@njit(cache=True, inline="always")
def cell_observe(s: ArmHolder, pred: float, n: int) -> None:
    """eta[n, z] = p(z' = z | a, b) at the predictive s_c = ``pred`` (eq. 12)."""
    s.eta[n, 0], s.eta[n, 1] = _likelihoods(pred, s.q_minus, s.q_plus)


@njit(cache=True, inline="always")
def cell_posterior(s: ArmHolder, pred: float, z: int, eta: float) -> float:
    """P(y'_c = 1 | z') after seeing z of probability eta at the predictive ``pred`` (eq. 1)."""
    return _posterior(pred, z, eta, s.q_minus, s.q_plus)


@njit(cache=True, inline="always")
def cell_reward(s: ArmHolder, pred: float) -> float:
    """R = I(Y'_c; Z') at the predictive ``pred`` (eq. 10)."""
    return sensing_information(pred, s.q_minus, s.q_plus, s.noise_minus, s.noise_plus)


# -- the tree ------------------------------------------------------------------------


@njit(cache=True)
def grow(
    s: ArmHolder, c: int, p: float, age: int, depth: int, first: int, rests: bool, start: int
) -> int:
    """Append cell c's tree from the lazy state (p, ``age``) at ``depth``; the next free id.

    Nodes get ids from ``start`` in preorder (rest, z_0, z_1, ...).  A node at depth D
    may be sensed when D >= ``first`` (its ``reward`` is -inf before); then, while
    D + 1 < T, it gets the posterior children (p_z, age 0) of every z with eta_z > 0; with
    ``rests`` it also gets its rest child (q, age + 1).  A rest child whose predictive s
    equals its parent's (Case 1) takes the parent's reward, which :func:`cell_reward`
    would give bit for bit.
    """
    horizon, si, sf, n_obs = s.horizon, s.stack_i, s.stack_f, OBSERVATIONS
    top, n = 1, start
    si[0, 0], si[0, 1], si[0, 2], si[0, 3] = -1, CH_REST, age, depth  # parent, column, age, D
    sf[0, 0], sf[0, 1], sf[0, 2] = p, -1.0, 0.0  # q, the parent's s and R (rest children)
    while top > 0:
        top -= 1
        parent, column, k_age, d = si[top, 0], si[top, 1], si[top, 2], si[top, 3]
        q, parent_s, parent_r = sf[top, 0], sf[top, 1], sf[top, 2]
        if parent >= 0:
            s.child[parent, column] = n
        pred = cell_predict(s, c, q, k_age)
        r = parent_r if pred == parent_s else cell_reward(s, pred)
        s.depth[n] = d
        s.reward[n] = r if d >= first else -np.inf
        cell_observe(s, pred, n)
        for k in range(1 + n_obs):
            s.child[n, k] = -1
        if d + 1 < horizon:
            if d >= first:
                for z in range(n_obs - 1, -1, -1):  # pushed last, popped first: z = 0 first
                    eta = s.eta[n, z]
                    if eta > 0.0:
                        si[top, 0], si[top, 1], si[top, 2], si[top, 3] = n, 1 + z, 0, d + 1
                        sf[top, 0], sf[top, 1] = cell_posterior(s, pred, z, eta), -1.0
                        top += 1
            if rests:
                si[top, 0], si[top, 1], si[top, 2], si[top, 3] = n, CH_REST, k_age + 1, d + 1
                sf[top, 0], sf[top, 1], sf[top, 2] = q, pred, r
                top += 1
        n += 1
    for i in range(n - 1, start - 1, -1):
        last = i + 1
        for k in range(1 + n_obs):
            ch = s.child[i, k]
            if ch >= 0 and s.end[ch] > last:
                last = s.end[ch]
        s.end[i] = last
    return n


# -- the value at lambda --------------------------------------------------------------


@njit(cache=True, inline="always")
def choose(sense_w: float, sense_n: float, rest_w: float, rest_n: float) -> tuple[float, float]:
    """The better of sensing and resting, (W, N); a tie within TIE_TOLERANCE to more plays.

    Written with selects and no branch (the choice is data-dependent and often flips).
    """
    near = (sense_w >= rest_w - TIE_TOLERANCE) & (sense_n >= rest_n)
    take = (sense_w > rest_w + TIE_TOLERANCE) | near
    return (sense_w if take else rest_w), (sense_n if take else rest_n)


@njit(cache=True, inline="always")
def _pass(s: ArmHolder, n0: int, lam: float, plays: bool) -> float:
    """:func:`arm_pass`; without ``plays`` (the index, which needs W only) N is not
    computed and W = max(sense, rest).  Returns sense W - rest W at n0 (-inf if n0 is
    not to be sensed; trees with rests).

    Written out per tree form, with no helper that takes the state or an array and
    branches: such a helper costs a reference count per node (fast/model/belief.py
    notes; measured 2.9x slower per node with the scratch passed to one, on whittle's
    364-node subtrees).  In a tree grown with rests a node has its rest and z children
    exactly when it has more than one step left (``grow``).
    """
    sc, gamma, delta = s.scratch, s.gamma, 0.0
    if not s.self_rest:
        for n in range(s.end[n0] - 1, n0 - 1, -1):
            rest = s.child[n, CH_REST]
            rw, rn, acc_w, acc_n = 0.0, 0.0, 0.0, 0.0
            if rest >= 0:
                rw = gamma * sc[rest - n0, 0, 0]
                if plays:
                    rn = gamma * sc[rest - n0, 0, 1]
            for z in range(OBSERVATIONS):
                ch = s.child[n, 1 + z]
                if ch >= 0:
                    acc_w += s.eta[n, z] * sc[ch - n0, 0, 0]
                    if plays:
                        acc_n += s.eta[n, z] * sc[ch - n0, 0, 1]
            sw = s.reward[n] - lam + acc_w * gamma  # -inf where sensing is not allowed
            if plays:
                rw, rn = choose(sw, 1.0 + acc_n * gamma, rw, rn)
            else:
                rw, delta = max(sw, rw), sw - rw
            sc[n - n0, 0, 0] = rw
            if plays:
                sc[n - n0, 0, 1] = rn
        return delta
    for n in range(s.end[n0] - 1, n0 - 1, -1):
        r = s.reward[n] - lam
        for k in range(1, s.horizon - s.depth[n] + 1):
            rw, rn, acc_w, acc_n = 0.0, 0.0, 0.0, 0.0
            if k > 1:  # rest: the same node with one step less
                rw, rn = gamma * sc[n - n0, k - 1, 0], gamma * sc[n - n0, k - 1, 1]
                for z in range(OBSERVATIONS):
                    ch = s.child[n, 1 + z]
                    if ch >= 0:
                        acc_w += s.eta[n, z] * sc[ch - n0, k - 1, 0]
                        acc_n += s.eta[n, z] * sc[ch - n0, k - 1, 1]
            w, nn = choose(r + acc_w * gamma, 1.0 + acc_n * gamma, rw, rn)
            sc[n - n0, k, 0], sc[n - n0, k, 1] = w, nn
    return delta


@njit(cache=True)
def arm_pass(s: ArmHolder, n0: int, lam: float) -> None:
    """(W_k, N_k) at lambda of every node n of n0's subtree into scratch[n - n0] (eq. L2).

    Backward over the preorder range (children have larger ids).  Without ``self_rest``:
    k = T - depth, column 0, resting worth gamma (W, N) of the rest child (0 without one);
    with ``self_rest``: every k = 1..T - depth, column k, resting worth gamma (W_{k-1},
    N_{k-1}) of the same node.
    """
    _pass(s, n0, lam, True)


# -- the last steps, unrolled (trees with rests) ------------------------------------------


@njit(cache=True)
def fill_tails(s: ArmHolder, start: int, stop: int) -> None:
    """tail[n] for the nodes start..stop-1: (R (-inf where sensing is not allowed), eta_z or
    0 without that child, and at two steps left the R (or -inf) of the z children and the
    rest child).

    The rows :func:`leaf_value` .. :func:`bough_value` read.  The last row of ``tail`` is
    a dummy worth 0 ((-inf, 0, ..., -inf, ...), set by the owner) standing for a missing
    child.
    """
    horizon, n_obs = s.horizon, OBSERVATIONS
    for n in range(start, stop):
        s.tail[n, 0] = s.reward[n]
        for z in range(n_obs):
            s.tail[n, 1 + z] = s.eta[n, z] if s.child[n, 1 + z] >= 0 else 0.0
        if s.depth[n] + 2 == horizon:
            for k in range(n_obs + 1):  # the z children, then the rest child
                ch = s.child[n, 1 + k] if k < n_obs else s.child[n, CH_REST]
                s.tail[n, 1 + n_obs + k] = s.reward[ch] if ch >= 0 else -np.inf


@njit(cache=True, inline="always")
def leaf_value(lam: float, r: float) -> tuple[float, float]:
    """(W, N) with one step left: sensing earns r - lambda (r = -inf: not allowed)."""
    return choose(r - lam, 1.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def twig_value(lam: float, gamma: float, tail: np.ndarray, n: int) -> tuple[float, float]:
    """(W, N) of node n with two steps left from its ``tail`` row (no branch on the
    tree: reading ``tail`` costs no reference count, fast/model/belief.py notes)."""
    n_obs = OBSERVATIONS
    acc_w, acc_n = 0.0, 0.0
    for z in range(n_obs):
        w, nn = leaf_value(lam, tail[n, 1 + n_obs + z])
        acc_w += tail[n, 1 + z] * w
        acc_n += tail[n, 1 + z] * nn
    rw, rn = leaf_value(lam, tail[n, 1 + 2 * n_obs])
    return choose(tail[n, 0] - lam + acc_w * gamma, 1.0 + acc_n * gamma, gamma * rw, gamma * rn)


@njit(cache=True, inline="always")
def branch_value(
    lam: float, gamma: float, tail: np.ndarray, child: np.ndarray, n: int
) -> tuple[float, float]:
    """(W, N) of node n with three steps left from the twigs below it; a missing child
    is the dummy last row, worth 0."""
    n_obs, dummy = OBSERVATIONS, tail.shape[0] - 1
    acc_w, acc_n = 0.0, 0.0
    for z in range(n_obs):
        ch = child[n, 1 + z]
        w, nn = twig_value(lam, gamma, tail, ch if ch >= 0 else dummy)
        acc_w += tail[n, 1 + z] * w
        acc_n += tail[n, 1 + z] * nn
    rw, rn = twig_value(lam, gamma, tail, child[n, CH_REST])
    return choose(tail[n, 0] - lam + acc_w * gamma, 1.0 + acc_n * gamma, gamma * rw, gamma * rn)


@njit(cache=True, inline="always")
def bough_value(
    lam: float, gamma: float, tail: np.ndarray, child: np.ndarray, n: int
) -> tuple[float, float]:
    """(W, N) of node n with four steps left from the three-step nodes below it."""
    n_obs, dummy = OBSERVATIONS, tail.shape[0] - 1
    acc_w, acc_n = 0.0, 0.0
    for z in range(n_obs):
        ch = child[n, 1 + z]
        w, nn = branch_value(lam, gamma, tail, child, ch if ch >= 0 else dummy)
        acc_w += tail[n, 1 + z] * w
        acc_n += tail[n, 1 + z] * nn
    rw, rn = branch_value(lam, gamma, tail, child, child[n, CH_REST])
    return choose(tail[n, 0] - lam + acc_w * gamma, 1.0 + acc_n * gamma, gamma * rw, gamma * rn)


# -- the minimiser over the lambda grid -------------------------------------------------


def register_bound_point(state_type: type[types.StructRef], point: BoundPoint) -> None:
    """Give the states of ``state_type`` the method ``s.bound_point(x, t, j)`` =
    ``point(s, x, t, j)`` = (B_t(lambda_j), its subgradient): what :func:`grid_minimum`
    evaluates.  (A method, not a function argument: numba cannot cache a kernel that
    passes a jitted function as a value.)"""

    @overload_method(state_type, "bound_point", inline="always", jit_options={"cache": True})
    def _bound_point(s, x, t, j):  # no annotations: numba would take them as the accepted types
        return lambda s, x, t, j: point(s, x, t, j)


@njit(cache=True, inline="always")
def grid_minimum(s: ArmHolder, x: int, t: int, start: int) -> tuple[float, int]:
    """(min_j B_t(lambda_j), the j attaining it) from the warm start ``start``, where
    ``s.bound_point(x, t, j)`` = (B_t(lambda_j), its subgradient) on the grid ``s.lam``
    (:func:`register_bound_point`).

    Finds the first j with subgradient > TIE_TOLERANCE and returns the smaller of
    B(j - 1) and B(j) (B(0) if j = 0): the grid minimum (module docstring).
    """
    top, step_lam = s.lam.shape[0] - 1, s.lam[1]
    v, sl = s.bound_point(x, t, start)
    if sl > TIE_TOLERANCE:
        hi, v_hi, s_hi, step = start, v, sl, 1
        while True:
            if hi == 0:
                return v_hi, 0
            lo = max(hi - step, 0)
            v_lo, s_lo = s.bound_point(x, t, lo)
            if not s_lo > TIE_TOLERANCE:
                break
            hi, v_hi, s_hi, step = lo, v_lo, s_lo, 2 * step
    else:
        lo, v_lo, s_lo, step = start, v, sl, 1
        while True:
            hi = min(lo + step, top)
            v_hi, s_hi = s.bound_point(x, t, hi)
            if s_hi > TIE_TOLERANCE or hi == top:
                break
            lo, v_lo, s_lo, step = hi, v_hi, s_hi, 2 * step
    kelley = True
    while hi - lo > 1:
        width = hi - lo
        if kelley:  # where the lines v_lo + s_lo (l - l_lo) and v_hi + s_hi (l - l_hi) meet
            meet = (v_hi - v_lo + s_lo * s.lam[lo] - s_hi * s.lam[hi]) / (s_lo - s_hi)
            first = min(max(int(meet / step_lam), lo + 1), hi - 1)
        else:
            first = (lo + hi) // 2
        for probe in range(first, first + 2 if kelley else first + 1):
            if lo < probe < hi:
                v, sl = s.bound_point(x, t, probe)
                if sl > TIE_TOLERANCE:
                    hi, v_hi, s_hi = probe, v, sl
                else:
                    lo, v_lo, s_lo = probe, v, sl
        kelley = 2 * (hi - lo) <= width
    if v_lo <= v_hi:
        return v_lo, lo
    return v_hi, hi


@njit(cache=True, inline="always")
def keep_largest(top: np.ndarray, t: int, r: float) -> None:
    """Insert r into top[:t, 0], the t largest values seen, in decreasing order."""
    k = t - 1
    if r > top[k, 0]:
        while k > 0 and top[k - 1, 0] < r:
            top[k, 0] = top[k - 1, 0]
            k -= 1
        top[k, 0] = r


@njit(cache=True, inline="always")
def grid_index_below(r: float, step: float, last: int) -> int:
    """The grid index of the largest lambda_j = j * ``step`` <= max(r, 0), at most ``last``.

    A warm start for :func:`grid_minimum` at r = the t-th largest first-sensing reward of
    the cells in range (each of t plays goes to a different cell), and, with ``last`` =
    1023, the closed form at one step left: B_1(lambda) = lambda + sum_c max(R_c - lambda,
    0) is convex with minimum R_max on [R_2, R_max], so its grid minimum is at this index
    for r = R_max or the next (tests/test_fast_whittle.py
    ``test_closed_forms_with_tied_rewards``).  ``step`` is the grid's spacing lam[1]
    (every grid point j * 3/4096 is a float exactly, so r / step is the grid index).
    """
    return min(max(int(max(r, 0.0) / step), 0), last)


# -- the index ------------------------------------------------------------------------


@njit(cache=True)
def indifference_charge(s: ArmHolder, lo: float, hi: float, bisections: int) -> float:
    """sup{lambda in [lo, hi] : sense >= rest at the root} of the tree grown at node 0
    (read without ``self_rest``), by ``bisections`` bisection steps on the sign of
    sense - rest, each after a values-only pass (:func:`_pass` without plays).

    The Whittle index of the cell where that sign changes once (fast/search/index.py).
    """
    if _pass(s, 0, hi, False) >= 0.0:
        return hi
    if _pass(s, 0, lo, False) < 0.0:
        return lo
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        if _pass(s, 0, mid, False) >= 0.0:
            lo = mid
        else:
            hi = mid
    return lo
