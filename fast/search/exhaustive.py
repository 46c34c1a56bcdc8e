"""Exhaustive search of eq. (3) over the whole belief tree to depth T.

Assumptions: factored beliefs (fast/model/problem.py); every node to depth T is visited.

    Q_h(b, a) = R(b, a) + gamma * sum_{z: p(z|b,a) > 0} p(z | b, a) V*_{h-1}(tau(b, a, z)),
    V*_h(b)   = max_{a in A(x)} Q_h(b, a),        V*_0 = 0,

by depth-first recursion in numba on lazy factored beliefs (fast/model/belief.py): a
node changes one cell, then restores it.  The max scans A(x) in index order and
keeps the incumbent unless beaten by more than TIE_TOLERANCE (exact ties go to
the lowest index, as in the reference).  Checked against the exact reference
(tests/test_fast_planners.py::test_fast_values_equal_the_exact_values) and, on the
6 x 6 grid, against a plain recursion
(tests/test_fast_6x6.py::test_exhaustive_equals_a_plain_recursion_on_the_grid).

Counting convention (the same for every planner).  A *belief node* is the root
or any child tau(b, a, z) with p(z | b, a) > 0 of an evaluated action node,
including the children at depth T (only their probability is computed, not
their posterior).  An *action node* is a pair (b, a) whose Q-value is evaluated,
by recursion or at the last step as R(b, a).  For a full tree with every
p(z | b, a) > 0, belief nodes = 1 + 2 * action nodes.  tests/test_fast_planners.py
counts a 2-cell tree by hand.

Which one Table I of the paper counts.  ``mabsense bench --fast table1``
prints the mean exhaustive counts over the 36 start cells of the 6x6 grid
(every p(z | b, a) > 0 there, so the counts do not depend on the belief) beside
Table I, and reports/case1.md does the same over the sampled beliefs: the
paper's "nodes" are the action nodes (within a few per cent at T = 3; belief
nodes are twice as many), with a gap that grows with T (our per-level growth is
about 9.1, the paper's about 9.5-9.7), which we could not attribute to any
counting convention we tried.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from mabsense.fast.model.belief import LazyBelief, likelihoods, posterior, touch, untouch
from mabsense.fast.model.information import TIE_TOLERANCE, fill_memo, memo_lookup, root_belief
from mabsense.fast.search.decision import Decision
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

if TYPE_CHECKING:
    from collections.abc import Callable

    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem

__all__ = ["SearchResult", "decision", "run_search", "search", "tree_decision"]


@dataclass(frozen=True)
class SearchResult:
    """What a tree search (exhaustive search, RTBSS) finds: the root decision and its counts.

    ``trace`` is the recording run's Trace (None without ``record``); its rows[0]
    and best[0] describe the root.
    """

    action: int
    value: float
    q_values: dict[int, float]
    belief_nodes: int
    action_nodes: int
    pruned_nodes: int
    seconds: float
    trace: Trace | None


@njit(cache=True)
def _value(b: LazyBelief, tr: Trace, x: int, d: int, me: int) -> float:
    """V*_h(b) of eq. (3) at a lazy belief of depth d in cell x, h = T - d >= 1.

    Leaves Q_h(b, a_j) in tr.rows[d, 3, j] and the argmax index in tr.best[d];
    ``me`` is this node's record row (when tr.on).  Fields are read where they
    are used (fast/model/belief.py, performance notes).
    """
    h = b.horizon - d
    value, arg = -np.inf, -1
    for j in range(b.n_actions[x]):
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
                if h > 1:
                    old = touch(b, a, posterior(b, s, z, eta), d + 1)
                    below = _value(b, tr, a, d + 1, child)
                    untouch(b, a, old)
                    future += eta * below
                if tr.on:
                    tr.value[child] = below
        q = r + b.gamma * future
        tr.rows[d, 3, j] = q
        if tr.on:
            tr.value[node] = q
        if q > value + TIE_TOLERANCE:
            value, arg = q, j
    tr.best[d] = arg
    return value


@njit(cache=True)
def _set_value(tr: Trace, row: int, value: float) -> None:
    tr.value[row] = value


def run_search(
    problem: FactoredProblem,
    belief: Belief,
    horizon: int,
    record: bool,
    kernel: Callable[[LazyBelief, Trace, int], float],
) -> tuple[float, Trace, Trace | None, float]:
    """Run ``kernel(b, trace, root_row)`` from ``belief``, and again recording if ``record``.

    The root belief node is counted (and recorded) here.  Recursive kernels are
    entered from Python only, never with a literal argument from jitted code: a
    literal makes numba compile a second signature, and its cache of recursive
    functions with two signatures segfaults (numba issue #6713).  The recording
    run is the same deterministic search with a record sized by the first run's
    counts, so it visits the same tree.  Returns the value, the plain run's Trace,
    the recording run's Trace (or None) and the plain run's wall time (tables
    and search).
    """
    model = problem.search_model(horizon)
    width = model.actions.shape[1]

    def run(tr: Trace) -> float:
        tr.counts[BELIEF_NODES] = 1
        me = add_node(tr, BELIEF, -1, 0, belief.x, -1, 1.0) if tr.on else -1
        value = kernel(root_belief(model, np.array(belief.p)), tr, me)
        if tr.on:
            _set_value(tr, me, value)
        return value

    start = time.perf_counter()
    tr = new_trace(horizon, width)
    value = run(tr)
    seconds = time.perf_counter() - start
    if not record:
        return value, tr, None, seconds
    rec = new_trace(horizon, width, int(tr.counts[: PRUNED_NODES + 1].sum()))
    run(rec)
    return value, tr, rec, seconds


def search(
    problem: FactoredProblem, belief: Belief, horizon: int, record: bool = False
) -> SearchResult:
    """Solve eq. (3) at ``belief`` for ``horizon`` decisions (inputs already checked)."""
    value, tr, rec, seconds = run_search(
        problem, belief, horizon, record, lambda b, t, me: _value(b, t, belief.x, 0, me)
    )
    actions = problem.action_set(belief.x)
    rows, counts = tr.rows, tr.counts
    return SearchResult(
        action=actions[int(tr.best[0])],
        value=float(value),
        q_values={a: float(rows[0, 3, j]) for j, a in enumerate(actions)},
        belief_nodes=int(counts[BELIEF_NODES]),
        action_nodes=int(counts[ACTION_NODES]),
        pruned_nodes=0,
        seconds=seconds,
        trace=rec,
    )


def tree_decision(result: SearchResult, stats: dict, tree: bool) -> Decision:
    """The Decision of a tree search (this module, fast/search/rtbss.py): its result, its
    root ``stats`` and, with ``tree``, the recorded tree as a networkx graph."""
    return Decision(
        action=result.action,
        value=result.value,
        q_values=result.q_values,
        belief_nodes=result.belief_nodes,
        action_nodes=result.action_nodes,
        seconds=result.seconds,
        tree=record_graph(result.trace) if tree else None,
        stats=stats,
    )


def decision(problem: FactoredProblem, belief: Belief, horizon: int, *, tree: bool) -> Decision:
    """Exhaustive search's Decision at ``belief`` (``Exhaustive.search``; inputs checked by
    ``plan``): V* and an optimal action, no stats."""
    return tree_decision(search(problem, belief, horizon, record=tree), {}, tree)
