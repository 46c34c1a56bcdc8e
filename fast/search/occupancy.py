"""The per-cell occupancy relaxation (issue 12) and its Lagrangian dual, on factored beliefs.

Assumptions: a monitoring problem (fast/model/problem.py: binary cells, |Z| = 2,
A(x) = {x} + N(x), action a moves the agent to cell a and senses Y_a); beliefs are
the lazy factored beliefs of fast/model/belief.py (cell i holds (p_i, t_i), its
marginal at the depth t_i where it was last sensed).

The LP (issue 12).  At a belief b = (x, p) with h decisions left, every cell c the
agent can still sense (e_c = max(d(x, c) - 1, 0) < h, d the graph distance) gets
its own copy of the agent.  Copy c's state at step s = 0..h-1 is (s, y, n): the
agent's cell y and a node n of cell c's own belief tree (P(Y_c = 1) after c's own
history); its action is the next cell a in A(y).  Sensing c (a = c) earns
R_c(n) = I(Y_c'; Z') (eqs. 2, 10, 12) and moves n to its posterior child with
probability p(z | n); any other action keeps n (Case 1, r_c the identity: the
same node) or moves it by r_c (its rest child).  With rho_c(s, y, n, a) >= 0 the
occupancy measure of copy c and pi(s, y, a) the shared marginals,

    OPT = max  sum_c sum_{s, y, n} gamma^s R_c(n) rho_c(s, y, n, c)                     (O1)
          s.t. sum_a rho_c(s, y, n, a) = [s = 0, y = x, n = root_c]
                   + sum_{y', n'} P(n | n', a = y) rho_c(s - 1, y', n', y)              (O2)
               sum_n rho_c(s, y, n, a) = pi(s, y, a)          for every copy c          (O3)

Any policy of the real problem gives a feasible point of the same value (its
per-cell marginals; cells are independent given the actions, fast/model/problem.py),
so OPT >= V*_h(b).  Cells out of reach (e_c >= h) are never sensed, and their copies
are left out: such a copy's node never changes, so it can take rho_c = pi with value
0, and dropping it changes neither OPT nor the bound.

The dual.  Dualising the coupling (O3) with multipliers mu_c(s, y, a) such that
sum_c mu_c(s, y, a) = 0 for every (s, y, a) gives

    D(mu) = sum_c V_c(0, x, root_c),                                                   (O4)
    V_c(s, y, n) = max_{a in A(y)} [ gamma^s R_c(n) [a = c] + mu_c(s, y, a)
                                     + sum_{n'} P(n' | n, a) V_c(s + 1, a, n') ],
    V_c(h, ., .) = 0:

one backward pass per copy over its (s, y, n) states.

Proof note: every mu of the subspace gives a valid bound, V*_h(b) <= OPT <= D(mu).
(i) For any feasible (rho, pi) and such mu, adding sum_c sum mu_c(s, y, a)
(sum_n rho_c(s, y, n, a) - pi(s, y, a)) = 0 (O3) to the objective changes nothing;
the pi terms sum to sum_{s, y, a} pi(s, y, a) sum_c mu_c(s, y, a) = 0.  What is left
is sum_c [value of rho_c in copy c's MDP with rewards gamma^s R_c(n) [a = c] +
mu_c(s, y, a)], and (O2) is exactly that MDP's flow polytope, so each term is at
most its optimum V_c(0, x, root_c) (backward induction is exact on a finite-horizon
MDP).  Hence OPT <= D(mu).  (ii) Nothing else about mu is used: a multiplier found
by a smoothed optimiser, stopped early or warm-started from another belief, is as
valid as the optimum.  (iii) Inside a search the same tables bound every
descendant b' of the layer's root b: at step s of the layer, in cell y, with cell
c at node n_c, U(b', a) = gamma^{-s} sum_c Q_c(s, y, n_c, a) >= Q*(b', a), by (i)
applied to the LP at b' restricted to first action a, with multipliers
mu'_c(s', y', a') = gamma^{-s} mu_c(s + s', y', a') (still summing to 0 over the copies)
and the copies' MDPs from (s, y, n_c), which the layer contains whole (its states are
all those reachable from its root); a cell without a copy in the layer is out of reach
from b, hence from b', and is left out as in the LP.  (iv) Rounding: the
multipliers are projected on the subspace before every evaluation, and the residual
r(s, y, a) = sum_c mu_c(s, y, a) that rounding leaves (a few ulps) is charged to one
more copy, the agent itself (pi as its occupancy, no reward; :func:`_residual`), which
makes the value the Lagrangian of (O1)-(O3) for any mu, on the subspace or not; the
float64 arithmetic of the passes can then only move D by its own rounding (about
1e-15 relative at T = 6; the tests allow 1e-12).  Checked by
tests/test_fast_occupancy.py (``test_dual_bounds_the_lp_and_v_star``,
``test_any_multipliers_give_a_bound``, ``test_converged_dual_equals_the_lp``,
``test_rtbss_occupancy_is_optimal``, ``test_search_bounds_hold_at_every_node``).

This is the approximate-LP view of weakly coupled dynamic programs: Whittle (1988),
"Restless bandits: activity allocation in a changing world", J. Appl. Prob. 25A;
Hawkins (2003), "A Langrangian decomposition approach to weakly coupled dynamic
optimization problems and its applications", PhD thesis, MIT; Adelman and
Mersereau (2008), "Relaxations of weakly coupled stochastic dynamic programs",
Oper. Res. 56(3) (there the LP with separable value functions is shown at least as
tight as the Lagrangian relaxation with one multiplier per step).  With
mu_c(s, y, a) = gamma^s lambda (1/K - [a = c]) (K copies) the dual is the Lagrangian
(Whittle) bound of reference/whittle.py with each arm's movement kept: the K copies'
gamma^s lambda / K sum to the term lambda sum_s gamma^s of B(lambda), and copy c's
policies sense c only at steps >= e_c, so each copy's value is at most the arm's
W_c^k(lambda); hence D(mu_lambda) <= B_k(lambda) (:func:`lambda_value`;
``test_lambda_start_is_below_the_whittle_bound``).

How it is solved.  D is convex and piecewise linear in mu.  :func:`_solve` runs
L-BFGS on the entropy-smoothed dual D_tau (V = tau ln sum_a exp(Q / tau), a smooth
upper approximation of the max; its gradient is the copies' soft occupancy
marginals, projected on the subspace), tau decreasing in stages (TAUS, at most
STAGE_EVALS evaluations each, FULL_BUDGET in all; a solve stops early once IDLE_STAGES
stages in a row have not lowered D), and evaluates the hard D(mu) in the same pass at
every iterate, keeping the smallest.
It starts from the parent layer's multipliers (warm start: shifted by the steps
between the two roots, rescaled by gamma, projected on the new copies' subspace)
or, at a search root, from mu_lambda with lambda minimising D(mu_lambda) (golden
section; D(mu_lambda) is convex in lambda).

Sizes.  A layer holds, per copy, the states reachable from its root (breadth first:
states in order of s), and per state one slot per action of A(y).  In Case 1 a
copy's node is its observation history (rests keep it); otherwise its node also
carries the depth (rests drift it).  At T = 6 on the 6 x 6 grid a root layer has
up to about 11k states and 50k slots.

In the search (fast/search/rtbss.py).  The layers form a stack along the search path:
the root's layer is solved before the search (FULL_BUDGET evaluations); a node with
at least RESOLVE_MIN_H decisions left whose inherited bounds fail to prune after its
first expansion gets its own layer (warm-started from the one above: RESOLVE_BUDGET
evaluations from stage WARM_STAGE), and drops it when the search leaves it.  Each
layer follows the cells sensed below its root (:func:`occupancy_down`), so U(b', a)
costs the layer's aggregate over untouched copies plus one correction per touched
copy (:func:`occupancy_row`).  With one decision left U = R (exact), with two the
exact one-step value at the children (fast/search/bounds.py), so layers are built at
nodes with three or more decisions left.

Cost (measured, not a target): a solve at T = 6 on the 6 x 6 grid takes about 100-200
evaluations of D_tau to converge in Case 1, at about 0.5-1 ms each (the soft pass over
some 40k slots and the L-BFGS update), so the ``occupancy`` bound is the tight valid
bound, not a fast one (README, "The occupancy bound in search").
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, types
from numba.experimental import structref

from mabsense.core import check_horizon
from mabsense.fast.model.belief import (
    LazyBelief,
    _likelihoods,
    _posterior,
    check_belief,
    predicted_sensed,
)
from mabsense.fast.model.information import root_belief, sensing_information

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = [
    "FULL_BUDGET",
    "RESOLVE_BUDGET",
    "RESOLVE_MIN_H",
    "OccupancyBound",
    "OccupancyState",
    "dual_shape",
    "dual_value",
    "lambda_value",
    "occupancy_bound",
    "occupancy_down",
    "occupancy_pop",
    "occupancy_push",
    "occupancy_root",
    "occupancy_row",
    "occupancy_state",
    "occupancy_statistics",
    "occupancy_top",
    "occupancy_up",
]

#: Smoothing temperatures (nats) of the L-BFGS stages, largest first.
TAUS = np.array([1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6])
#: Evaluations of D_tau per stage at most.
STAGE_EVALS = 40
#: A solve stops after IDLE_STAGES stages in a row, among those from IDLE_FROM on,
#: that lower the best D by less than IMPROVED (relative): it has converged.
IDLE_STAGES, IDLE_FROM, IMPROVED = 2, 2, 1e-12
#: L-BFGS memory.
MEMORY = 4
#: A stage ends after this many iterations that lower D_tau by less than STALL (relative).
STALL_ITERS, STALL = 3, 1e-15
#: Golden-section steps on lambda for the start mu_lambda of a root layer.
GOLDEN_STEPS = 12
#: lambda_max of the Whittle grid (reference/whittle.py, |Z| = 2): every minimiser is below.
LAMBDA_MAX = 0.75
#: Evaluations of a solve from scratch (the ``occupancy`` bound's budget; measured: the
#: paper's Case 1 instances at T = 6 converge within about 100-200).
FULL_BUDGET = 240
#: The first stage (index into TAUS) of a warm-started solve.
WARM_STAGE = 3
#: Evaluations of a warm-started solve inside a search.
RESOLVE_BUDGET = 60
#: Layers are added in the search only at nodes with at least this many decisions left:
#: below, the subtree costs less to search than a warm-started solve (measured on the
#: 6 x 6 grid: a subtree with 5 decisions left about 1-2 ms, a solve of RESOLVE_BUDGET
#: evaluations 20-60 ms).
RESOLVE_MIN_H = 6
#: Smoothed terms below exp(-CUT) of the largest are dropped (they are < 1e-15 of it).
CUT = 25.0

#: Columns of ``head`` (one row per layer): depth of the root, its cell, horizon,
#: copies, keys, positions, states, slots, then offsets into ``ist`` and ``fst``.
(
    H_D0,
    H_X,
    H_H,
    H_K,
    H_NK,
    H_Y,
    H_NS,
    H_NA,
    H_POS,
    H_PC,
    H_CELL,
    H_COPY,
    H_CF,
    H_KEY,
    H_KS,
    H_KY,
    H_KJ,
    H_RS,
    H_SF,
    H_SI,
    H_IBASE,
    H_SX,
    H_V,
    H_MU,
    H_AGG,
    H_FBASE,
    H_EVALS,
) = range(27)
N_HEAD = 27
#: Slot records: ints (mu index copy * nk + key, successor z = 0 or rest, successor z = 1)
#: and floats (reward, p(z = 0) or 1, p(z = 1), hard Q), interleaved.
SI_MU, SI_N0, SI_N1, SI_W = 0, 1, 2, 3
SX_R, SX_P0, SX_P1, SX_Q, SX_W = 0, 1, 2, 3, 4
#: Slots of ``meta``: layers on the stack, int and float stack tops, BFS stamp, layers
#: pushed in this search after the root's, evaluations spent in this search.
M_LAYERS, M_ITOP, M_FTOP, M_STAMP, M_PUSHES, M_EVALS = 0, 1, 2, 3, 4, 5

OCC_FIELDS = (
    "horizon",
    "gamma",
    "gpow",
    "q_minus",
    "q_plus",
    "noise_minus",
    "noise_plus",
    "sensed",
    "rest_power",
    "actions",
    "n_actions",
    "dist",
    "stationary",
    "head",
    "bound",
    "meta",
    "ist",
    "fst",
    "t_n",
    "t_copy",
    "t_state",
    "sv_n",
    "sv_state",
    "sc_pos",
    "sc_cell",
    "sc_copy",
    "sc_key",
    "sc_first",
    "sc_qs",
    "sc_qy",
    "sc_qn",
    "sc_sk",
    "sc_s0",
    "sc_s1",
    "sc_rw",
    "sc_p0",
    "sc_p1",
    "sc_chain",
    "mark_stamp",
    "mark_id",
    "nd_p0",
    "nd_t0",
    "nd_d",
    "nd_s",
    "nd_r",
    "nd_e0",
    "nd_e1",
    "nd_c0",
    "nd_c1",
    "nd_rest",
    "w_vs",
    "w_vh",
    "w_qs",
    "w_occ",
    "w_x",
    "w_g",
    "w_xn",
    "w_gn",
    "w_d",
    "w_best",
    "w_s",
    "w_y",
    "w_rho",
    "w_alpha",
    "w_agent",
)


@structref.register
class OccupancyStateType(types.StructRef):
    """The numba type of :class:`OccupancyState`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class OccupancyState(structref.StructRefProxy):
    """The layers of the occupancy bound in one search, and their work arrays.

    Model: ``horizon`` T, ``gamma``, ``gpow[s]`` = gamma^s, the noise, chains and rest
    powers of the SearchModel (fast/model/problem.py), ``dist[x, c]`` the graph
    distance (T + 1 beyond T), ``stationary`` (Case 1: rests keep a copy's node).

    Layers (module docstring): ``head[li]`` (columns H_*) and ``bound[li]`` = D at the
    layer's best multipliers; their arrays live on the int stack ``ist`` and the float
    stack ``fst`` (tops in ``meta``), at the offsets of ``head``: per layer the cell
    -> position map, the copies' cells and cell -> copy map, the first state of each
    copy, the key table (s, y, j) -> key and its inverse, the root-chain state of each
    (copy, s, y) (-1 if none), the first slot of each state, and per slot its key,
    successors (z = 0 or rest, z = 1), reward, probabilities and hard Q; per state
    its hard V; the multipliers mu[copy * nk + key]; the aggregate ``agg[key]`` =
    sum of Q over the copies at their root-chain states.  ``t_n[li]``,
    ``t_copy[li, i]``, ``t_state[li, i]``: the copies touched below the layer's root
    and their current states; ``sv_*[d]`` what :func:`occupancy_down` at depth d
    saved.  ``sc_*``, ``mark_*``, ``nd_*``: the breadth-first build's scratch (a
    copy's belief-tree nodes: (p0, t0) and depth, s, R, p(z), children);
    ``w_*``: the passes' and L-BFGS's work arrays.  Built by :func:`occupancy_state`.
    """


structref.define_proxy(OccupancyState, OccupancyStateType, list(OCC_FIELDS))


@njit(cache=True)
def _grown_int(a: np.ndarray, need: int) -> np.ndarray:
    """``a`` if it holds ``need`` entries, else a copy at least twice as long."""
    if need <= a.shape[0]:
        return a
    out = np.zeros(max(need, 2 * a.shape[0]), dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@njit(cache=True)
def _grown_float(a: np.ndarray, need: int) -> np.ndarray:
    """``a`` if it holds ``need`` entries, else a copy at least twice as long."""
    if need <= a.shape[0]:
        return a
    out = np.zeros(max(need, 2 * a.shape[0]))
    out[: a.shape[0]] = a
    return out


# -- building a layer ------------------------------------------------------------------


@njit(cache=True)
def _new_node(os: OccupancyState, n: int, c: int, p0: float, t0: int, depth: int) -> None:
    """Node n of cell c's tree: marginal p0 at its last sensing t0, at search depth
    ``depth``; s, R and p(z) of sensing it there, as fill_memo computes them."""
    age = depth - t0
    s = predicted_sensed(
        p0, os.rest_power[c, age, 0], os.rest_power[c, age, 1], os.sensed[c, 0], os.sensed[c, 1]
    )
    os.nd_p0[n], os.nd_t0[n], os.nd_d[n], os.nd_s[n] = p0, t0, depth, s
    os.nd_r[n] = sensing_information(s, os.q_minus, os.q_plus, os.noise_minus, os.noise_plus)
    os.nd_e0[n], os.nd_e1[n] = _likelihoods(s, os.q_minus, os.q_plus)
    os.nd_c0[n], os.nd_c1[n], os.nd_rest[n] = -1, -1, -1


@njit(cache=True)
def _ensure_nodes(os: OccupancyState, need: int) -> None:
    if need > os.nd_p0.shape[0]:
        os.nd_p0 = _grown_float(os.nd_p0, need)
        os.nd_t0 = _grown_int(os.nd_t0, need)
        os.nd_d = _grown_int(os.nd_d, need)
        os.nd_s = _grown_float(os.nd_s, need)
        os.nd_r = _grown_float(os.nd_r, need)
        os.nd_e0 = _grown_float(os.nd_e0, need)
        os.nd_e1 = _grown_float(os.nd_e1, need)
        os.nd_c0 = _grown_int(os.nd_c0, need)
        os.nd_c1 = _grown_int(os.nd_c1, need)
        os.nd_rest = _grown_int(os.nd_rest, need)
        os.sc_chain = _grown_int(os.sc_chain, need)


@njit(cache=True)
def _ensure_states(os: OccupancyState, need: int) -> None:
    if need + 1 > os.sc_qs.shape[0]:
        os.sc_first = _grown_int(os.sc_first, need + 1)
        os.sc_qs = _grown_int(os.sc_qs, need + 1)
        os.sc_qy = _grown_int(os.sc_qy, need + 1)
        os.sc_qn = _grown_int(os.sc_qn, need + 1)


@njit(cache=True)
def _ensure_slots(os: OccupancyState, need: int) -> None:
    if need > os.sc_sk.shape[0]:
        os.sc_sk = _grown_int(os.sc_sk, need)
        os.sc_s0 = _grown_int(os.sc_s0, need)
        os.sc_s1 = _grown_int(os.sc_s1, need)
        os.sc_rw = _grown_float(os.sc_rw, need)
        os.sc_p0 = _grown_float(os.sc_p0, need)
        os.sc_p1 = _grown_float(os.sc_p1, need)


@njit(cache=True)
def _state_id(
    os: OccupancyState, s: int, yi: int, n: int, ny: int, width: int, count: int
) -> tuple:
    """(id of state (s, yi, n) of the copy being built, new state count): found by the
    stamped mark table (``width`` nodes per (s, y)) or appended to the breadth-first
    queue."""
    idx = (s * ny + yi) * width + n
    stamp = os.meta[M_STAMP]
    if os.mark_stamp[idx] == stamp:
        return os.mark_id[idx], count
    _ensure_states(os, count + 1)
    os.mark_stamp[idx], os.mark_id[idx] = stamp, count
    os.sc_qs[count], os.sc_qy[count], os.sc_qn[count] = s, yi, n
    return count, count + 1


@njit(cache=True)
def _child(os: OccupancyState, c: int, n: int, z: int, count: int) -> tuple:
    """(node of cell c's posterior after sensing node n and seeing z, node count)."""
    ch = os.nd_c0[n] if z == 0 else os.nd_c1[n]
    if ch >= 0:
        return ch, count
    _ensure_nodes(os, count + 1)
    eta = os.nd_e0[n] if z == 0 else os.nd_e1[n]
    p = _posterior(os.nd_s[n], z, eta, os.q_minus, os.q_plus)
    depth = os.nd_d[n] + 1
    _new_node(os, count, c, p, depth, depth)
    os.sc_chain[count] = 0
    if z == 0:
        os.nd_c0[n] = count
    else:
        os.nd_c1[n] = count
    return count, count + 1


@njit(cache=True)
def _rest(os: OccupancyState, c: int, n: int, count: int) -> tuple:
    """(node of cell c after a step in which it is not sensed, node count)."""
    if os.stationary:
        return n, count
    ch = os.nd_rest[n]
    if ch >= 0:
        return ch, count
    _ensure_nodes(os, count + 1)
    _new_node(os, count, c, os.nd_p0[n], os.nd_t0[n], os.nd_d[n] + 1)
    os.sc_chain[count] = os.sc_chain[n]
    os.nd_rest[n] = count
    return count, count + 1


@njit(cache=True)
def _copy_states(
    os: OccupancyState,
    b: LazyBelief,
    c: int,
    x: int,
    d0: int,
    h: int,
    ny: int,
    states: int,
    slots: int,
) -> tuple:
    """Append copy c's reachable states (breadth first from (0, x, root)) and their slots
    to the scratch; returns the new (states, slots) counts."""
    os.meta[M_STAMP] += 1
    width = os.actions.shape[1]
    cap = 2**h if os.stationary else (3**h + 1) // 2  # nodes a copy can reach
    _ensure_nodes(os, cap)
    if h * ny * cap > os.mark_id.shape[0]:
        os.mark_id = _grown_int(os.mark_id, h * ny * cap)
        os.mark_stamp = _grown_int(os.mark_stamp, h * ny * cap)
    _new_node(os, 0, c, b.p[c], b.t[c], d0)
    os.sc_chain[0] = 1
    nodes = 1
    first = states
    i, states = _state_id(os, 0, os.sc_pos[x], 0, ny, cap, states)
    i = first
    while i < states:
        s, yi, n = os.sc_qs[i], os.sc_qy[i], os.sc_qn[i]
        y = os.sc_cell[yi]
        k = os.n_actions[y]
        _ensure_slots(os, slots + k)
        os.sc_first[i] = slots
        for j in range(k):
            a = os.actions[y, j]
            os.sc_sk[slots] = os.sc_key[(s * ny + yi) * width + j]
            os.sc_rw[slots] = os.gpow[s] * os.nd_r[n] if a == c else 0.0
            os.sc_s0[slots], os.sc_s1[slots] = -1, -1
            os.sc_p0[slots], os.sc_p1[slots] = 0.0, 0.0
            if s + 1 < h:
                ya = os.sc_pos[a]
                if a == c:
                    for z in range(2):
                        eta = os.nd_e0[n] if z == 0 else os.nd_e1[n]
                        if eta > 0.0:
                            ch, nodes = _child(os, c, n, z, nodes)
                            nxt, states = _state_id(os, s + 1, ya, ch, ny, cap, states)
                            if z == 0:
                                os.sc_s0[slots], os.sc_p0[slots] = nxt, eta
                            else:
                                os.sc_s1[slots], os.sc_p1[slots] = nxt, eta
                else:
                    ch, nodes = _rest(os, c, n, nodes)
                    nxt, states = _state_id(os, s + 1, ya, ch, ny, cap, states)
                    os.sc_s0[slots], os.sc_p0[slots] = nxt, 1.0
            slots += 1
        i += 1
    os.sc_first[states] = slots
    return states, slots


@njit(cache=True)
def _reserve(os: OccupancyState, ints: int, floats: int) -> tuple:
    """(int base, float base) of ``ints`` and ``floats`` new entries on the stacks."""
    ib, fb = os.meta[M_ITOP], os.meta[M_FTOP]
    os.ist = _grown_int(os.ist, ib + ints)
    os.fst = _grown_float(os.fst, fb + floats)
    os.meta[M_ITOP], os.meta[M_FTOP] = ib + ints, fb + floats
    return ib, fb


@njit(cache=True)
def _build(os: OccupancyState, li: int, b: LazyBelief, x: int, d0: int) -> None:
    """Layer li at the lazy belief b in cell x at search depth d0 (h = T - d0 >= 1):
    positions, keys, copies, the copies' breadth-first states and slots."""
    m, width, h = os.dist.shape[0], os.actions.shape[1], os.horizon - d0
    ny = 0
    for c in range(m):
        os.sc_pos[c] = -1
        if os.dist[x, c] <= h - 1:
            os.sc_pos[c], os.sc_cell[ny] = ny, c
            ny += 1
    nk = 0
    os.sc_key = _grown_int(os.sc_key, h * ny * width)
    for s in range(h):
        for yi in range(ny):
            y = os.sc_cell[yi]
            for j in range(width):
                idx = (s * ny + yi) * width + j
                os.sc_key[idx] = -1
                if j < os.n_actions[y] and os.dist[x, y] <= s:
                    os.sc_key[idx] = nk
                    nk += 1
    n_copies = 0
    for c in range(m):
        os.sc_copy[c] = -1
        if max(os.dist[x, c] - 1, 0) < h:
            os.sc_copy[c] = n_copies
            n_copies += 1
    # the fixed-size arrays, then the copies' states and slots
    n_fixed = 2 * m + ny + n_copies + n_copies + 1 + h * ny * width + 3 * nk
    n_fixed += n_copies * h * ny
    ib, fb = _reserve(os, n_fixed, 0)
    hd = os.head[li]
    hd[H_D0], hd[H_X], hd[H_H], hd[H_K], hd[H_NK], hd[H_Y] = d0, x, h, n_copies, nk, ny
    hd[H_IBASE], hd[H_FBASE] = ib, fb
    hd[H_POS] = ib
    hd[H_PC] = ib + m
    hd[H_COPY] = hd[H_PC] + ny
    hd[H_CELL] = hd[H_COPY] + m
    hd[H_CF] = hd[H_CELL] + n_copies
    hd[H_KEY] = hd[H_CF] + n_copies + 1
    hd[H_KS] = hd[H_KEY] + h * ny * width
    hd[H_KY] = hd[H_KS] + nk
    hd[H_KJ] = hd[H_KY] + nk
    hd[H_RS] = hd[H_KJ] + nk
    ist = os.ist
    for yi in range(ny):
        ist[hd[H_PC] + yi] = os.sc_cell[yi]
    for c in range(m):
        ist[hd[H_POS] + c] = os.sc_pos[c]
        ist[hd[H_COPY] + c] = os.sc_copy[c]
        if os.sc_copy[c] >= 0:
            ist[hd[H_CELL] + os.sc_copy[c]] = c
    for s in range(h):
        for yi in range(ny):
            for j in range(width):
                idx = (s * ny + yi) * width + j
                key = os.sc_key[idx]
                ist[hd[H_KEY] + idx] = key
                if key >= 0:
                    ist[hd[H_KS] + key], ist[hd[H_KY] + key], ist[hd[H_KJ] + key] = s, yi, j
    states, slots = 0, 0
    for ci in range(n_copies):
        c = ist[hd[H_CELL] + ci]
        ist[hd[H_CF] + ci] = states
        lo = states
        states, slots = _copy_states(os, b, c, x, d0, h, ny, states, slots)
        base = hd[H_RS] + ci * h * ny
        for k in range(h * ny):
            ist[base + k] = -1
        for i in range(lo, states):
            if os.sc_chain[os.sc_qn[i]] == 1:
                ist[base + os.sc_qs[i] * ny + os.sc_qy[i]] = i
    ist[hd[H_CF] + n_copies] = states
    hd[H_NS], hd[H_NA] = states, slots
    ib2, fb2 = _reserve(os, states + 1 + SI_W * slots, SX_W * slots + states + n_copies * nk + nk)
    ist = os.ist
    fst = os.fst
    hd[H_SF] = ib2
    hd[H_SI] = ib2 + states + 1
    hd[H_SX] = fb2
    hd[H_V] = fb2 + SX_W * slots
    hd[H_MU] = hd[H_V] + states
    hd[H_AGG] = hd[H_MU] + n_copies * nk
    for i in range(states + 1):
        ist[hd[H_SF] + i] = os.sc_first[i]
    for ci in range(n_copies):
        for i in range(ist[hd[H_CF] + ci], ist[hd[H_CF] + ci + 1]):
            for j in range(os.sc_first[i], os.sc_first[i + 1]):
                si, sx = hd[H_SI] + SI_W * j, hd[H_SX] + SX_W * j
                ist[si + SI_MU] = ci * nk + os.sc_sk[j]
                ist[si + SI_N0], ist[si + SI_N1] = os.sc_s0[j], os.sc_s1[j]
                fst[sx + SX_R], fst[sx + SX_P0] = os.sc_rw[j], os.sc_p0[j]
                fst[sx + SX_P1], fst[sx + SX_Q] = os.sc_p1[j], 0.0
    n = n_copies * nk
    if os.w_x.shape[0] < n or os.w_vs.shape[0] < states or os.w_qs.shape[0] < slots:
        _work_arrays(
            os, max(n, os.w_x.shape[0]), max(states, os.w_vs.shape[0]), max(slots, os.w_qs.shape[0])
        )
    hd[H_EVALS] = 0
    os.t_n[li] = 0


@njit(cache=True)
def _work_arrays(os: OccupancyState, n: int, states: int, slots: int) -> None:
    os.w_vs, os.w_vh, os.w_occ = np.zeros(states), np.zeros(states), np.zeros(states)
    os.w_qs = np.zeros(slots)
    os.w_x, os.w_g, os.w_xn, os.w_gn = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    os.w_d, os.w_best = np.zeros(n), np.zeros(n)
    os.w_s, os.w_y = np.zeros((MEMORY, n)), np.zeros((MEMORY, n))


# -- the dual ----------------------------------------------------------------------------


@njit(cache=True)
def _passes(os: OccupancyState, li: int, mu: np.ndarray, tau: float, grad: np.ndarray) -> tuple:
    """(D_tau(mu), D(mu)) of layer li (eq. O4, soft and hard), and with tau > 0 the gradient
    of D_tau projected on sum_c mu_c = 0 into ``grad``.  tau = 0: the hard value only.

    Backward over each copy's states (children have larger ids); the soft value of a
    state is max + tau ln sum exp((Q - max) / tau) over the terms within CUT tau of the
    max (the slot then holds its soft policy probability); the gradient is the
    copies' soft occupancy of each key (a forward pass).  The hard value adds the
    agent copy of :func:`_residual`.
    """
    hd = os.head[li]
    ist, fst = os.ist, os.fst
    n_copies, nk = hd[H_K], hd[H_NK]
    cf, sf, si0, sx0 = hd[H_CF], hd[H_SF], hd[H_SI], hd[H_SX]
    vs, vh, qs, occ = os.w_vs, os.w_vh, os.w_qs, os.w_occ
    soft = tau > 0.0
    cut = CUT * tau
    f_soft, f_hard = 0.0, 0.0
    n_states = ist[cf + n_copies]
    for i in range(n_states - 1, -1, -1):
        j0, j1 = ist[sf + i], ist[sf + i + 1]
        best_s, best_h = -np.inf, -np.inf
        for j in range(j0, j1):
            si, sx = si0 + SI_W * j, sx0 + SX_W * j
            base = fst[sx + SX_R] + mu[ist[si + SI_MU]]
            n0, n1 = ist[si + SI_N0], ist[si + SI_N1]
            w, v = base, base
            if n0 >= 0:
                p = fst[sx + SX_P0]
                w += p * vh[n0]
                v += p * vs[n0]
            if n1 >= 0:
                p = fst[sx + SX_P1]
                w += p * vh[n1]
                v += p * vs[n1]
            if w > best_h:
                best_h = w
            qs[j] = v
            if v > best_s:
                best_s = v
        vh[i] = best_h
        if soft:
            acc = 0.0
            for j in range(j0, j1):
                e = 0.0
                if qs[j] == best_s:
                    e = 1.0
                elif qs[j] > best_s - cut:
                    e = np.exp((qs[j] - best_s) / tau)
                qs[j] = e
                acc += e
            if acc == 1.0:
                vs[i] = best_s
            else:
                vs[i] = best_s + tau * np.log(acc)
                for j in range(j0, j1):
                    qs[j] /= acc  # the soft policy
        else:
            vs[i] = best_h
    for ci in range(n_copies):
        lo = ist[cf + ci]
        f_hard += vh[lo]
        f_soft += vs[lo]
    f_hard += _residual(os, li, mu, False)
    if not soft:
        return f_hard, f_hard
    for k in range(n_copies * nk):
        grad[k] = 0.0
    for i in range(n_states):
        occ[i] = 0.0
    for ci in range(n_copies):
        occ[ist[cf + ci]] = 1.0
    for i in range(n_states):
        o = occ[i]
        if o < 1e-30:
            continue
        for j in range(ist[sf + i], ist[sf + i + 1]):
            pj = qs[j]
            if pj > 0.0:
                si, sx = si0 + SI_W * j, sx0 + SX_W * j
                pj *= o
                grad[ist[si + SI_MU]] += pj
                n0, n1 = ist[si + SI_N0], ist[si + SI_N1]
                if n0 >= 0:
                    occ[n0] += pj * fst[sx + SX_P0]
                if n1 >= 0:
                    occ[n1] += pj * fst[sx + SX_P1]
    _project(grad, n_copies, nk)
    return f_soft, f_hard


@njit(cache=True)
def _residual(os: OccupancyState, li: int, mu: np.ndarray, store: bool) -> float:
    """The agent copy's value max over agent paths of -sum_{keys on the path} r(key),
    r(key) = sum_c mu_c(key) (0 on the subspace, a few ulps after rounding).

    Adding it makes the hard value the Lagrangian of (O1)-(O3) with pi as one more
    copy (rho_0 = pi, no reward), valid for every mu, on the subspace or not (proof
    note (iv)).  ``store``: also add the agent copy's Q(key) = -r(key) + W(s + 1, a)
    to agg[key] (after :func:`_finish` filled it).
    """
    hd = os.head[li]
    ist = os.ist
    n_copies, nk, ny, h = hd[H_K], hd[H_NK], hd[H_Y], hd[H_H]
    width = os.actions.shape[1]
    w = os.w_agent  # W(s, y), the agent copy's values
    for s in range(h - 1, -1, -1):
        for yi in range(ny):
            y = ist[hd[H_PC] + yi]
            best = -np.inf
            for j in range(os.n_actions[y]):
                key = ist[hd[H_KEY] + (s * ny + yi) * width + j]
                if key < 0:
                    continue
                r = 0.0
                for ci in range(n_copies):
                    r += mu[ci * nk + key]
                q = -r
                if s + 1 < h:
                    q += w[(s + 1) * ny + ist[hd[H_POS] + os.actions[y, j]]]
                if store:
                    os.fst[hd[H_AGG] + key] += q
                best = max(best, q)
            w[s * ny + yi] = best
    return w[ist[hd[H_POS] + hd[H_X]]]


@njit(cache=True)
def _project(v: np.ndarray, n_copies: int, nk: int) -> None:
    """v -= its mean over the copies, key by key (the projection on sum_c v_c = 0)."""
    for k in range(nk):
        mean = 0.0
        for ci in range(n_copies):
            mean += v[ci * nk + k]
        mean /= n_copies
        for ci in range(n_copies):
            v[ci * nk + k] -= mean


@njit(cache=True, fastmath=True)
def _dot(a: np.ndarray, b: np.ndarray, n: int) -> float:
    """sum_i a[i] b[i] (L-BFGS directions only; no bound depends on its rounding)."""
    acc = 0.0
    for i in range(n):
        acc += a[i] * b[i]
    return acc


@njit(cache=True)
def _whittle_start(os: OccupancyState, li: int) -> float:
    """mu_lambda(c, s, y, a) = gamma^s lambda (1/K - [a = c]) with lambda minimising
    D(mu_lambda) over [0, LAMBDA_MAX] (golden section); into w_x; returns D."""
    hd = os.head[li]
    n_copies, nk = hd[H_K], hd[H_NK]
    x, best = os.w_x, np.inf
    lo, hi = 0.0, LAMBDA_MAX
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    fa, fb = _at_lambda(os, li, a), _at_lambda(os, li, b)
    for _ in range(GOLDEN_STEPS):
        if fa <= fb:
            hi, b, fb = b, a, fa
            a = hi - ratio * (hi - lo)
            fa = _at_lambda(os, li, a)
        else:
            lo, a, fa = a, b, fb
            b = lo + ratio * (hi - lo)
            fb = _at_lambda(os, li, b)
    lam = a if fa <= fb else b
    best = _at_lambda(os, li, lam)
    for k in range(n_copies * nk):
        os.w_best[k] = x[k]
    return best


@njit(cache=True)
def _at_lambda(os: OccupancyState, li: int, lam: float) -> float:
    """D(mu_lambda) of :func:`_whittle_start`, mu_lambda in w_x."""
    hd = os.head[li]
    ist = os.ist
    n_copies, nk = hd[H_K], hd[H_NK]
    x = os.w_x
    for k in range(nk):
        s, yi, j = ist[hd[H_KS] + k], ist[hd[H_KY] + k], ist[hd[H_KJ] + k]
        a = os.actions[ist[hd[H_PC] + yi], j]
        g = os.gpow[s] * lam
        for ci in range(n_copies):
            x[ci * nk + k] = g * (1.0 / n_copies - (1.0 if ist[hd[H_CELL] + ci] == a else 0.0))
    return _passes(os, li, x, 0.0, os.w_g)[1]


@njit(cache=True)
def _warm_start(os: OccupancyState, li: int, p: int) -> None:
    """w_x = layer p's multipliers at the same (cell, s + shift, y, a), divided by
    gamma^shift (shift = the depth between the roots), projected on layer li's subspace."""
    hd, hp = os.head[li], os.head[p]
    ist, fst = os.ist, os.fst
    n_copies, nk, shift = hd[H_K], hd[H_NK], hd[H_D0] - hp[H_D0]
    width, ny_p, nk_p = os.actions.shape[1], hp[H_Y], hp[H_NK]
    scale = 1.0 / os.gpow[shift]
    x = os.w_x
    for k in range(nk):
        s, yi, j = ist[hd[H_KS] + k], ist[hd[H_KY] + k], ist[hd[H_KJ] + k]
        y = ist[hd[H_PC] + yi]
        kp = ist[hp[H_KEY] + ((s + shift) * ny_p + ist[hp[H_POS] + y]) * width + j]
        for ci in range(n_copies):
            cp = ist[hp[H_COPY] + ist[hd[H_CELL] + ci]]
            x[ci * nk + k] = fst[hp[H_MU] + cp * nk_p + kp] * scale
    _project(x, n_copies, nk)


@njit(cache=True)
def _solve(os: OccupancyState, li: int, budget: int, first_stage: int, start: float) -> float:
    """The smallest D(mu) met by L-BFGS on D_tau from w_x (whose D is ``start``), over
    the stages TAUS[first_stage:], at most ``budget`` evaluations; the best multipliers
    go to layer li's mu (module docstring).  Returns that D."""
    hd = os.head[li]
    n = hd[H_K] * hd[H_NK]
    x, g, xn, gn, d, best_x = os.w_x, os.w_g, os.w_xn, os.w_gn, os.w_d, os.w_best
    S, Y, rho, alpha = os.w_s, os.w_y, os.w_rho, os.w_alpha
    best = start
    for i in range(n):
        best_x[i] = x[i]
    evals, idle = 0, 0
    for stage in range(first_stage, TAUS.shape[0]):
        if evals >= budget or idle >= IDLE_STAGES:
            break
        before = best
        tau = TAUS[stage]
        f, h = _passes(os, li, x, tau, g)
        evals += 1
        if h < best:
            best = h
            for i in range(n):
                best_x[i] = x[i]
        stored, head, stalls, stage_evals = 0, 0, 0, 1
        while evals < budget and stage_evals < STAGE_EVALS and stalls < STALL_ITERS:
            for i in range(n):
                d[i] = -g[i]
            for ii in range(stored):
                jj = (head - 1 - ii) % MEMORY
                a = rho[jj] * _dot(S[jj], d, n)
                alpha[jj] = a
                for i in range(n):
                    d[i] -= a * Y[jj, i]
            scale = tau
            if stored > 0:
                jj = (head - 1) % MEMORY
                scale = _dot(S[jj], Y[jj], n) / _dot(Y[jj], Y[jj], n)
            for i in range(n):
                d[i] *= scale
            for ii in range(stored - 1, -1, -1):
                jj = (head - 1 - ii) % MEMORY
                beta = rho[jj] * _dot(Y[jj], d, n)
                for i in range(n):
                    d[i] += (alpha[jj] - beta) * S[jj, i]
            slope = _dot(g, d, n)
            if not slope < 0.0:  # not a descent direction: restart from the gradient
                for i in range(n):
                    d[i] = -tau * g[i]
                slope, stored = _dot(g, d, n), 0
                if not slope < 0.0:
                    break
            step, accepted = 1.0, False
            while evals < budget and stage_evals < STAGE_EVALS:
                for i in range(n):
                    xn[i] = x[i] + step * d[i]
                _project(xn, hd[H_K], hd[H_NK])  # no drift off the subspace by rounding
                fn, hn = _passes(os, li, xn, tau, gn)
                evals += 1
                stage_evals += 1
                if hn < best:
                    best = hn
                    for i in range(n):
                        best_x[i] = xn[i]
                if fn <= f + 1e-4 * step * slope:
                    accepted = True
                    break
                step *= 0.5
            if not accepted:
                break
            for i in range(n):
                S[head, i] = xn[i] - x[i]
                Y[head, i] = gn[i] - g[i]
            sy = _dot(S[head], Y[head], n)
            if sy > 1e-300:
                rho[head] = 1.0 / sy
                head = (head + 1) % MEMORY
                stored = min(stored + 1, MEMORY)
            stalls = stalls + 1 if f - fn <= STALL * max(abs(f), 1.0) else 0
            for i in range(n):
                x[i], g[i] = xn[i], gn[i]
            f = fn
        if stage >= IDLE_FROM:
            idle = idle + 1 if best >= before - IMPROVED * abs(before) else 0
    mu = hd[H_MU]
    for i in range(n):
        os.fst[mu + i] = best_x[i]
    hd[H_EVALS] = evals
    return best


@njit(cache=True)
def _finish(os: OccupancyState, li: int) -> float:
    """The hard pass at layer li's multipliers into its Q and V, and its aggregates
    agg[key] = sum over the copies of Q at their root-chain state (if any) plus the
    agent copy's Q (:func:`_residual`); returns D."""
    hd = os.head[li]
    ist, fst = os.ist, os.fst
    n_copies, nk, ny, h = hd[H_K], hd[H_NK], hd[H_Y], hd[H_H]
    mu = fst[hd[H_MU] : hd[H_MU] + n_copies * nk]
    value = _passes(os, li, mu, 0.0, os.w_g)[0]
    sf, si0, sx0, v = hd[H_SF], hd[H_SI], hd[H_SX], hd[H_V]
    vh = os.w_vh
    for i in range(ist[hd[H_CF] + n_copies]):
        fst[v + i] = vh[i]
        for j in range(ist[sf + i], ist[sf + i + 1]):
            si, sx = si0 + SI_W * j, sx0 + SX_W * j
            w = fst[sx + SX_R] + mu[ist[si + SI_MU]]
            if ist[si + SI_N0] >= 0:
                w += fst[sx + SX_P0] * vh[ist[si + SI_N0]]
            if ist[si + SI_N1] >= 0:
                w += fst[sx + SX_P1] * vh[ist[si + SI_N1]]
            fst[sx + SX_Q] = w
    agg = hd[H_AGG]
    for k in range(nk):
        s, yi, j = ist[hd[H_KS] + k], ist[hd[H_KY] + k], ist[hd[H_KJ] + k]
        acc = 0.0
        for ci in range(n_copies):
            root = ist[hd[H_RS] + (ci * h + s) * ny + yi]
            if root >= 0:
                acc += fst[sx0 + SX_W * (ist[sf + root] + j) + SX_Q]
        fst[agg + k] = acc
    _residual(os, li, mu, True)
    os.bound[li] = value
    return value


# -- in the search -------------------------------------------------------------------------


@njit(cache=True)
def occupancy_push(os: OccupancyState, b: LazyBelief, x: int, d: int, budget: int) -> bool:
    """Build and solve a layer at the search's belief b (cell x, depth d), warm-started
    from the layer above if any; False (nothing pushed) when the stack is full."""
    li = os.meta[M_LAYERS]
    if li >= os.head.shape[0] or os.horizon - d < 2:
        return False
    _build(os, li, b, x, d)
    if li == 0:
        start = _whittle_start(os, li)
        first = 0
    else:
        _warm_start(os, li, li - 1)
        start = _passes(os, li, os.w_x, 0.0, os.w_g)[1]
        first = WARM_STAGE
    _solve(os, li, budget, first, start)
    _finish(os, li)
    os.meta[M_LAYERS] = li + 1
    os.meta[M_PUSHES] += 1 if li > 0 else 0
    os.meta[M_EVALS] += os.head[li, H_EVALS]
    return True


@njit(cache=True)
def occupancy_root(os: OccupancyState, b: LazyBelief, x: int, budget: int) -> None:
    """Start a search at the root belief b (cell x): an empty stack, then the root's
    layer when the horizon leaves three or more decisions (below, no layer is read)."""
    _reset(os)
    if os.horizon >= 3:
        occupancy_push(os, b, x, 0, budget)


@njit(cache=True)
def occupancy_statistics(os: OccupancyState) -> tuple:
    """(D at the root layer (NaN if none), layers pushed below the root, evaluations)."""
    root = os.bound[0] if os.meta[M_LAYERS] >= 1 else np.nan
    return root, os.meta[M_PUSHES], os.meta[M_EVALS]


@njit(cache=True)
def occupancy_pop(os: OccupancyState) -> None:
    """Drop the top layer (the search leaves its root)."""
    li = os.meta[M_LAYERS] - 1
    os.meta[M_ITOP], os.meta[M_FTOP] = os.head[li, H_IBASE], os.head[li, H_FBASE]
    os.meta[M_LAYERS] = li


@njit(cache=True)
def occupancy_top(os: OccupancyState) -> int:
    """The search depth of the top layer's root (-1: no layer)."""
    li = os.meta[M_LAYERS] - 1
    return os.head[li, H_D0] if li >= 0 else -1


@njit(cache=True)
def occupancy_row(os: OccupancyState, x: int, d: int, row: np.ndarray, n: int) -> None:
    """row[2, j] = min(row[2, j], U(b, a_j)) for the n actions of cell x at depth d, U from
    the top layer: gamma^{-s} (agg + the touched copies' corrections) (proof note (iii))."""
    li = os.meta[M_LAYERS] - 1
    hd = os.head[li]
    ist, fst = os.ist, os.fst
    s = d - hd[H_D0]
    ny, h, width = hd[H_Y], hd[H_H], os.actions.shape[1]
    yi = ist[hd[H_POS] + x]
    sf, q = hd[H_SF], hd[H_SX] + SX_Q
    scale = 1.0 / os.gpow[s]
    for j in range(n):
        key = ist[hd[H_KEY] + (s * ny + yi) * width + j]
        u = fst[hd[H_AGG] + key]
        for i in range(os.t_n[li]):
            u += fst[q + SX_W * (ist[sf + os.t_state[li, i]] + j)]
            root = ist[hd[H_RS] + (os.t_copy[li, i] * h + s) * ny + yi]
            if root >= 0:
                u -= fst[q + SX_W * (ist[sf + root] + j)]
        row[2, j] = min(row[2, j], u * scale)


@njit(cache=True)
def occupancy_down(os: OccupancyState, x: int, j: int, a: int, z: int, d: int) -> None:
    """The search senses a = A(x)[j] at depth d and sees z: every layer moves its touched
    copies along slot j (copy a by z, the others by rest) and touches copy a."""
    for li in range(os.meta[M_LAYERS]):
        hd = os.head[li]
        ist = os.ist
        s = d - hd[H_D0]
        os.sv_n[d, li] = os.t_n[li]
        sf, si0 = hd[H_SF], hd[H_SI]
        ca = ist[hd[H_COPY] + a]
        found = False
        for i in range(os.t_n[li]):
            st = os.t_state[li, i]
            os.sv_state[d, li, i] = st
            si = si0 + SI_W * (ist[sf + st] + j)
            if os.t_copy[li, i] == ca:
                found = True
                os.t_state[li, i] = ist[si + (SI_N1 if z == 1 else SI_N0)]
            else:
                os.t_state[li, i] = ist[si + SI_N0]
        if not found and ca >= 0:
            yi = ist[hd[H_POS] + x]
            root = ist[hd[H_RS] + (ca * hd[H_H] + s) * hd[H_Y] + yi]
            si = si0 + SI_W * (ist[sf + root] + j)
            i = os.t_n[li]
            os.t_copy[li, i], os.t_state[li, i] = ca, ist[si + (SI_N1 if z == 1 else SI_N0)]
            os.t_n[li] = i + 1


@njit(cache=True)
def occupancy_up(os: OccupancyState, d: int) -> None:
    """Undo :func:`occupancy_down` at depth d."""
    for li in range(os.meta[M_LAYERS]):
        n = os.sv_n[d, li]
        for i in range(n):
            os.t_state[li, i] = os.sv_state[d, li, i]
        os.t_n[li] = n


# -- states and the Python interface -------------------------------------------------------


def _new_state(problem: FactoredProblem, horizon: int) -> OccupancyState:
    """A state for searches of ``horizon`` decisions (layers for depths 0..T-1)."""
    model = problem.search_model(horizon)
    m, t = problem.cells, horizon
    gpow = problem.gamma ** np.arange(t + 1, dtype=np.float64)
    ints = lambda n: np.zeros(n, dtype=np.int64)  # noqa: E731
    return OccupancyState(
        t,
        problem.gamma,
        gpow,
        model.q_minus,
        model.q_plus,
        model.noise_minus,
        model.noise_plus,
        model.sensed,
        model.rest_power,
        model.actions,
        model.n_actions,
        model.dist,
        model.stationary,
        np.zeros((t, N_HEAD), dtype=np.int64),
        np.zeros(t),
        ints(6),
        ints(1 << 16),
        np.zeros(1 << 16),
        ints(t),
        np.zeros((t, t + 1), dtype=np.int64),
        np.zeros((t, t + 1), dtype=np.int64),
        np.zeros((t + 1, t), dtype=np.int64),
        np.zeros((t + 1, t, t + 1), dtype=np.int64),
        ints(m),
        ints(m),
        ints(m),
        ints(1024),
        ints(1024),
        ints(1024),
        ints(1024),
        ints(1024),
        ints(4096),
        ints(4096),
        ints(4096),
        np.zeros(4096),
        np.zeros(4096),
        np.zeros(4096),
        ints(64),
        ints(1024),
        ints(1024),
        np.zeros(64),
        ints(64),
        ints(64),
        np.zeros(64),
        np.zeros(64),
        np.zeros(64),
        np.zeros(64),
        ints(64),
        ints(64),
        ints(64),
        np.zeros(1),
        np.zeros(1),
        np.zeros(1),
        np.zeros(1),
        np.zeros(1),
        np.zeros(1),
        np.zeros(1),
        np.zeros(1),
        np.zeros(1),
        np.zeros(1),
        np.zeros((MEMORY, 1)),
        np.zeros((MEMORY, 1)),
        np.zeros(MEMORY),
        np.zeros(MEMORY),
        np.zeros((t + 1) * m),
    )


#: States kept per problem (weakly) and horizon: the stacks grow once and are reused.
_STATES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def occupancy_state(problem: FactoredProblem, horizon: int) -> OccupancyState:
    """The state for one search of ``horizon`` decisions, with no layer on its stack."""
    states = _STATES.setdefault(problem, {})
    os = states.get(horizon)
    if os is None:
        os = states[horizon] = _new_state(problem, horizon)
    _reset(os)
    return os


@njit(cache=True)
def _reset(os: OccupancyState) -> None:
    """No layer on the stack, counters at 0."""
    os.meta[M_LAYERS], os.meta[M_ITOP], os.meta[M_FTOP] = 0, 0, 0
    os.meta[M_PUSHES], os.meta[M_EVALS] = 0, 0


@njit(cache=True)
def _root_layer(os: OccupancyState, b: LazyBelief, x: int, budget: int) -> tuple:
    """Layer 0 at the root belief (depth 0), solved from mu_lambda with ``budget``
    evaluations; (D, D at the start, evaluations)."""
    _reset(os)
    _build(os, 0, b, x, 0)
    start = _whittle_start(os, 0)
    _solve(os, 0, budget, 0, start)
    value = _finish(os, 0)
    os.meta[M_LAYERS] = 1
    return value, start, os.head[0, H_EVALS]


@njit(cache=True)
def _dual_at(os: OccupancyState, b: LazyBelief, x: int, mu: np.ndarray) -> float:
    """D(mu) of the root layer at multipliers mu (projected on the subspace first)."""
    _reset(os)
    _build(os, 0, b, x, 0)
    hd = os.head[0]
    x_ = os.w_x
    for i in range(hd[H_K] * hd[H_NK]):
        x_[i] = mu[i]
    _project(x_, hd[H_K], hd[H_NK])
    return _passes(os, 0, x_, 0.0, os.w_g)[1]


@njit(cache=True)
def _lambda_at(os: OccupancyState, b: LazyBelief, x: int, lam: float) -> float:
    """D(mu_lambda) of the root layer (the start point of :func:`_whittle_start`)."""
    _reset(os)
    _build(os, 0, b, x, 0)
    return _at_lambda(os, 0, lam)


@njit(cache=True)
def _shape(os: OccupancyState, b: LazyBelief, x: int) -> tuple:
    _reset(os)
    _build(os, 0, b, x, 0)
    hd = os.head[0]
    return hd[H_K], hd[H_NK], hd[H_NS], hd[H_NA]


@dataclass(frozen=True)
class OccupancyBound:
    """The dual value D(mu) (nats) of eq. (O4) at a belief, and how it was found.

    Attributes:
        value: the smallest D(mu) the solver met, an upper bound on V*_h(b).
        start: D at the start mu_lambda (the Whittle-type multipliers).
        evaluations: evaluations of D_tau spent.
        copies, keys, states, slots: the sizes of the relaxation.
    """

    value: float
    start: float
    evaluations: int
    copies: int
    keys: int
    states: int
    slots: int


def _lazy(problem: FactoredProblem, belief: Belief, horizon: int) -> LazyBelief:
    check_horizon(horizon)
    check_belief(problem, belief)
    return root_belief(problem.search_model(horizon), np.array(belief.p, dtype=np.float64))


def occupancy_bound(
    problem: FactoredProblem, belief: Belief, horizon: int, budget: int = FULL_BUDGET
) -> OccupancyBound:
    """U_h(b) = D(mu) of eq. (O4) at ``belief`` with h = ``horizon`` decisions, mu found
    by :func:`_solve` with at most ``budget`` evaluations (0: the start mu_lambda).

    Valid for any budget (proof note).  Raises ValueError for a bad horizon, belief or
    budget.
    """
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 0:
        raise ValueError(f"budget: expected an integer >= 0, got {budget!r}")
    b = _lazy(problem, belief, horizon)
    os = occupancy_state(problem, horizon)
    value, start, evals = _root_layer(os, b, belief.x, budget)
    k, nk, ns, na = (int(v) for v in _shape_of(os))
    return OccupancyBound(float(value), float(start), int(evals), k, nk, ns, na)


@njit(cache=True)
def _shape_of(os: OccupancyState) -> tuple:
    hd = os.head[0]
    return hd[H_K], hd[H_NK], hd[H_NS], hd[H_NA]


def dual_value(
    problem: FactoredProblem, belief: Belief, horizon: int, multipliers: np.ndarray
) -> float:
    """D(mu) of eq. (O4) at ``belief`` for any multipliers (shape (copies * keys,),
    copy-major; projected on sum_c mu_c = 0 first): an upper bound on V*_h(b) whatever
    they are (proof note).  ``dual_shape`` gives the sizes."""
    b = _lazy(problem, belief, horizon)
    os = occupancy_state(problem, horizon)
    mu = np.ascontiguousarray(multipliers, dtype=np.float64)
    k, nk, _, _ = dual_shape(problem, belief, horizon)
    if mu.shape != (k * nk,) or not np.all(np.isfinite(mu)):
        raise ValueError(f"multipliers: expected {k * nk} finite numbers, got shape {mu.shape}")
    return float(_dual_at(os, b, belief.x, mu))


def lambda_value(problem: FactoredProblem, belief: Belief, horizon: int, lam: float) -> float:
    """D(mu_lambda), mu_lambda(c, s, y, a) = gamma^s lambda (1/K - [a = c]): the Whittle
    multipliers with each copy's movement kept, at most the k-step Lagrangian bound
    B_k(lambda) of reference/whittle.py (module docstring)."""
    if not isinstance(lam, int | float) or not math.isfinite(lam):
        raise ValueError(f"lam: expected a finite number, got {lam!r}")
    b = _lazy(problem, belief, horizon)
    os = occupancy_state(problem, horizon)
    return float(_lambda_at(os, b, belief.x, float(lam)))


def dual_shape(problem: FactoredProblem, belief: Belief, horizon: int) -> tuple[int, int, int, int]:
    """(copies, keys, states, slots) of the relaxation at ``belief``."""
    b = _lazy(problem, belief, horizon)
    os = occupancy_state(problem, horizon)
    return tuple(int(v) for v in _shape(os, b, belief.x))
