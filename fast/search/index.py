"""The index policy: each sensable cell's Whittle index from the single-cell problems of the bound.

Assumptions: a monitoring problem (fast/model/problem.py) with |Z| = 2; cells are
independent given the actions (Corollary, eqs. 9-10), so a cell alone is the
single-arm problem of the Lagrangian bound (reference/whittle.py, eq. L2).

The single-cell problem.  Cell c with belief q = P(Y_c = 1) (the lazy state (p, age)
of fast/model/belief.py) and k steps left, at a charge lambda per sensing:

    W_k(q; lambda) = max( R(q) - lambda + gamma sum_z p(z | q) W_{k-1}(q_z; lambda),   (sense)
                          gamma W_{k-1}(r_c q; lambda) ),                              (rest)

W_0 = 0, where R(q) = I(Y'_c; Z') of eq. (10) at the predictive belief w_c q and q_z is
the Bayes update of eq. (1).  Its *Whittle index* is the charge at which sensing now and
resting now are equally good:

    nu_k(q) = sup{ lambda in [-3/4, 3/4] : sense(q; lambda) >= rest(q; lambda) },

found by :data:`BISECTIONS` bisection steps on the sign of Delta = sense - rest
(:func:`arm_index`; resolution 1.5 / 2^32 nats).  The tree, the recursion and the
bisection are those of the bound's arm, fast/search/arm.py (``grow``,
``indifference_charge``: its pass for values only, W = max(sense, rest), as the index
needs no plays).  In Case 1 (r_c = identity) a rest
never changes q, so W_k = max(0, S_k) with S_k the sensing value (by induction: a rest
is worth gamma W_{k-1}(q) = gamma max(0, S_{k-1}) and S_{k-1} <= S_k; so the tree has no
rest children and a rest is worth 0, 2^H - 1 nodes of one value each), Delta >= 0 iff
S_k >= 0, S_k decreases strictly in lambda (slope <= -1) and the bisection finds the
unique root: nu_k is the finite-horizon Gittins index (the best ratio of expected
discounted information to expected discounted sensings over stopping times), nu_k >= R(q)
and nu_1 = R(q).  With other rest chains (Case 2) an arm need not be indexable; the
bisection then returns one point where Delta changes sign, which still defines a
deterministic policy (tests/test_index.py::test_case1_index_by_hand checks a two-step
index by hand, test_one_step_index_is_the_reward the closed form at one step).

The policy.  At a belief in cell x at depth d (t = T - d decisions left) the index policy
moves to and senses

    a = argmax_{a in A(x)} nu_{min(t, H)}(cell a at depth d)

(ties, within TIE_TOLERANCE, to the lowest index), H = ``lookahead``: the index of a cell
is computed over at most H steps of its own problem, a tree of at most (3^H - 1) / 2
nodes (2^H - 1 in Case 1), so a decision costs O(|A(x)| 3^H) whatever the grid size.
H = 1 gives nu_1 = R: the greedy policy pi_G (test_lookahead_one_is_greedy).

Its certified gap.  :class:`Index` returns, besides the action, the policy's exact
expected value V^{pi_I}_T(b) (policy evaluation over its observation tree: 2^T - 1
decisions, every p(z | b, a) > 0 branch) and a valid upper bound U >= V*_T(b) (the
bound code of fast/search/bounds.py at the root, default ``whittle-k``:
U = max_a R(b, a) + gamma sum_z p(z | b, a) U_{T-1}(tau(b, a, z))), so
V* - V^{pi_I} <= U - V^{pi_I} = ``gap`` (tests/test_index.py::
test_certificate_brackets_the_exact_optimum).  Both are floats, so the reported
``value`` = ``lower`` and ``upper`` are V^{pi_I} - e and U + e with e the rounding
allowance of fast/search/certificate.py (L <= U as printed, degenerate problems included).

Our reading.  The brief's "each reachable cell's Whittle index" is read as the index of
every cell the agent can sense now, A(x): the movement constraint is what makes the
actions irrevocable (Section IV), and only these cells are choices.  Measured on the
6 x 6 grid (``mabsense bench --fast index``), this policy is not better than pi_G: a
cell's index assumes it can be sensed again at any later step, which the moving agent
cannot do.
"""

from __future__ import annotations

import time
import weakref
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, types
from numba.experimental import structref

from mabsense.core import check_horizon
from mabsense.fast.model.belief import (
    LazyBelief,
    check_belief,
    likelihoods,
    posterior,
    touch,
    untouch,
)
from mabsense.fast.model.information import (
    TIE_TOLERANCE,
    fill_memo,
    memo_lookup,
    root_belief,
)
from mabsense.fast.search.arm import ARM_FIELDS, arm_arrays, grow, indifference_charge
from mabsense.fast.search.arms import (
    ArmState,
    arm_row,
    arm_state,
    check_trees,
    uses_compact_trees,
)
from mabsense.fast.search.bound_registry import VALID_BOUNDS, valid_bound_code
from mabsense.fast.search.bounds import node_bounds
from mabsense.fast.search.certificate import rounding_slack
from mabsense.fast.search.decision import Decision
from mabsense.fast.search.search_bounds import SearchBounds, search_bounds
from mabsense.fast.search.tree import (
    ACTION,
    ACTION_NODES,
    BELIEF,
    BELIEF_NODES,
    PRUNED_NODES,
    Trace,
    add_node,
    new_trace,
    record_graph,
)
from mabsense.fast.search.whittle import WhittleState, search_state

if TYPE_CHECKING:
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem, SearchModel

__all__ = [
    "BISECTIONS",
    "MAX_LOOKAHEAD",
    "VALID_BOUNDS",
    "IndexState",
    "index_action",
    "index_value",
    "new_index_state",
    "root_upper_bound",
    "search",
    "whittle_index",
]

#: The bisection interval of the index (nats): every reward is in [0, ln 2] < 3/4.
LAMBDA_LO, LAMBDA_HI = -0.75, 0.75
#: Bisection steps of :func:`arm_index`.
BISECTIONS = 32
#: Largest lookahead H (a cell's tree has up to (3^H - 1) / 2 nodes: 265720 at H = 12).
MAX_LOOKAHEAD = 12


def check_lookahead(lookahead: object) -> int:
    """A lookahead H must be an integer in 1..MAX_LOOKAHEAD."""
    if isinstance(lookahead, bool) or not isinstance(lookahead, int | np.integer):
        raise ValueError(f"lookahead: expected an integer, got {lookahead!r}")
    if not 1 <= lookahead <= MAX_LOOKAHEAD:
        raise ValueError(f"lookahead: must be in 1..{MAX_LOOKAHEAD}, got {lookahead}")
    return int(lookahead)


# -- the single-cell trees and the index (numba) ---------------------------------------

#: Fields of an IndexState (see the class docstring): the arm tree's (arm.ARM_FIELDS),
#: then the index cache's.
INDEX_FIELDS = (*ARM_FIELDS, "stationary", "lookahead", "value", "stamp", "counts")


@structref.register
class IndexStateType(types.StructRef):
    """The numba type of :class:`IndexState`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class IndexState(structref.StructRefProxy):
    """One decision's index cache and the scratch of one single-cell tree.

    Model (from the SearchModel, fast/model/problem.py): ``horizon`` T, ``lookahead`` H,
    ``gamma``, ``stationary``, the noise, ``sensed`` and ``rest_power``.  Cache:
    ``value[c, d]`` = nu of cell c at depth d, valid while ``stamp[c, d]`` = the cell's
    LazyBelief version + 1 (versions are never reused within a decision).  Scratch: one
    cell's tree of at most H steps in the layout of fast/search/arm.py (no rest children
    in Case 1; ``self_rest`` False: a node without a rest child rests at 0), its backward
    pass (``scratch``) and growth stack.  ``counts[0]`` = indices computed.  Built by
    :func:`new_index_state`.
    """


structref.define_proxy(IndexState, IndexStateType, list(INDEX_FIELDS))


@njit(cache=True)
def _make_state(fields: tuple) -> IndexState:
    """The IndexState of ``fields`` (INDEX_FIELDS order), built in a cached kernel: no process
    compiles the proxy's constructor (fast/model/belief.py, start-up)."""
    return IndexState(*fields)


def _arm_capacity(steps: int, stationary: bool) -> int:
    """Nodes of a single-cell tree over ``steps`` steps (a rest child only if not Case 1)."""
    return (1 << steps) - 1 if stationary else (3**steps - 1) // 2


def new_index_state(model: SearchModel, lookahead: int) -> IndexState:
    """The state of one decision's index policy for the model's horizon."""
    m, horizon = model.sensed.shape[0], model.horizon
    steps = min(check_lookahead(lookahead), horizon)
    capacity = _arm_capacity(steps, model.stationary)
    fields = arm_arrays(model, capacity, capacity, False, steps)  # rest 0 where no rest child
    fields.update(
        stationary=model.stationary,
        lookahead=steps,
        value=np.zeros((m, horizon)),
        stamp=np.zeros((m, horizon), dtype=np.int64),
        counts=np.zeros(1, dtype=np.int64),
    )
    return _make_state(tuple(fields[name] for name in INDEX_FIELDS))


@njit(cache=True)
def arm_index(ix: IndexState, c: int, p: float, age: int, steps: int) -> float:
    """nu_steps of cell c at the lazy state (p, age) (module docstring), in nats.

    Cell c's tree over ``steps`` steps (``arm.grow`` from depth T - steps), then
    ``arm.indifference_charge`` on [LAMBDA_LO, LAMBDA_HI].  In Case 1 the tree has no
    rest children, so a rest is worth 0 (the arm's pass without ``self_rest``): the
    stopping form W_k = max(0, S_k) of the module docstring.
    """
    root = ix.horizon - steps
    grow(ix, c, p, age, root, root, not ix.stationary, 0)
    ix.counts[0] += 1
    return indifference_charge(ix, LAMBDA_LO, LAMBDA_HI, BISECTIONS)


@njit(cache=True, inline="always")
def cell_index(b: LazyBelief, ix: IndexState, c: int, d: int) -> float:
    """nu_{min(T - d, H)} of cell c in b at depth d, cached per (cell version, depth)."""
    stamp = b.version[c] + 1
    if ix.stamp[c, d] == stamp:
        return ix.value[c, d]
    out = arm_index(ix, c, b.p[c], d - b.t[c], min(b.horizon - d, ix.lookahead))
    ix.value[c, d], ix.stamp[c, d] = out, stamp
    return out


@njit(cache=True)
def index_choice(b: LazyBelief, ix: IndexState, x: int, d: int) -> int:
    """The index policy's action index j in A(x) at depth d (ties to the lowest index)."""
    best, best_v = 0, -np.inf
    for j in range(b.n_actions[x]):
        v = cell_index(b, ix, b.actions[x, j], d)
        if v > best_v + TIE_TOLERANCE:
            best, best_v = j, v
    return best


@njit(cache=True)
def policy_value(b: LazyBelief, ix: IndexState, tr: Trace, x: int, d: int, me: int) -> float:
    """V^{pi_I}_h(b), h = T - d >= 1: the index policy's exact expected value from the lazy
    belief b in cell x at depth d (eq. 3 with the max replaced by the policy's action).

    Counts (and records when ``tr.on``; ``me`` is this node's row) follow
    fast/search/exhaustive.py: one action node per decision, its children belief nodes.
    """
    j = index_choice(b, ix, x, d)
    a = b.actions[x, j]
    s, r, found = memo_lookup(b, a, d)
    if not found:
        s, r = fill_memo(b, a, d)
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
            if d + 1 < b.horizon:
                old = touch(b, a, posterior(b, s, z, eta), d + 1)
                below = policy_value(b, ix, tr, a, d + 1, child)
                untouch(b, a, old)
                future += eta * below
            if tr.on:
                tr.value[child] = below
    q = r + b.gamma * future
    if tr.on:
        tr.value[node] = q
    return q


@njit(cache=True)
def _root_bounds(sb: SearchBounds, b: LazyBelief, x: int, row: np.ndarray) -> float:
    """max_a U(b, a) at the root (depth 0) of b in cell x, U of the bound bundle ``sb``
    (fast/search/bounds.py ``node_bounds``); row[0..2] get s, R and U of A(x)."""
    n = b.n_actions[x]
    for j in range(n):
        s, r, found = memo_lookup(b, b.actions[x, j], 0)
        if not found:
            s, r = fill_memo(b, b.actions[x, j], 0)
        row[0, j], row[1, j] = s, r
    node_bounds(sb, b, x, 0, row)
    best = -np.inf
    for j in range(n):
        best = max(best, row[2, j])
    return best


@njit(cache=True)
def _root_arm_bounds(
    b: LazyBelief, ws: WhittleState, arms: ArmState, x: int, row: np.ndarray
) -> float:
    """As :func:`_root_bounds` for ``whittle-k`` on the compact trees of fast/search/arms.py."""
    n = b.n_actions[x]
    for j in range(n):
        s, r, found = memo_lookup(b, b.actions[x, j], 0)
        if not found:
            s, r = fill_memo(b, b.actions[x, j], 0)
        row[0, j], row[1, j] = s, r
    arm_row(arms, b, x, 0, row)
    best = -np.inf
    for j in range(n):
        best = max(best, row[2, j])
    return best


@njit(cache=True)
def _indices_computed(ix: IndexState) -> int:
    return ix.counts[0]


@njit(cache=True)
def _set_value(tr: Trace, row: int, value: float, upper: float) -> None:
    tr.value[row] = value
    tr.lower[row] = value
    tr.upper[row] = upper


# -- Python API -----------------------------------------------------------------------


def root_upper_bound(
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    bound: str = "whittle-k",
    trees: str = "auto",
) -> tuple[float, dict[int, float]]:
    """A valid upper bound U >= V*_T(b) and the action bounds {a: U(b, a) >= Q*(b, a)}.

    U(b, a) = R(b, a) + gamma sum_z p(z | b, a) U_{T-1}(tau(b, a, z)) with U_{T-1} the
    bound ``bound`` (a name of :data:`VALID_BOUNDS`), so U = max_a U(b, a) >= V*.
    ``whittle-k`` is computed by fast/search/whittle.py, or on the compact trees of
    fast/search/arms.py (``trees``: "auto" where whittle.py's would be large,
    ``arms.uses_compact_trees``; the same values).  Raises ValueError for a bound that
    is not valid, or, for ``whittle``, arm trees too large for fast/search/whittle.py.
    """
    check_horizon(horizon)
    check_belief(problem, belief)
    code = valid_bound_code(bound)
    check_trees(trees, bound)
    model = problem.search_model(horizon)
    b = root_belief(model, np.array(belief.p))
    row = np.zeros((5, model.actions.shape[1]))
    if uses_compact_trees(problem, horizon, code, trees):
        ws = search_state(problem, belief, horizon, None)
        arms = arm_state(problem, belief, horizon)
        upper = float(_root_arm_bounds(b, ws, arms, belief.x, row))
    else:
        upper = float(
            _root_bounds(search_bounds(problem, belief, horizon, code, False), b, belief.x, row)
        )
    actions = problem.action_set(belief.x)
    return upper, {a: float(row[2, j]) for j, a in enumerate(actions)}


#: Index states kept per problem (weakly) and (horizon, lookahead): allocated once, their
#: cache emptied for each use (:func:`_forget`).
_STATES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


@njit(cache=True)
def _forget(ix: IndexState) -> None:
    """Empty the index cache (stamps of an earlier belief's versions) and the count."""
    ix.stamp[:, :] = 0
    ix.counts[0] = 0


def _index_setup(
    problem: FactoredProblem, belief: Belief, horizon: int, lookahead: int
) -> tuple[LazyBelief, IndexState]:
    check_horizon(horizon)
    check_belief(problem, belief)
    model = problem.search_model(horizon)
    states = _STATES.setdefault(problem, {})
    key = (horizon, check_lookahead(lookahead))
    if key not in states:
        states[key] = new_index_state(model, lookahead)
    _forget(states[key])
    return root_belief(model, np.array(belief.p)), states[key]


def whittle_index(
    problem: FactoredProblem, belief: Belief, cell: int, horizon: int, lookahead: int = 4
) -> float:
    """nu_{min(T, H)} of ``cell`` at ``belief`` (depth 0, T = ``horizon``), in nats."""
    if isinstance(cell, bool) or not isinstance(cell, int) or not 0 <= cell < problem.cells:
        raise ValueError(f"cell: expected a cell in 0..{problem.cells - 1}, got {cell!r}")
    b, ix = _index_setup(problem, belief, horizon, lookahead)
    return float(cell_index(b, ix, cell, 0))


def index_action(problem: FactoredProblem, belief: Belief, horizon: int, lookahead: int = 4) -> int:
    """The index policy's action at ``belief`` with ``horizon`` decisions left."""
    b, ix = _index_setup(problem, belief, horizon, lookahead)
    return problem.action_set(belief.x)[int(index_choice(b, ix, belief.x, 0))]


def index_value(
    problem: FactoredProblem, belief: Belief, horizon: int, lookahead: int = 4
) -> float:
    """V^{pi_I}_T(b): the index policy's exact expected value over T = ``horizon`` steps."""
    b, ix = _index_setup(problem, belief, horizon, lookahead)
    tr = new_trace(horizon, problem.actions.shape[1])
    return float(policy_value(b, ix, tr, belief.x, 0, -1))


def search(
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    *,
    lookahead: int,
    bound: str,
    trees: str,
    tree: bool,
) -> Decision:
    """The index policy's Decision at ``belief`` (``Index.search``, whose fields these are;
    inputs checked by ``plan``): the policy's action and exact value V^{pi_I}_T(b), and its
    certified gap to the bound ``bound`` (module docstring)."""
    start = time.perf_counter()
    b, ix = _index_setup(problem, belief, horizon, lookahead)
    width = problem.actions.shape[1]
    tr = new_trace(horizon, width)
    tr.counts[BELIEF_NODES] = 1
    value = float(policy_value(b, ix, tr, belief.x, 0, -1))
    action = problem.action_set(belief.x)[int(index_choice(b, ix, belief.x, 0))]
    policy_seconds = time.perf_counter() - start
    computed = int(_indices_computed(ix))  # before a recording rerun reuses the state
    upper, action_bounds = root_upper_bound(problem, belief, horizon, bound, trees)
    slack = rounding_slack(horizon, upper)  # fast/search/certificate.py
    value, upper = value - slack, upper + slack
    seconds = time.perf_counter() - start
    graph = None
    if tree:
        rec = new_trace(horizon, width, int(tr.counts[: PRUNED_NODES + 1].sum()) + 1)
        rec.counts[BELIEF_NODES] = 1
        me = add_node(rec, BELIEF, -1, 0, belief.x, -1, 1.0)
        b2, ix2 = _index_setup(problem, belief, horizon, lookahead)
        _set_value(rec, me, float(policy_value(b2, ix2, rec, belief.x, 0, me)), upper)
        graph = record_graph(rec)
    return Decision(
        action=action,
        value=value,
        q_values={action: value},
        belief_nodes=int(tr.counts[BELIEF_NODES]),
        action_nodes=int(tr.counts[ACTION_NODES]),
        seconds=seconds,
        tree=graph,
        stats={
            "lower": value,
            "upper": upper,
            "gap": upper - value,
            "upper_bounds": action_bounds,
            "root_bound": upper,
            "policy_seconds": policy_seconds,
            "indices_computed": computed,
        },
    )
