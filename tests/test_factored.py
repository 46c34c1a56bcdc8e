"""The exact factored mode (reference/factored/, issue 11 item 1): by hand, against the joint
reference on the named cases, size estimates, skips and ``mabsense exact`` on a 6x6 file.

The hypothesis equivalence tests are in proofs_check/test_factored_equivalence.py.
"""

import json
from fractions import Fraction as F
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import InfoNumber, fresh_basis, ln
from mabsense.reference.factored import (
    FactoredModel,
    FactoredSolver,
    NotFactored,
    bounds,
    joint_factors,
    lagrangian_minimum,
    solve,
)
from mabsense.reference.factored.limits import relaxed_tree_size, tree_sizes
from mabsense.reference.problem_file import load
from mabsense.reference.relaxations import bounds as joint_bounds
from mabsense.reference.value_iteration import solve as joint_solve
from tests.cases import CASES, case_ids

PROBLEMS = Path(__file__).parent / "problems"
GRID6 = str(PROBLEMS / "grid6x6_case1.json")
SEVEN_DIGITS = str(PROBLEMS / "two_cells_7digit.json")


def one_cell(prior: F = F(1, 2), sensed: tuple = (F(0), F(1)), q: F = F(1, 4)) -> Monitoring:
    return Monitoring.from_graph(
        grid_graph(1, 1), x0=0, prior=[prior], sensed=[sensed], q_minus=q, q_plus=q, gamma=F(1, 2)
    )


def test_one_cell_one_step_by_hand() -> None:
    """p = 1/2, static target, q = 1/4: eta = (1/2, 1/2), so R = ln 2 - H(1/4)
    = ln 2 - (2 ln 2 - 3/4 ln 3) = 3/4 ln 3 - ln 2."""
    s = solve(one_cell(), None, 1)
    expected = ln(3) * F(3, 4) - ln(2)
    assert s.value == expected
    assert s.q_values == {0: expected}
    assert s.optimal_actions == (0,)
    assert s.greedy_value == expected


def test_one_cell_two_steps_by_hand() -> None:
    """After z = 0 the posterior is 1/4 (z = 1: 3/4); eta' = 3/8, 5/8 by symmetry both ways,
    so V_2 = R + gamma (H(3/8) - H(1/4)) with gamma = 1/2."""
    h = lambda p: -(ln(p) * p) - ln(1 - p) * (1 - p)  # noqa: E731
    first = ln(3) * F(3, 4) - ln(2)
    assert solve(one_cell(), None, 2).value == first + (h(F(3, 8)) - h(F(1, 4))) / 2


@pytest.mark.parametrize("name", case_ids())
def test_cases_match_the_joint_reference(name: str) -> None:
    """All six values, every root Q-value, the optimal set and the greedy action, exactly."""
    spec = CASES[name]
    for horizon in (1, 2) if spec.cells > 4 else (1, 2, 3):
        joint = joint_bounds(spec.to_momdp(), horizon=horizon)
        fact = bounds(spec, None, horizon)
        assert fact.values() == joint.values()
        assert fact.q_values == joint.q_values
        assert fact.optimal_actions == joint.optimal_actions
        assert fact.greedy_action == joint.greedy_action
        assert fact.inequalities() == joint.inequalities()
        assert all(type(v) is InfoNumber for v in fact.values().values())


def test_seven_digit_decimals_match_the_joint_reference() -> None:
    from mabsense.fast.experiments.bench.factored import seven_digits

    spec = load(SEVEN_DIGITS)
    assert seven_digits() == spec  # the benchmark's copy of the file
    joint = joint_bounds(spec.to_momdp(), horizon=2)
    assert bounds(spec, None, 2).values() == joint.values()


def test_solve_at_another_belief() -> None:
    """A belief reached after two steps of the joint model, given by its factors."""
    from mabsense.reference.belief import initial_belief, successors

    spec = CASES["2x2-case2"]
    problem = spec.to_momdp()
    belief = successors(problem, successors(problem, initial_belief(problem), 1)[1][2], 3)[0][2]
    model = FactoredModel.from_monitoring(spec)
    factors = joint_factors(problem, belief)
    ones = [p[1] for p in factors.marginals]
    assert model.belief(belief.x, ones) == factors
    fact = solve(model, factors, 2)
    joint = joint_solve(problem, belief, 2)
    assert (fact.value, fact.q_values, fact.optimal_actions) == (
        joint.value,
        joint.q_values,
        joint.optimal_actions,
    )
    assert fact.greedy_value == joint.greedy_value


def test_from_momdp_refuses_a_correlated_prior() -> None:
    from dataclasses import replace

    problem = CASES["2x1-case1"].to_momdp()
    correlated = replace(problem, prior=(F(1, 2), F(0), F(0), F(1, 2)))
    with pytest.raises(NotFactored, match="product of its block marginals"):
        FactoredModel.from_momdp(correlated)


def test_from_momdp_without_declared_blocks() -> None:
    """A MOMDP without ``related`` uses fast/'s layout (action i senses Y_i)."""
    from dataclasses import replace

    problem = replace(CASES["triangle-case2"].to_momdp(), related=None)
    assert bounds(problem, None, 2).values() == joint_bounds(problem, horizon=2).values()


@pytest.mark.parametrize(
    ("marginals", "message"),
    [
        ([F(1, 2)], "expected 2 marginals"),
        ([0.5, F(1, 2)], "expected 2 probabilities"),
        ([(F(1, 2), F(1, 3)), F(1, 2)], "not a distribution"),
        ([(0.5, 0.5), F(1, 2)], "must be exact"),
    ],
)
def test_belief_is_validated(marginals: list, message: str) -> None:
    model = FactoredModel.from_monitoring(CASES["2x1-case1"])
    with pytest.raises(ValueError, match=message):
        model.belief(0, marginals)
    with pytest.raises(ValueError, match="not an internal state"):
        model.belief(7)


@pytest.mark.parametrize("name", ["2x2-case1", "2x2-case2", "3x1-case1-middle"])
def test_size_estimates_bound_the_solver(name: str) -> None:
    """The closed forms of factored/limits.py bound the memoised trees; in Case 1 the
    relaxed count C(n + d - 1, d) |Z|^d is attained by generic numbers."""
    spec = CASES[name]
    model = FactoredModel.from_monitoring(spec)
    horizon = 3
    sizes = tree_sizes(model, model.x0, horizon, horizon - 1)
    relaxed = model.relaxation(model.relaxed_actions())
    solver = FactoredSolver(relaxed)
    solver.value(None, horizon)
    # The solver expands the beliefs at depth < T; the estimate counts depth <= T.
    expanded = relaxed_tree_size(spec.cells, 2, horizon - 1, relaxed.stationary)
    assert solver.belief_nodes <= expanded <= sizes["V_u_star"]
    if relaxed.stationary:
        assert solver.belief_nodes == expanded
    original = FactoredSolver(model)
    original.value(None, horizon)
    assert original.belief_nodes <= sizes["V_star"]


def test_skipped_values_are_none_with_a_reason() -> None:
    spec = CASES["3x2-case1"]
    result = bounds(spec, None, 3, max_nodes=100)
    assert result.V_u_star is None and result.V_k_star is None
    assert "above the limit of 100" in result.skipped["V_u_star"]
    assert result.inequalities()["V_k_star <= V_u_star"] is None
    assert result.inequalities()["V_greedy <= V_star"] is True
    assert result.V_star == joint_bounds(spec.to_momdp(), horizon=3).V_star


def test_values_of_separate_solves_are_equal_across_bases() -> None:
    spec = CASES["2x2-case1"]
    first, second = solve(spec, None, 2), solve(spec, None, 2)
    with fresh_basis():
        third = solve(spec, None, 2)
    assert first.value == second.value == third.value
    assert len({hash(first.value), hash(second.value), hash(third.value)}) == 1


@pytest.mark.parametrize("variant", ["plain", "k"])
@pytest.mark.parametrize("name", ["3x1-case1-middle", "2x2-case2", "3x1-own-chains"])
def test_lagrangian_at_factored_beliefs_is_whittles(name: str, variant: str) -> None:
    """The bound of reference/whittle.py, at b_0 and at a reached belief given by its factors."""
    from mabsense.reference import whittle
    from mabsense.reference.belief import initial_belief, successors

    spec = CASES[name]
    ours = lagrangian_minimum(spec, None, 2, variant)
    theirs = whittle.lagrangian_minimum(spec, None, 2, variant)
    assert (ours.value, ours.lam) == (theirs.value, theirs.lam)
    problem = spec.to_momdp()
    child = successors(problem, initial_belief(problem), problem.actions[spec.x0][-1])[0][2]
    model = FactoredModel.from_monitoring(spec)
    ours = lagrangian_minimum(model, joint_factors(problem, child), 2, variant)
    theirs = whittle.lagrangian_minimum(problem, child, 2, variant)
    assert (ours.value, ours.lam) == (theirs.value, theirs.lam)


# -- mabsense exact in factored mode --------------------------------------------------------

KEYS = ["V_star", "V_greedy", "V_k_star", "V_u_star", "V_k_greedy", "V_u_greedy"]


def test_cli_runs_a_6x6_file(capsys: pytest.CaptureFixture) -> None:
    assert main(["exact", GRID6, "-T", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    expected = bounds(load(GRID6), None, 2)
    assert out["mode"] == "factored"
    assert out["skipped"] == {}
    for key in KEYS:
        assert InfoNumber.parse(out[key]["exact"]) == getattr(expected, key)
    assert out["optimal_actions"] == list(expected.optimal_actions)
    assert out["greedy_action"] == expected.greedy_action
    assert {a: InfoNumber.parse(q["exact"]) for a, q in out["q_values"].items()} == {
        str(a): q for a, q in expected.q_values.items()
    }
    # Cell 21 and its four neighbours are inner cells with 5 actions: 1 + 5 * 2 * (1 + 5 * 2).
    assert out["estimated_nodes"]["V_star"] == 111


def test_cli_skips_what_does_not_fit(capsys: pytest.CaptureFixture) -> None:
    assert main(["exact", GRID6, "-T", "3", "--json", "--max-nodes", "50000"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["V_u_star"] == {"exact": None, "float": None}
    assert out["V_k_star"]["exact"] is not None
    assert set(out["skipped"]) == {"V_u_star"}
    assert out["inequalities"]["V_k_star <= V_u_star"] is None
    assert "V_u_star not computed" in captured.err and "raise --max-nodes" in captured.err
    assert main(["exact", GRID6, "-T", "3", "--max-nodes", "50000"]) == 0
    text = capsys.readouterr().out
    assert "not computed" in text and "factored mode" in text


def test_cli_refuses_when_v_star_does_not_fit(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as info:
        raise SystemExit(main(["exact", GRID6, "-T", "6", "--max-nodes", "1000"]))
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "too large for the exact reference" in err and "factored mode" in err


def test_cli_joint_mode_keeps_its_limit(capsys: pytest.CaptureFixture) -> None:
    assert main(["exact", GRID6, "-T", "1", "--joint"]) == 2
    assert "exact reference handles at most" in capsys.readouterr().err


def test_cli_joint_and_factored_print_the_same_values(capsys: pytest.CaptureFixture) -> None:
    example = str(PROBLEMS / "two_cells_case1.json")
    outs = []
    for extra in ([], ["--joint"]):
        assert main(["exact", example, "-T", "3", "--json", *extra]) == 0
        outs.append(json.loads(capsys.readouterr().out))
    for key in KEYS:
        assert InfoNumber.parse(outs[0][key]["exact"]) == InfoNumber.parse(outs[1][key]["exact"])
        assert outs[0][key]["float"] == outs[1][key]["float"]
    assert outs[0]["inequalities"] == outs[1]["inequalities"]
    assert outs[1]["mode"] == "joint"


def test_exact_ties_are_kept() -> None:
    """Identical cells with a uniform prior on a 3x3 grid: from the centre, every action is
    optimal at T = 2 (an exact five-way tie), as in the joint reference."""
    spec = Monitoring.from_graph(
        grid_graph(3, 3), x0=4, prior=[F(1, 2)] * 9, sensed=[(F(1, 10), F(9, 10))] * 9
    )
    fact = solve(spec, None, 2)
    assert fact.optimal_actions == (1, 3, 4, 5, 7)
    assert len(set(fact.q_values.values())) == 1
    joint = joint_solve(spec.to_momdp(), None, 2)
    assert (fact.value, fact.optimal_actions) == (joint.value, joint.optimal_actions)
