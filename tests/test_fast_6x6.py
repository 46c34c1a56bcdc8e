"""The paper's 6 x 6 domain: instances, a plain recursion, and the Table I counts."""

import math
from fractions import Fraction

import numpy as np
import pytest
from numba import njit

from mabsense.fast.model.belief import Belief, likelihoods, posterior, touch
from mabsense.fast.model.information import fill_memo, memo_lookup
from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.bounds import (
    BOUND_PK,
    MODE_GREEDY,
    MODE_RELAXED,
    _root,
    evaluate_trees,
    greedy_value,
    node_bounds,
    relaxed_greedy_value,
)
from mabsense.fast.search.exhaustive import search
from mabsense.fast.search.planners import RTBSS, Exhaustive, plan
from mabsense.fast.search.search_bounds import search_bounds
from mabsense.reference.paper import CASES, centre_cell, paper_instance

TIE = 1e-12


def ent(v: float) -> float:
    return -sum(u * math.log(u) for u in (v, 1 - v) if u > 0)


def sense(fp: FactoredProblem, p: list[float], a: int) -> tuple[float, list, list]:
    """R(b, a) and the (p(z | b, a), tau(b, a, z) marginals) of both z, in plain floats."""
    qm, qp = fp.q_minus, fp.q_plus
    pred = [(1 - pi) * fp.rest[i][0] + pi * fp.rest[i][1] for i, pi in enumerate(p)]
    s = (1 - p[a]) * fp.sensed[a][0] + p[a] * fp.sensed[a][1]
    pred[a] = s
    one = s * (1 - qp) + (1 - s) * qm
    etas, children = [], []
    for eta, like in ((1 - one, qp), (one, 1 - qp)):  # z = 0, z = 1
        if eta > 0:
            child = list(pred)
            child[a] = s * like / eta
            etas.append(eta)
            children.append(child)
    return ent(one) - s * ent(qp) - (1 - s) * ent(qm), etas, children


def plain_value(fp: FactoredProblem, x: int, p: list[float], h: int) -> tuple[float, int, int]:
    """(V*_h, belief nodes below the root, action nodes): eq. (3) recursed in plain
    Python floats on the marginals, written independently of fast/."""
    if h == 0:
        return 0.0, 0, 0
    best, beliefs, actions = -math.inf, 0, 0
    for a in fp.action_set(x):
        q, etas, children = sense(fp, p, a)
        actions += 1
        for eta, child in zip(etas, children, strict=True):
            v, nb, na = plain_value(fp, a, child, h - 1)
            q += fp.gamma * eta * v
            beliefs, actions = beliefs + 1 + nb, actions + na
        best = max(best, q)
    return best, beliefs, actions


def plain_greedy(fp: FactoredProblem, p: list[float], h: int, cells, moving: bool) -> float:
    """V^{pi_G}_h: greedy over ``cells`` (moving: over A(a_G) next), scan with the tie rule."""
    if h == 0:
        return 0.0
    best, best_r = None, -math.inf
    for a in cells:
        r = sense(fp, p, a)[0]
        if r > best_r + TIE:
            best, best_r = a, r
    _, etas, children = sense(fp, p, best)
    nxt = fp.action_set(best) if moving else cells
    pairs = zip(etas, children, strict=True)
    future = sum(e * plain_greedy(fp, c, h - 1, nxt, moving) for e, c in pairs)
    return best_r + fp.gamma * future


def plain_rtbss(fp: FactoredProblem, x: int, p: list[float], h: int, bound: str) -> tuple:
    """(L_T(b), action, action nodes, pruned nodes) of fast/search/rtbss.py's variant of
    Algorithm 3.2, with lower = V^{pi_G}, in plain Python."""
    actions = fp.action_set(x)
    value = plain_greedy(fp, p, h, actions, True)
    rewards = [sense(fp, p, a)[0] for a in actions]
    best = 0
    for j in range(len(actions)):  # the greedy incumbent, with the tie rule
        if rewards[j] > rewards[best] + TIE:
            best = j
    arg = actions[best]
    uppers = []
    for a, r in zip(actions, rewards, strict=True):  # U(b, a), U_0 = 0
        future = 0.0
        if h > 1:
            cells = tuple(range(fp.cells)) if bound == "pu" else fp.relaxed_actions(a, h - 2)
            _, etas, children = sense(fp, p, a)
            pairs = zip(etas, children, strict=True)
            future = sum(e * plain_greedy(fp, c, h - 1, cells, False) for e, c in pairs)
        uppers.append(r + fp.gamma * future)
    order = sorted(range(len(actions)), key=lambda j: -uppers[j])  # stable: ties by index
    expanded = pruned = 0
    for k, j in enumerate(order):
        if not uppers[j] > value:
            pruned += len(order) - k
            break
        a = actions[j]
        q, etas, children = sense(fp, p, a)
        expanded += 1
        for eta, child in zip(etas, children, strict=True):
            if h > 1:
                v, _, n_exp, n_cut = plain_rtbss(fp, a, child, h - 1, bound)
                q += fp.gamma * eta * v
                expanded, pruned = expanded + n_exp, pruned + n_cut
        if q > value + TIE:
            value, arg = q, a
    return value, arg, expanded, pruned


@pytest.mark.parametrize("case", ["1", "2-medium"])
@pytest.mark.parametrize("seed", [0, 1])
def test_exhaustive_equals_a_plain_recursion_on_the_grid(case: str, seed: int) -> None:
    spec = paper_instance(np.random.default_rng(seed), case)
    fp = FactoredProblem.from_monitoring(spec)
    rng = np.random.default_rng(100 + seed)
    starts = [Belief(spec.x0, fp.prior), Belief(centre_cell(), rng.uniform(0, 1, 36))]
    for belief in starts:
        for horizon in (1, 2, 3):
            v, beliefs, actions = plain_value(fp, belief.x, belief.p.tolist(), horizon)
            result = search(fp, belief, horizon)
            assert result.value == pytest.approx(v, abs=1e-9)
            assert (result.belief_nodes, result.action_nodes) == (1 + beliefs, actions)


@pytest.mark.parametrize("case", list(CASES))
def test_paper_instances_are_exact_and_in_range(case: str) -> None:
    spec = paper_instance(np.random.default_rng(9), case)
    (lo01, hi01), (lo11, hi11), unsensed = CASES[case]
    assert spec.cells == 36 and spec.grid == (6, 6) and spec.unsensed == unsensed
    assert (spec.q_minus, spec.q_plus, spec.gamma) == (Fraction(1, 20),) * 2 + (Fraction(19, 20),)
    for p01, p11 in spec.sensed:
        assert isinstance(p01, Fraction) and lo01 <= p01 <= hi01 and lo11 <= p11 <= hi11
    assert all(isinstance(p, Fraction) and 0 <= p <= 1 for p in spec.prior)
    again = paper_instance(np.random.default_rng(9), case)
    assert again == spec
    fp = FactoredProblem.from_monitoring(spec)
    assert fp.stationary == (case == "1")
    assert fp.prior.tolist() == [float(p) for p in spec.prior]


def test_bad_case_is_refused() -> None:
    with pytest.raises(ValueError, match="case"):
        paper_instance(np.random.default_rng(0), "3")


def _grid_moves(width: int, height: int) -> dict[int, list[int]]:
    """A(x) = {x} + N(x) of the 4-connected grid, cells row-major (built here, not read)."""
    moves = {}
    for x in range(width * height):
        r, c = divmod(x, width)
        near = [(r, c), (r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)]
        moves[x] = sorted(i * width + j for i, j in near if 0 <= i < height and 0 <= j < width)
    return moves


def _tree_counts(
    moves: dict, p: list[float], x: int, h: int, chains: list, q: float
) -> tuple[int, int]:
    """(belief nodes below the root, action nodes) of the full tree, by walking it."""
    if h == 0:
        return 0, 0
    beliefs = actions = 0
    for a in moves[x]:
        actions += 1
        p01, p11 = chains[a]
        s = (1 - p[a]) * p01 + p[a] * p11
        for z in (0, 1):
            like1, like0 = (1 - q, q) if z else (q, 1 - q)
            eta = s * like1 + (1 - s) * like0
            if eta > 0:
                child = list(p)
                child[a] = s * like1 / eta
                b, n = _tree_counts(moves, child, a, h - 1, chains, q)
                beliefs, actions = beliefs + 1 + b, actions + n
    return beliefs, actions


def test_table_one_counts_equal_an_independent_tree_walk() -> None:
    """Table I's counts (fast/search/exhaustive.py docstring) for every start cell at
    T <= 4, against a walk of the full tree written here; the paper's own numbers are a
    reported figure only (reports/case1.md, `mabsense bench --fast table1`)."""
    spec = paper_instance(np.random.default_rng(0), "1")
    fp = FactoredProblem.from_monitoring(spec)
    moves = _grid_moves(6, 6)
    chains = [(float(p01), float(p11)) for p01, p11 in spec.sensed]
    for horizon in (1, 2, 3, 4):
        for x in range(36):
            d = plan(Exhaustive(), fp, Belief(x, fp.prior), horizon)
            beliefs, actions = _tree_counts(moves, fp.prior.tolist(), x, horizon, chains, 0.05)
            assert (d.belief_nodes, d.action_nodes) == (1 + beliefs, actions), (horizon, x)


@pytest.mark.parametrize("case", ["1", "2-fast"])
def test_greedy_values_equal_plain_ones_on_the_grid(case: str) -> None:
    """Large candidate sets (up to 36 cells) take the fast path of the relaxed choice."""
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(7), case))
    rng = np.random.default_rng(8)
    for x in (0, 14, 21):
        b = Belief(x, rng.uniform(0, 1, 36))
        p = b.p.tolist()
        for h in (1, 2, 3, 4):
            assert greedy_value(fp, b, h) == pytest.approx(
                plain_greedy(fp, p, h, fp.action_set(x), True), abs=1e-12
            )
            assert relaxed_greedy_value(fp, b, h) == pytest.approx(
                plain_greedy(fp, p, h, tuple(range(36)), False), abs=1e-12
            )
            for k in (0, 2, 4):
                assert relaxed_greedy_value(fp, b, h, k) == pytest.approx(
                    plain_greedy(fp, p, h, fp.relaxed_actions(x, k), False), abs=1e-12
                )


@pytest.mark.parametrize("bound", ["pu", "pk"])
@pytest.mark.parametrize("case", ["1", "2-medium"])
def test_rtbss_equals_a_plain_rtbss_on_the_grid(case: str, bound: str) -> None:
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(5), case))
    rng = np.random.default_rng(6)
    for x in (0, 21, 35):
        b = Belief(x, rng.uniform(0, 1, 36))
        for horizon in (1, 2, 3):
            value, action, expanded, pruned = plain_rtbss(fp, x, b.p.tolist(), horizon, bound)
            d = plan(RTBSS(bound), fp, b, horizon)
            assert d.value == pytest.approx(value, abs=1e-12)
            assert (d.action, d.action_nodes, d.stats["pruned_nodes"]) == (
                action,
                expanded,
                pruned,
            )


def test_exact_ties_take_the_scan_on_the_grid() -> None:
    """Identical cells tie exactly: the relaxed choice falls back to the index scan."""
    spec = paper_instance(np.random.default_rng(0), "2-slow")
    uniform = FactoredProblem.from_monitoring(spec)
    fp = FactoredProblem(
        prior=[0.3] * 36,
        sensed=[[0.1, 0.9]] * 36,
        rest=[[0.1, 0.9]] * 36,
        q_minus=0.05,
        q_plus=0.05,
        gamma=0.95,
        actions=uniform.actions,
        x0=14,
    )
    b = fp.initial_belief()
    for h in (1, 2, 3):
        assert relaxed_greedy_value(fp, b, h) == pytest.approx(
            plain_greedy(fp, b.p.tolist(), h, tuple(range(36)), False), abs=1e-12
        )
    for h in (1, 2):
        value, action, expanded, pruned = plain_rtbss(fp, 14, b.p.tolist(), h, "pu")
        d = plan(RTBSS("pu"), fp, b, h)
        assert (d.action, d.action_nodes, d.stats["pruned_nodes"]) == (action, expanded, pruned)
        assert d.value == pytest.approx(value, abs=1e-12)


def test_rtbss_pk_below_the_root_on_the_grid() -> None:
    """At T = 4 the h = 3 nodes (fast/search/bounds.py: _two_step_relaxed, _greedy_three)
    sit below the root, with cells touched on the search path."""
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(5), "1"))
    rng = np.random.default_rng(16)
    for x in (0, 21):
        b = Belief(x, rng.uniform(0, 1, 36))
        value, action, expanded, pruned = plain_rtbss(fp, x, b.p.tolist(), 4, "pk")
        d = plan(RTBSS("pk"), fp, b, 4)
        assert d.value == pytest.approx(value, abs=1e-12)
        assert (d.action, d.action_nodes, d.stats["pruned_nodes"]) == (action, expanded, pruned)


@njit
def _tree_bounds(b, x: int, d: int, row: np.ndarray, upper: np.ndarray) -> float:
    """upper[j] = U(b, a_j) of BOUND_PK from evaluate_trees alone (no shortcut), the
    sums in node_bounds' order; returns L(b) = the greedy tree's value."""
    h, n = b.horizon - d, b.n_actions[x]
    b.tasks[0] = (MODE_GREEDY, -1, x, 0, d, h)
    k = 1
    for j in range(n):
        a, s = b.actions[x, j], row[0, j]
        pz = likelihoods(b, s)
        for z in range(2):
            if pz[z] > 0.0:
                b.tasks[k] = (MODE_RELAXED, a, a, h - 1, d + 1, h - 1)
                b.task_value[k] = posterior(b, s, z, pz[z])
                k += 1
    evaluate_trees(b, k)
    k = 1
    for j in range(n):
        pz, future = likelihoods(b, row[0, j]), 0.0
        for z in range(2):
            if pz[z] > 0.0:
                future += pz[z] * b.task_out[k]
                k += 1
        upper[j] = row[1, j] + b.gamma * future
    return b.task_out[0]


@njit
def _row_at(b, x: int, d: int, row: np.ndarray) -> int:
    """s and R of A(x) at depth d into row[0], row[1] (as fast/search/rtbss.py does); |A(x)|."""
    for j in range(b.n_actions[x]):
        a = b.actions[x, j]
        s, r, found = memo_lookup(b, a, d)
        if not found:
            s, r = fill_memo(b, a, d)
        row[0, j], row[1, j] = s, r
    return b.n_actions[x]


@njit
def _touch_seen(b, a: int) -> None:
    """Sense cell a at the root and see z = 1: the child at depth 1 (fast/search/rtbss.py)."""
    s = memo_lookup(b, a, 0)[0]
    touch(b, a, posterior(b, s, 1, likelihoods(b, s)[1]), 1)


@pytest.mark.parametrize("tied", [False, True])
def test_three_step_relaxed_equals_the_tree_on_the_grid(tied: bool) -> None:
    """node_bounds' stationary shortcuts for BOUND_PK (fast/search/bounds.py: _step_rewards,
    _two_step_relaxed, _three_step_relaxed, _deep_relaxed, _greedy_three, with the
    memo of _fresh_reward cold and warm) give evaluate_trees' U and L bit for bit,
    at the root and one step below it (a cell touched on the search path), h = 2..6;
    ``tied``: marginals from three values, so cells tie exactly."""
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(5), "1"))
    rng = np.random.default_rng(17)
    for x in (0, 21, 35):
        p = rng.choice([0.2, 0.5, 0.7], 36) if tied else rng.uniform(0, 1, 36)
        belief = Belief(x, p)
        for horizon in (2, 3, 4, 5, 6):
            for below in (False, True) if horizon > 2 else (False,):  # h >= 2
                b = _root(fp, belief, horizon)
                sb = search_bounds(fp, belief, horizon, BOUND_PK, True)
                here, d = x, 0
                if below:
                    here, d = int(fp.action_set(x)[-1]), 1
                    _touch_seen(b, here)
                row = np.zeros((5, 9))
                upper = np.zeros(9)
                n = _row_at(b, here, d, row)
                for _ in range(2):  # the second time with _fresh_reward's memo filled
                    lower = node_bounds(sb, b, here, d, row)
                    tree_lower = _tree_bounds(b, here, d, row, upper)
                    assert [float(u).hex() for u in row[2, :n]] == [
                        float(u).hex() for u in upper[:n]
                    ]
                    assert float(lower).hex() == float(tree_lower).hex()
