"""Certification on n-state cells with a |Z|-ary sensor (reference/certify/cells.py).

Notes V1-V3 of module ``cells`` are checked step by step against exact Fractions and the
exact reward of reference/whittle.py's arms; the search (V4) against the exact factored
mode (V*, every Q*, the optimal set) and against arb (``balls.CellsBallSearch``).
"""

from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.cli import main
from mabsense.reference.certify.balls import CellsBallSearch
from mabsense.reference.certify.cells import exhaustive_root, predict, sense
from mabsense.reference.certify.certificate import MAX_WIDTH, certify
from mabsense.reference.certify.exact_mode import exact_root
from mabsense.reference.certify.model import cells_model, sense_powers
from mabsense.reference.certify.rounding import arb_bounds, fraction_bounds
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import compare
from mabsense.reference.model import ProblemError
from mabsense.reference.problem_file import dump, load
from mabsense.reference.theory.random_problems import HypothesisSource, distribution
from mabsense.reference.whittle import arms_from_monitoring
from mabsense.testing.strategies import cell_instances, cell_problems
from tests.cases import CASES


def inside(value: object, lo: float, hi: float) -> bool:
    """lo <= value <= hi, certified (value a Fraction or an information number)."""
    return compare(value, F(lo)) >= 0 and compare(value, F(hi)) <= 0


def three_by_two() -> Monitoring:
    """3 x 2 grid, three-state cells, a three-level sensor, cells not all alike."""
    tenth = F(1, 10)
    return Monitoring.general(
        grid_graph(3, 2),
        x0=1,
        prior=[[F(1, 2), F(1, 4), F(1, 4)], [F(1, 3)] * 3] * 3,
        sensed=[[F(4, 5), tenth, tenth], [0, F(9, 10), tenth], [tenth, 0, F(9, 10)]],
        likelihood=[[F(4, 5), F(3, 20), F(1, 20)], [tenth, F(4, 5), tenth], [0, F(1, 5), F(4, 5)]],
        unsensed="same",
        gamma=F(9, 10),
        grid=(3, 2),
    )


@st.composite
def sensings(draw) -> tuple[Monitoring, int, tuple[F, ...], int]:
    """(one-cell problem, horizon, an exact marginal of the cell, its age <= horizon)."""
    spec = draw(cell_problems(cells=(1, 1), unsensed="chains"))
    n = spec.states[0]
    p = distribution(HypothesisSource(draw), n)
    horizon = draw(st.integers(1, 3))
    return spec, horizon, p, draw(st.integers(0, horizon))


@settings(max_examples=60, deadline=None)
@given(sensings())
def test_one_sensing_encloses_the_exact_numbers(case) -> None:
    """V1-V3: s, eta, every posterior and R enclose their exact values."""
    spec, horizon, p, age = case
    km = cells_model(spec, horizon)
    cell = spec.cell(0)
    n, nz = cell.size, cell.observations
    chain = sense_powers(cell.rest, cell.sensed, horizon)[age]
    s_exact = [sum((p[y] * chain[y][j] for y in range(n)), F(0)) for j in range(n)]
    enclosed = np.zeros((km.prior.shape[1], 2))
    enclosed[:n] = [fraction_bounds(v) for v in p]
    s = np.zeros_like(enclosed)
    predict(km, 0, enclosed, age, s)
    assert all(inside(s_exact[j], *s[j]) for j in range(n))
    eta, post = np.zeros((nz, 2)), np.zeros((nz, km.prior.shape[1], 2))
    r_lo, r_hi = sense(km, 0, s, eta, post, np.zeros_like(s))
    for z in range(nz):
        joint = [s_exact[j] * cell.likelihood[j][z] for j in range(n)]
        e = sum(joint, F(0))
        assert inside(e, *eta[z])
        if e:
            assert all(inside(joint[j] / e, *post[z, j]) for j in range(n))
        else:
            assert eta[z, 1] == 0.0  # an impossible reading stays exactly impossible
    (arm,) = arms_from_monitoring(spec)
    rested = tuple(p)
    for _ in range(age):
        rested = arm.rested(rested)
    assert inside(arm.reward(rested), r_lo, r_hi)


@settings(max_examples=15, deadline=None)
@given(cell_instances(horizons=(1, 3), max_nodes=200))
def test_enclosures_contain_the_exact_values(instance) -> None:
    spec, horizon = instance
    cert = certify(spec, horizon)
    exact = exact_root(spec, horizon)
    assert cert.v_star.contains(exact.value)
    for a, q in exact.q_values.items():
        assert cert.q_values[a].contains(q), (a, horizon)
    assert cert.optimal_actions == exact.optimal_actions
    assert cert.complete and cert.width <= MAX_WIDTH


def test_float_kernel_agrees_with_arb() -> None:
    """The float enclosures meet arb's 128-bit balls (both hold the exact value)."""
    spec = three_by_two()
    for horizon in (1, 2, 3):
        cert = certify(spec, horizon)
        balls = CellsBallSearch(spec, horizon, 128)
        exact = exact_root(spec, horizon)
        for a, enclosure in cert.q_values.items():
            ball = balls.q_value(a)
            lo, hi = arb_bounds(ball)
            assert lo <= enclosure.hi and enclosure.lo <= hi
            assert inside(exact.q_values[a], lo, hi)
            assert float(ball.rad()) < 1e-30
        assert cert.complete and cert.optimal_actions == exact.optimal_actions


@pytest.mark.parametrize("name", ["2x1-case1", "2x2-case2", "3x1-own-chains"])
def test_binary_problems_give_the_same_enclosures_both_ways(name: str) -> None:
    """On binary cells the kernels of module ``cells`` (a distribution per cell) and of
    ``kernels`` (one number per cell) both enclose the exact Q*, and overlap."""
    spec = CASES[name]
    for horizon in (1, 2, 3):
        exact = exact_root(spec, horizon)
        binary = certify(spec, horizon)
        km = cells_model(spec, horizon)
        v, q, _ = exhaustive_root(km, km.prior, spec.x0)
        assert inside(exact.value, *v)
        for j, a in enumerate(spec.actions(spec.x0)):
            assert inside(exact.q_values[a], *q[j])
            assert q[j][0] <= binary.q_values[a].hi and binary.q_values[a].lo <= q[j][1]


def test_a_symmetric_tie_goes_to_the_exact_mode() -> None:
    """Identical cells with a uniform prior on a 2 x 2 grid: from cell 0 the two
    neighbours tie exactly; arb cannot separate them, the exact factored mode decides."""
    third = F(1, 3)
    spec = Monitoring.general(
        grid_graph(2, 2),
        x0=0,
        prior=[third] * 3,
        sensed=[[F(1, 2), F(1, 4), F(1, 4)], [0, 1, 0], [0, 0, 1]],
        likelihood=[[F(3, 5), F(1, 5), F(1, 5)], [F(1, 5), F(3, 5), F(1, 5)], [0, 0, 1]],
        grid=(2, 2),
    )
    cert = certify(spec, 2)
    assert cert.complete and cert.method.startswith("arb-")
    assert set(cert.optimal_actions) >= {1, 2} and cert.ties_resolved_exactly
    assert cert.optimal_actions == exact_root(spec, 2).optimal_actions


def test_the_6x6_three_state_grid_at_three_decisions() -> None:
    """tests/problems/grid6x6_cells3.json (n = 3, |Z| = 3): the size at which issue 18 asks
    the fast planners to agree with the exact factored mode and certify at T = 3."""
    spec = load(Path(__file__).parent / "problems" / "grid6x6_cells3.json")
    assert spec.cells == 36 and spec.states == (3,) * 36 and spec.observations == 3
    cert = certify(spec, 3)
    exact = exact_root(spec, 3)
    assert cert.complete and cert.optimal_actions == exact.optimal_actions
    assert cert.v_star.contains(exact.value) and cert.width <= MAX_WIDTH
    assert all(cert.q_values[a].contains(q) for a, q in exact.q_values.items())


def test_root_bounds_are_refused_in_one_line(tmp_path, capsys: pytest.CaptureFixture) -> None:
    spec = three_by_two()
    with pytest.raises(ProblemError) as info:
        certify(spec, 2, ["pu"])
    assert info.value.field == "states"
    path = tmp_path / "cells.json"
    dump(spec, path)
    assert main(["certify", str(path), "-T", "2", "--bounds"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--bounds" in err[0] and "n = 3 in cell 0" in err[0]
