"""One cell's arm (fast/search/arm.py): its tree, its value at lambda, the tie rule, the minimiser.

* ``test_tree_layout``: ``grow`` lays a tree out in preorder (children after their
  parent, a node's subtree the id range [n, end[n])), with every child a history has:
  (3^T - 1) / 2 nodes with rests, 2^T - 1 without, fewer where an observation has
  probability 0.
* ``test_pass_equals_the_reference_arm``: (W, N) at the root of a full tree (with rests,
  sensable from e_c on) and of a compact tree (fast/search/arms.py), and W at the root of
  the index's trees, equal the exact single-arm value iteration of reference/whittle.py
  (``arm_solution``) within 1e-12, Case 1, Case 2 and own rest chains.
* ``test_compact_case1_tree_equals_the_full_tree``: in Case 1 the compact tree (without
  rests) gives, for every k, the same bits as the full tree's node with k steps left.
* ``test_short_values_equal_the_pass``: the unrolled last steps (``leaf_value`` ..
  ``bough_value``) give the bits of the backward pass at every node with at most four
  steps left.
* ``test_tie_goes_to_more_plays``: ``choose`` by hand.
* ``test_grid_minimum_of_convex_curves``: ``grid_minimum`` returns the minimum of any
  convex piecewise-linear curve on the grid given its left derivatives, from any warm
  start (the property of the module's math note).
* ``test_compact_bound_is_the_curve_minimum``: the compact trees' bound equals the
  minimum over the whole grid of the full trees' curve.
"""

from __future__ import annotations

import itertools
from fractions import Fraction as F

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit, types
from numba.core.extending import overload_method
from numba.experimental import structref

from mabsense.fast.experiments.bench.common import grid_problem, random_beliefs
from mabsense.fast.model.information import TIE_TOLERANCE
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search import arms
from mabsense.fast.search.arm import (
    LAMBDAS,
    arm_pass,
    bough_value,
    branch_value,
    choose,
    grid_minimum,
    grow,
    leaf_value,
    twig_value,
)
from mabsense.fast.search.index import new_index_state
from mabsense.fast.search.whittle import search_state, whittle_curve
from mabsense.reference.domains import Monitoring
from mabsense.reference.whittle import arm_solution, arms_from_monitoring, lambda_grid
from tests.cases import CASES

GRID = lambda_grid(2)
PICKS = (0, 100, 300, 600, 1024)


def noiseless_pair() -> Monitoring:
    """Two cells, a perfect sensor, cell 0 surely empty: its z = 1 has probability 0."""
    return Monitoring.from_graph(
        nx.path_graph(2),
        x0=0,
        prior=[F(0), F(1, 2)],
        sensed=[(F(0), F(1)), (F(1, 10), F(9, 10))],
        q_minus=F(0),
        q_plus=F(0),
    )


@njit
def tree(s: object) -> tuple:
    """A state's tree arrays (a structref's fields are not Python attributes)."""
    return s.depth, s.end, s.child, s.eta, s.scratch, s.self_rest


@njit
def roots(ws: object) -> tuple:
    """A WhittleState's cell roots, rest chains and tail rows."""
    return ws.cell_root, ws.root_chain, ws.tail


@njit
def compact_roots(s: object) -> np.ndarray:
    """An ArmState's cell roots (-1: no tree)."""
    return s.cell_root


def subtree_ok(child: np.ndarray, end: np.ndarray, n: int) -> bool:
    """Children after n and inside [n, end[n]), and the children's ranges tile it."""
    kids = sorted(int(c) for c in child[n] if c >= 0)
    if not kids:
        return end[n] == n + 1
    if kids[0] != n + 1 or any(end[a] != b for a, b in itertools.pairwise(kids)):
        return False
    return end[kids[-1]] == end[n]


@pytest.mark.parametrize("name", ["2x2-case1", "2x2-case2"])
def test_tree_layout(name: str) -> None:
    fp = FactoredProblem.from_monitoring(CASES[name])
    horizon = 4
    ws = search_state(fp, fp.initial_belief(), horizon, "plain")
    depth, end, child, _, _, _ = tree(ws)
    cell_root = roots(ws)[0]
    n_nodes = int(end[cell_root[-1]])
    assert n_nodes == fp.cells * (3**horizon - 1) // 2  # every eta > 0 here
    assert all(subtree_ok(child, end, n) for n in range(n_nodes))
    for c in range(fp.cells):
        root = int(cell_root[c])
        assert end[root] - root == (3**horizon - 1) // 2
        assert depth[child[root, 0]] == 1 and depth[child[root, 2]] == 1
    ix = new_index_state(fp.search_model(horizon), horizon)
    _, end, child, _, _, self_rest = tree(ix)
    assert not self_rest  # the index rests at 0 where a Case 1 tree has no rest child
    size = grow(ix, 1, float(fp.prior[1]), 0, 0, 0, not fp.stationary, 0)
    assert size == (2**horizon - 1 if fp.stationary else (3**horizon - 1) // 2)
    assert all(subtree_ok(child, end, n) for n in range(size))


def test_tree_without_an_impossible_observation() -> None:
    fp = FactoredProblem.from_monitoring(noiseless_pair())
    ws = search_state(fp, fp.initial_belief(), 3, "plain")
    _, end, child, eta, _, _ = tree(ws)
    root = int(roots(ws)[0][0])
    assert eta[root, 1] == 0.0 and child[root, 2] == -1
    assert end[root] - root == 7  # rest, z = 0 only: 1 + 2 + 4 nodes


def reference_arm(spec: Monitoring, c: int, steps: int, j: int, earliest: int) -> tuple:
    solution = arm_solution(arms_from_monitoring(spec)[c], steps, GRID[j], spec.gamma, earliest)
    return float(solution.value), float(solution.plays)


@pytest.mark.parametrize("name", ["2x2-case1", "2x2-case2", "3x1-own-chains", "triangle-case2"])
def test_pass_equals_the_reference_arm(name: str) -> None:
    spec = CASES[name]
    fp = FactoredProblem.from_monitoring(spec)
    b = fp.initial_belief()
    horizon = 3
    model = fp.search_model(horizon)
    for variant in ("plain", "k"):  # full trees: W and N at every cell's root
        ws = search_state(fp, b, horizon, variant)
        scratch, cell_root = tree(ws)[4], roots(ws)[0]
        for c in range(fp.cells):
            first = max(int(model.dist[fp.x0, c]) - 1, 0) if variant == "k" else 0
            for j in PICKS:
                arm_pass(ws, cell_root[c], LAMBDAS[j])
                w, n = scratch[0, 0]
                assert (w, n) == pytest.approx(reference_arm(spec, c, horizon, j, first), abs=1e-12)
    s = arms.arm_state(fp, b, horizon)  # compact trees, from the first sensable step
    (_, _, _, _, scratch, self_rest), cell_root = tree(s), compact_roots(s)
    for c in range(fp.cells):
        first = max(int(model.dist[fp.x0, c]) - 1, 0)
        if first < horizon:
            for j in PICKS:
                arm_pass(s, cell_root[c], LAMBDAS[j])
                w, n = scratch[0, horizon - first if self_rest else 0] * fp.gamma**first
                expected = reference_arm(spec, c, horizon, j, first)  # first forced rests
                assert (w, n) == pytest.approx(expected, abs=1e-12)
    ix = new_index_state(model, horizon)  # the index's trees: W (its N is not used)
    scratch = tree(ix)[4]
    for c in range(fp.cells):
        grow(ix, c, float(fp.prior[c]), 0, 0, 0, not fp.stationary, 0)
        for j in PICKS:
            arm_pass(ix, 0, LAMBDAS[j])
            w = reference_arm(spec, c, horizon, j, 0)[0]
            assert scratch[0, 0, 0] == pytest.approx(w, abs=1e-12)


@pytest.mark.parametrize("name", ["2x2-case1", "3x2-case1"])
def test_compact_case1_tree_equals_the_full_tree(name: str) -> None:
    fp = FactoredProblem.from_monitoring(CASES[name])
    b = fp.initial_belief()
    horizon = 4
    ws, s = search_state(fp, b, horizon, "plain"), arms.arm_state(fp, b, horizon)
    compact, full, root_chain = tree(s), tree(ws), roots(ws)[1]
    assert compact[5] and not full[5]  # without rests, with rests
    dist = fp.search_model(horizon).dist[fp.x0]
    for c, root in enumerate(compact_roots(s)):
        first = max(int(dist[c]) - 1, 0)
        if root < 0:
            continue
        for j in PICKS:
            arm_pass(s, root, LAMBDAS[j])
            for k in range(1, horizon - first + 1):
                arm_pass(ws, root_chain[c, horizon - k], LAMBDAS[j])
                assert tuple(compact[4][0, k]) == tuple(full[4][0, 0])


@pytest.mark.parametrize(
    "spec", [CASES["3x1-own-chains"], noiseless_pair()], ids=["chains", "zero-probability"]
)
def test_short_values_equal_the_pass(spec: Monitoring) -> None:
    fp = FactoredProblem.from_monitoring(spec)
    horizon = 5
    for variant in ("plain", "k"):
        ws = search_state(fp, fp.initial_belief(), horizon, variant)
        depth, end, child, _, scratch, _ = tree(ws)
        cell_root, _, tail = roots(ws)
        for j in PICKS:
            lam = LAMBDAS[j]
            for n in range(int(end[cell_root[-1]])):
                steps = horizon - int(depth[n])
                if steps <= 4:
                    arm_pass(ws, n, lam)
                    expected = tuple(scratch[0, 0])
                    assert short_value(lam, fp.gamma, tail, child, n, steps) == expected


def short_value(
    lam: float, gamma: float, tail: np.ndarray, child: np.ndarray, n: int, steps: int
) -> tuple[float, float]:
    """The unrolled form for ``steps`` left (fast/search/whittle.py's dispatch)."""
    if steps == 1:
        return leaf_value(lam, tail[n, 0])
    if steps == 2:
        return twig_value(lam, gamma, tail, n)
    if steps == 3:
        return branch_value(lam, gamma, tail, child, n)
    return bough_value(lam, gamma, tail, child, n)


def test_tie_goes_to_more_plays() -> None:
    half = TIE_TOLERANCE / 2
    assert choose(1.0, 2.0, 1.0 + half, 1.0) == (1.0, 2.0)  # a tie: sensing has more plays
    assert choose(1.0 + half, 0.5, 1.0, 1.0) == (1.0, 1.0)  # a tie: resting has more plays
    assert choose(1.0 + 4 * half, 0.5, 1.0, 1.0) == (1.0 + 4 * half, 0.5)  # sensing better
    assert choose(1.0, 2.0, 1.0 + 4 * half, 1.0) == (1.0 + 4 * half, 1.0)  # resting better
    assert choose(-np.inf, 0.0, 0.0, 0.0) == (0.0, 0.0)  # sensing not allowed


# -- the minimiser on curves of its own ----------------------------------------------


@structref.register
class CurveType(types.StructRef):
    """A state holding only a curve on the grid: B(lambda_j) and its left derivative."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Curve(structref.StructRefProxy):
    """``lam`` (the grid), ``values`` and ``slopes`` at its points."""


structref.define_proxy(Curve, CurveType, ["lam", "values", "slopes"])


@overload_method(CurveType, "bound_point")
def _curve_point(s, x, t, j):  # no annotations: numba would take them as the accepted types
    return lambda s, x, t, j: (s.values[j], s.slopes[j])


#: The module's minimiser, compiled apart for curves (not into the package's cache).
curve_minimum = njit(grid_minimum.py_func)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.integers(-4096, 4096), st.integers(-6, 6)), min_size=1, max_size=6),
    st.lists(st.integers(0, 1024), min_size=1, max_size=4),
)
def test_grid_minimum_of_convex_curves(pieces: list[tuple[int, int]], starts: list[int]) -> None:
    """B = max_k (a_k + b_k lambda), exactly in floats (a_k in units of 1/4096, lambda_j =
    3 j / 4096), with a last piece of slope 8 that alone attains the max at lambda_max (the
    slope there is > 0, as B's is, note (vi)); its left derivative at lambda_j is the least
    b_k of the pieces attaining the max there."""
    top = 3 * 1024  # lambda_max in units of 1/4096
    last = max(a + b * top for a, b in pieces) - 8 * top + 1
    pieces = [*pieces, (last, 8)]
    lam = np.array(LAMBDAS)
    lines = np.array([[a / 4096 + b * x for a, b in pieces] for x in lam])
    values = lines.max(axis=1)
    slopes = np.array(
        [min(b for (_, b), v in zip(pieces, row, strict=True) if v == row.max()) for row in lines],
        dtype=np.float64,
    )
    curve = Curve(lam, values, slopes)
    for start in starts:
        value, j = curve_minimum(curve, 0, 1, start)
        assert value == values.min() == values[j]


@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_compact_bound_is_the_curve_minimum(case: str) -> None:
    problem = grid_problem(2, case)
    for b in random_beliefs(problem, 3, np.random.default_rng(7)):
        for horizon in (2, 4, 5):
            values, _ = whittle_curve(problem, b, horizon, "k")
            assert arms.arm_bound(problem, b, horizon) == pytest.approx(values.min(), abs=1e-12)
