"""Certified enclosures (reference/certify): they contain the exact values, the fast
planners' floats lie inside them, ties and overlaps go to the exact mode.

The exact values come from the joint exact reference (value_iteration.py,
relaxations.py, whittle.py), on every case small enough for it.
"""

import json
from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest

from mabsense.cli import main
from mabsense.reference.certify.balls import BallSearch
from mabsense.reference.certify.bounds import root_bound
from mabsense.reference.certify.certificate import MAX_WIDTH, Certificate, certify
from mabsense.reference.certify.exact_mode import (
    BOUND_NAMES,
    ExactModeUnavailable,
    exact_root,
    exact_root_bound,
)
from mabsense.reference.certify.kernels import greedy_minus_optimal, relaxed_greedy_root
from mabsense.reference.certify.model import interval_model
from mabsense.reference.certify.rounding import arb_bounds
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import compare
from mabsense.reference.problem_file import dump
from mabsense.reference.relaxations import bounds
from tests.cases import CASES, case_ids

HORIZONS = (1, 2, 3)


def _unavailable(*_: object) -> None:
    raise ExactModeUnavailable("switched off by the test")


def _symmetric() -> Monitoring:
    """2 x 2, identical cells: from cell 0, cells 1 and 2 are mirror images (exact tie)."""
    return Monitoring.from_graph(
        grid_graph(2, 2),
        x0=0,
        prior=[F(1, 2)] * 4,
        sensed=[(F(1, 10), F(9, 10))] * 4,
        unsensed="same",
        grid=(2, 2),
    )


@pytest.mark.parametrize("name", case_ids())
def test_enclosures_contain_the_exact_values(name: str) -> None:
    spec = CASES[name]
    for horizon in HORIZONS:
        cert = certify(spec, horizon)
        exact = exact_root(spec, horizon)
        assert cert.v_star.contains(exact.value)
        for a, q in exact.q_values.items():
            assert cert.q_values[a].contains(q), (a, horizon)
        assert cert.optimal_actions == exact.optimal_actions
        assert cert.complete and cert.width <= MAX_WIDTH


@pytest.mark.parametrize("name", ["2x1-case1", "2x2-case2", "triangle-case2", "3x1-own-chains"])
def test_bound_enclosures_contain_the_exact_bounds(name: str) -> None:
    """Each RTBSS root bound's enclosure holds the exact bound, and every verdict is true."""
    spec = CASES[name]
    for horizon in HORIZONS:
        cert = certify(spec, horizon, BOUND_NAMES, exact=_unavailable, exact_bound=_unavailable)
        v_star = exact_root(spec, horizon).value
        for bound, found in cert.bounds.items():
            exact = exact_root_bound(spec, horizon, bound)
            assert found.value.contains(exact), (bound, horizon)
            sign = compare(exact, v_star)
            assert {
                "below": sign < 0,
                "above": sign > 0,
                "equal": sign == 0,
                "valid": sign >= 0,
                "undecided": True,
            }[found.verdict], (bound, horizon, found.verdict)


@pytest.mark.parametrize("name", ["2x2-case1", "2x2-case2", "triangle-case2", "3x2-case1"])
def test_greedy_values_and_their_difference_to_v_star(name: str) -> None:
    """V_u^piG, V_k^piG (k = T - 1) and V^piG - V* enclosed, against relaxations.bounds."""
    spec = CASES[name]
    for horizon in HORIZONS:
        exact = bounds(spec.to_momdp(), horizon=horizon)
        km = interval_model(spec, horizon).kernel
        for radius, value in ((-1, exact.V_u_greedy), (horizon, exact.V_k_greedy)):
            enclosure, _ = relaxed_greedy_root(km, km.prior, spec.x0, radius, horizon)
            diff, _ = greedy_minus_optimal(km, km.prior, spec.x0, radius, horizon)
            assert compare(value, F(enclosure[0])) >= 0 >= compare(value, F(enclosure[1]))
            gap = value - exact.V_star
            assert compare(gap, F(diff[0])) >= 0 >= compare(gap, F(diff[1]))


def test_float_kernel_agrees_with_arb() -> None:
    """The float enclosures meet arb's 128-bit balls (both hold the exact value)."""
    spec = CASES["2x2-case2"]
    for horizon in HORIZONS:
        cert = certify(spec, horizon)
        balls = BallSearch(spec, horizon, 128)
        for a, enclosure in cert.q_values.items():
            ball = balls.q_value(a)
            lo, hi = arb_bounds(ball)
            assert lo <= enclosure.hi and enclosure.lo <= hi
            assert float(ball.rad()) < 1e-30


def test_an_exact_tie_is_decided_by_the_exact_mode() -> None:
    spec = _symmetric()
    cert = certify(spec, 2)
    assert cert.optimal_actions == exact_root(spec, 2).optimal_actions
    assert len(cert.optimal_actions) > 1 and cert.ties_resolved_exactly
    assert cert.method.startswith("arb-") and cert.complete


def test_without_an_exact_mode_a_tie_is_undecided() -> None:
    """Nothing decides: the candidates are undecided, with the reason, and the optimal set
    lists them (it holds every optimal action; issue 23 item 5: never empty)."""
    cert = certify(_symmetric(), 2, exact=_unavailable)
    assert not cert.complete and cert.optimal_actions == cert.undecided
    assert cert.undecided_reason == "switched off by the test"
    assert set(cert.undecided) >= set(exact_root(_symmetric(), 2).optimal_actions)


def test_json_round_trip() -> None:
    cert = certify(CASES["2x2-case2"], 3, BOUND_NAMES)
    data = json.loads(json.dumps(cert.to_json()))
    assert Certificate.from_json(data).to_json() == cert.to_json()


@pytest.fixture(scope="module")
def paper_problem(tmp_path_factory: pytest.TempPathFactory):
    from mabsense.reference.paper import centre_cell, paper_instance

    spec = paper_instance(np.random.default_rng(3), "2-fast").with_x0(centre_cell())
    path = tmp_path_factory.mktemp("certify") / "paper.json"
    dump(spec, path)
    return spec, path


def test_fast_values_lie_inside(paper_problem) -> None:
    """On the 6 x 6 grid: exhaustive Q-values, RTBSS root bounds and the relaxed greedy
    values of fast/ (float64) all lie inside the enclosures."""
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.bounds import relaxed_greedy_value
    from mabsense.fast.search.planners import RTBSS, Exhaustive, plan

    spec, _ = paper_problem
    problem = FactoredProblem.from_monitoring(spec)
    for horizon in (3, 4):
        cert = certify(spec, horizon)
        model = interval_model(spec, horizon)
        decision = plan(Exhaustive(), problem, None, horizon)
        assert cert.v_star.lo <= decision.value <= cert.v_star.hi
        for a, q in decision.q_values.items():
            assert cert.q_values[a].lo <= q <= cert.q_values[a].hi
        for name in BOUND_NAMES:
            enclosure = root_bound(model, name).value
            found = plan(RTBSS(bound=name), problem, None, horizon).stats["root_bound"]
            assert enclosure[0] <= found <= enclosure[1], name
        b0 = problem.initial_belief()
        for k, radius in ((None, -1), (horizon - 1, horizon)):
            enclosure, _ = relaxed_greedy_root(
                model.kernel, model.kernel.prior, spec.x0, radius, horizon
            )
            assert enclosure[0] <= relaxed_greedy_value(problem, b0, horizon, k) <= enclosure[1]


def test_widths_at_six_decisions(paper_problem) -> None:
    spec, _ = paper_problem
    cert = certify(spec, 6)
    assert cert.width <= MAX_WIDTH and cert.complete and cert.method == "interval"


def test_cli_json(paper_problem, capsys: pytest.CaptureFixture) -> None:
    _, path = paper_problem
    assert main(["certify", str(path), "--horizon", "3", "--json", "--bounds"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("V_star", "q_values", "optimal_actions", "ties_resolved_exactly", "seconds"):
        assert key in out
    assert out["V_star"]["lo"] <= out["V_star"]["hi"]
    best = out["optimal_actions"][0]
    assert out["q_values"][str(best)]["hi"] >= max(e["lo"] for e in out["q_values"].values())
    assert set(out["bounds"]) == set(BOUND_NAMES)


@pytest.mark.parametrize(
    "argv",
    [
        ["certify", "tests/problems/two_cells_case1.json"],
        ["certify", "tests/problems/two_cells_case1.json", "-T", "2", "--results", "x"],
        ["certify", "--results", "no/such/folder"],
        ["certify", "no/such/file.json", "-T", "2"],
        ["certify", "tests/problems/two_cells_case1.json", "-T", "0"],
        ["certify", "tests/problems/two_cells_case1.json", "-T", "40"],
        ["certify", "tests/problems/two_cells_case1.json", "-T", "2", "--sample", "3"],
        ["certify", "BIG", "-T", "1"],
    ],
)
def test_cli_bad_input_exits_2(
    argv: list[str], capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    if "BIG" in argv:  # more cells than the interval kernels take
        big = tmp_path / "big.json"
        grid = {"grid": [40, 30], "x0": 0, "prior": "1/2", "unsensed": "same"}
        chains = {"sensed": {"p01": "1/10", "p11": "9/10"}, "q_minus": "1/20"}
        big.write_text(
            json.dumps({"domain": "monitoring", **grid, **chains, "q_plus": "1/20", "gamma": "1"})
        )
        argv = [str(big) if a == "BIG" else a for a in argv]
    try:
        code = main(argv)
    except SystemExit as exit_:
        code = exit_.code
    assert code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip()


def test_exact_numbers_under_flint_ground_types() -> None:
    """With python-flint installed, sympy may compute with flint integers; the exact
    reference takes Python ints from it whatever the ground types (11082241 = 3329^2
    is a perfect power, whose root comes from sympy.integer_nthroot)."""
    import os
    import subprocess
    import sys

    code = (
        "import mabsense.reference.exact as e, sympy.external.gmpy as g\n"
        "from fractions import Fraction\n"
        "assert g.GROUND_TYPES == 'flint', g.GROUND_TYPES\n"
        "assert e.ln(Fraction(11082241)) == 2 * e.ln(3329)\n"
        "assert e.ln(Fraction(3**40 * 7**9, 2**31)) == 40 * e.ln(3) + 9 * e.ln(7) - 31 * e.ln(2)\n"
    )
    env = {**os.environ, "SYMPY_GROUND_TYPES": "flint"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
