"""The Lagrangian (Whittle) bound on the smallest cases, by hand, and its errors."""

from __future__ import annotations

from fractions import Fraction as F

import networkx as nx
import numpy as np
import pytest

from mabsense.reference.belief import Belief
from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import ExactValueError, InfoNumber, compare, ln
from mabsense.reference.model import MOMDP
from mabsense.reference.relaxations import bounds
from mabsense.reference.theory.random_problems import NumpySource, random_momdp
from mabsense.reference.whittle import (
    GRID_POINTS,
    Arm,
    ArmSolution,
    NotDecomposable,
    arm_solution,
    arm_value,
    arms_from_momdp,
    arms_from_monitoring,
    earliest_steps,
    lagrangian_bound,
    lagrangian_minimum,
    lambda_grid,
    lambda_max,
    relaxation,
    whittle_bound,
)
from tests.cases import CASES, case_ids

STATIONARY = (F(0), F(1))


def one_cell(
    prior: F = F(1, 2),
    sensed: tuple[F, F] = STATIONARY,
    unsensed: object = "stationary",
    noise: F = F(0),
    gamma: F = F(1),
) -> Monitoring:
    return Monitoring.from_graph(
        nx.path_graph(1),
        x0=0,
        prior=[prior],
        sensed=[sensed],
        unsensed=unsensed,
        q_minus=noise,
        q_plus=noise,
        gamma=gamma,
    )


def assert_typed_equal(value: object, expected: InfoNumber) -> None:
    assert isinstance(value, InfoNumber)
    assert value == expected


# -- hand-computed values -------------------------------------------------------


@pytest.mark.parametrize("lam", [F(-1), F(0), F(1, 2), F(1)])
def test_one_cell_one_step_is_mi_minus_lambda_or_rest(lam: F) -> None:
    """W with t = 1 is max(I - lambda, 0); a perfect sensor on P(Y=1) = 1/2 has I = ln 2."""
    (arm,) = arms_from_monitoring(one_cell())
    expected = ln(2) - lam if compare(ln(2), lam) > 0 else InfoNumber()
    assert_typed_equal(arm_value(arm, 1, lam, F(1)), expected)


def test_one_cell_noisy_sensor() -> None:
    """q_- = q_+ = 1/4 at P(Y=1) = 1/2: I = H(Z) - H(Z|Y) = ln 2 - (2 ln 2 - 3/4 ln 3)."""
    (arm,) = arms_from_monitoring(one_cell(noise=F(1, 4)))
    mi = ln(3) * F(3, 4) - ln(2)
    assert_typed_equal(arm.reward(arm.belief), mi)
    assert_typed_equal(arm_value(arm, 1, F(0), F(1)), mi)
    assert_typed_equal(arm_value(arm, 1, F(1, 10), F(1)), mi - F(1, 10))
    assert_typed_equal(arm_value(arm, 1, F(1, 5), F(1)), InfoNumber())  # I < 1/5: rest


def test_one_cell_two_steps() -> None:
    """Perfect sensor, stationary target: after one sensing nothing is left to learn.

    W_2(0) = ln 2 and the tie at the second step (0 - 0 against 0) goes to
    sensing: N = 1 + gamma.  At lambda = 1/4 the second sensing costs 1/4: N = 1.
    B(lambda) = (1 + gamma) lambda + W, flat at ln 2 = V* for lambda <= 0.
    """
    spec = one_cell(gamma=F(1, 2))
    (arm,) = arms_from_monitoring(spec)
    assert arm_solution(arm, 2, F(0), F(1, 2)) == ArmSolution(ln(2), F(3, 2))
    assert arm_solution(arm, 2, F(1, 4), F(1, 2)) == ArmSolution(ln(2) - F(1, 4), F(1))
    assert_typed_equal(lagrangian_bound(spec, None, 2, F(1, 4)), ln(2) + F(1, 8))
    assert_typed_equal(lagrangian_bound(spec, None, 2, F(-1)), ln(2))
    found = lagrangian_minimum(spec, None, 2)
    assert (found.value, found.lam, found.lower) == (ln(2), F(0), ln(2))
    value, lam = whittle_bound(spec, None, 2)
    assert_typed_equal(value, ln(2))
    assert type(lam) is F and lam == 0


def test_forced_rest_before_earliest() -> None:
    """earliest = 1: W_2 = gamma max(I - lambda, 0) (Case 1); earliest >= t: W = 0."""
    (arm,) = arms_from_monitoring(one_cell())
    assert_typed_equal(arm_value(arm, 2, F(0), F(1, 2), earliest=1), ln(2) * F(1, 2))
    assert_typed_equal(arm_value(arm, 2, F(0), F(1, 2), earliest=2), InfoNumber())


def test_rest_moves_the_belief_in_case2() -> None:
    """r = w = (1/2, 1/2) from P(Y=1) = 0: after a rest the next predictive is still uniform."""
    (arm,) = arms_from_monitoring(one_cell(prior=F(0), sensed=(F(1, 2), F(1, 2)), unsensed="same"))
    assert arm.rested(arm.belief) == (F(1, 2), F(1, 2))
    assert_typed_equal(arm_value(arm, 1, F(0), F(1)), ln(2))
    assert_typed_equal(arm_value(arm, 2, F(0), F(1, 3), earliest=1), ln(2) * F(1, 3))


def test_two_cells_one_step_closed_form() -> None:
    """t = 1: B(lambda) = lambda + sum_a max(rho_a - lambda, 0), B_k over A(x) only."""
    spec = CASES["3x1-case1-middle"].with_x0(0)
    arms = arms_from_monitoring(spec)
    rho = [arm.reward(arm.belief) for arm in arms]
    for lam in (F(-1, 3), F(0), F(1, 20), F(1, 7), F(1)):
        gain = [rho[a] - lam if compare(rho[a], lam) > 0 else InfoNumber() for a in range(3)]
        assert lagrangian_bound(spec, None, 1, lam) == sum(gain, InfoNumber()) + lam
        k = sum((gain[a] for a in spec.actions(0)), InfoNumber())
        assert lagrangian_bound(spec, None, 1, lam, "k") == k + lam


def test_negative_lambda_when_resting_pays() -> None:
    """Own r_i that mixes a nearly known target: resting then sensing beats sensing twice.

    At lambda = 0 the lone arm rests first (N = 1 < 2), so B still decreases
    left of 0; B(lambda) = max(ln 2 + lambda, I_0) with I_0 = I at P(Y=1) = 1/100,
    whose infimum I_0 = V* is reached for lambda <= I_0 - ln 2 < 0.
    """
    spec = one_cell(prior=F(1, 100), unsensed=[(F(1, 2), F(1, 2))])
    found = lagrangian_minimum(spec, None, 2)
    v_star = bounds(spec.to_momdp(), horizon=2).V_star
    assert found.grid_value == ln(2)
    assert found.lam < 0
    assert found.value == v_star == found.lower


def test_piece_reuse_matches_value_iteration() -> None:
    """Reused pieces (LagrangianRelaxation.arm_solution) equal a fresh value iteration."""
    spec = CASES["2x2-case2"]
    rel = relaxation(spec, None, 3, "k")
    rel.minimum()
    for lam in (F(-1), F(0), F(1, 50), F(1, 13), F(1, 5), F(1, 2), F(3, 4), F(2)):
        for i, arm in enumerate(rel.arms):
            if rel.earliest[i] < 3:
                direct = arm_solution(arm, 3, lam, spec.gamma, rel.earliest[i])
                assert rel.arm_solution(i, lam) == direct


# -- the grid ---------------------------------------------------------------------


def test_lambda_max_and_grid() -> None:
    assert lambda_max(2) == F(3, 4) and lambda_max(3) == F(9, 8) and lambda_max(1) == F(1, 16)
    for n in range(2, 12):
        top = lambda_max(n)
        assert compare(top, ln(n)) >= 0 > compare(top - F(1, 16), ln(n))
    grid = lambda_grid(2)
    assert len(grid) == GRID_POINTS + 1
    assert grid[0] == 0 and grid[-1] == F(3, 4) and grid[1] == F(3, 4 * GRID_POINTS)
    assert all(type(q) is F for q in grid)
    assert list(grid) == sorted(set(grid))


def test_grid_minimum_is_the_minimum_over_every_grid_point() -> None:
    """The bisection on subgradients finds the exact minimum over all 1025 grid points."""
    spec = CASES["2x1-case1"]
    rel = relaxation(spec, None, 2)
    found = rel.minimum(refine=False)
    assert found.lower is None and found.value == found.grid_value
    values = [rel.bound(lam) for lam in lambda_grid(2)]
    assert all(compare(v, found.grid_value) >= 0 for v in values)
    assert found.grid_value in values
    assert compare(rel.minimum().value, found.grid_value) <= 0


# -- arms from a monitoring instance and from a MOMDP ------------------------------


@pytest.mark.parametrize("name", case_ids())
def test_arms_of_the_joint_model_match_the_monitoring_arms(name: str) -> None:
    """Note (i): the decomposition of ``to_momdp()`` recovers the cells' own chains."""
    spec = CASES[name]
    assert arms_from_momdp(spec.to_momdp()) == arms_from_monitoring(spec)


@pytest.mark.parametrize("name", case_ids())
def test_earliest_is_distance_minus_one(name: str) -> None:
    """earliest(a) from relaxed_actions (A-hat_s) equals max(d - 1, 0) on the graph."""
    spec = CASES[name]
    joint = spec.to_momdp()
    for x in range(spec.cells):
        assert earliest_steps(spec, x, 4) == earliest_steps(joint, x, 4)


def test_monitoring_and_joint_paths_give_the_same_bound() -> None:
    spec = CASES["triangle-case2"]
    for variant in ("plain", "k"):
        for lam in (F(0), F(1, 9)):
            assert lagrangian_bound(spec, None, 2, lam, variant) == lagrangian_bound(
                spec.to_momdp(), None, 2, lam, variant
            )


def test_belief_marginals() -> None:
    spec = CASES["2x1-case1"]
    arms = arms_from_monitoring(spec, [F(1, 3), F(1)])
    assert [a.belief for a in arms] == [(F(2, 3), F(1, 3)), (F(0), F(1))]


def _two_blocks(transition0=None, observation0=None) -> MOMDP:
    """Two binary variables, actions 0 and 1 owning Y_0 and Y_1; joint y = 2 y_0 + y_1."""
    identity = [[int(i == j) for j in range(4)] for i in range(4)]
    sees = lambda v: [[1 - b, b] for b in ((y >> (1 - v)) & 1 for y in range(4))]  # noqa: E731
    actions = (0, 1)
    transition = {0: transition0 or identity, 1: identity}
    observation = {0: observation0 or sees(0), 1: sees(1)}
    related = {0: {0}, 1: {1}}
    return MOMDP(
        states=("s",),
        actions={"s": actions},
        successor={("s", a): "s" for a in actions},
        domains=((0, 1), (0, 1)),
        transition=transition,
        observations=(0, 1),
        observation=observation,
        discount=F(1),
        x0="s",
        prior=[F(1, 4)] * 4,
        related=related,
    )


def test_two_blocks_decompose() -> None:
    arms = arms_from_momdp(_two_blocks())
    assert [a.name for a in arms] == [0, 1]
    assert all(a.belief == (F(1, 2), F(1, 2)) for a in arms)


def test_variables_in_no_block_are_allowed() -> None:
    """A third variable owned by no action, flipping under every action: 2 arms, valid bound."""
    flip = lambda y: y ^ 1  # noqa: E731
    rows = [[int(flip(y) == j) for j in range(8)] for y in range(8)]
    sees = lambda v: [[1 - b, b] for b in ((y >> (2 - v)) & 1 for y in range(8))]  # noqa: E731
    problem = MOMDP(
        states=("s",),
        actions={"s": (0, 1)},
        successor={("s", 0): "s", ("s", 1): "s"},
        domains=((0, 1),) * 3,
        transition={0: rows, 1: rows},
        observations=(0, 1),
        observation={0: sees(0), 1: sees(1)},
        discount=F(1),
        x0="s",
        prior=[F(1, 8)] * 8,
        related={0: {0}, 1: {1}},
    )
    assert len(arms_from_momdp(problem)) == 2
    value, _ = whittle_bound(problem, None, 2)
    assert compare(value, bounds(problem, horizon=2).V_star) >= 0


# -- errors ------------------------------------------------------------------------


def test_not_decomposable_coupled_kernel() -> None:
    copy = [[F(int(j == 3 * (y & 1))) for j in range(4)] for y in range(4)]  # y_0' = y_1
    with pytest.raises(NotDecomposable, match="depends on variables outside it"):
        arms_from_momdp(_two_blocks(transition0=copy))
    joint = [[F(1, 2), 0, 0, F(1, 2)]] * 4  # y' = (0, 0) or (1, 1): marginals fine, not product
    with pytest.raises(NotDecomposable, match="not the product"):
        arms_from_momdp(_two_blocks(transition0=joint))


def test_not_decomposable_observation_of_another_block() -> None:
    other = [[1 - b, b] for b in (y & 1 for y in range(4))]  # action 0 sees Y_1
    with pytest.raises(NotDecomposable, match="Property 3"):
        arms_from_momdp(_two_blocks(observation0=other))


def test_not_decomposable_rest_depends_on_the_action() -> None:
    """Three arms, a variable of one block moved by another block's action (Property 2)."""
    for seed in range(5):
        source = NumpySource(np.random.default_rng(seed))
        problem = random_momdp(source, violate=("property2",), arms=(3, 3))
        with pytest.raises(NotDecomposable, match="moves differently under actions"):
            arms_from_momdp(problem)


def test_not_decomposable_blocks() -> None:
    problem = _two_blocks()
    undeclared = MOMDP(**{**_fields(problem), "related": None})
    with pytest.raises(NotDecomposable, match="declares no blocks"):
        arms_from_momdp(undeclared)
    missing = MOMDP(**{**_fields(problem), "related": {0: {0}}})
    with pytest.raises(NotDecomposable, match="has no block"):
        arms_from_momdp(missing)


def test_not_decomposable_correlated_belief() -> None:
    problem = _two_blocks()
    with pytest.raises(NotDecomposable, match="belief"):
        arms_from_momdp(problem, Belief("s", (F(1, 2), F(0), F(0), F(1, 2))))
    spec = CASES["2x1-case1"]
    with pytest.raises(NotDecomposable, match="belief"):
        whittle_bound(spec, Belief(0, (F(1, 2), F(0), F(0), F(1, 2))), 2)


@pytest.mark.parametrize(
    ("violation", "message"),
    [("property1", "Property 1"), ("property3", "Property 3"), ("factored_prior", "belief")],
)
def test_not_decomposable_random_violations(violation: str, message: str) -> None:
    for seed in range(5):
        problem = random_momdp(NumpySource(np.random.default_rng(seed)), violate=(violation,))
        with pytest.raises(NotDecomposable, match=message):
            arms_from_momdp(problem)


def _fields(problem: MOMDP) -> dict:
    names = ("states", "actions", "successor", "domains", "transition", "observations")
    names += ("observation", "discount", "x0", "prior", "action_order", "related", "names")
    return {name: getattr(problem, name) for name in names}


def test_bad_arguments() -> None:
    spec = CASES["2x1-case1"]
    (arm, _) = arms_from_monitoring(spec)
    with pytest.raises(ValueError, match="variant"):
        whittle_bound(spec, None, 2, variant="greedy")
    for horizon in (0, 1.5, True):
        with pytest.raises(ValueError, match="horizon"):
            lagrangian_bound(spec, None, horizon, F(0))
    with pytest.raises(ExactValueError, match="lam"):
        lagrangian_bound(spec, None, 1, 0.5)
    with pytest.raises(ExactValueError, match="lam"):
        arm_value(arm, 1, True, F(1))
    with pytest.raises(ValueError, match="discount"):
        arm_value(arm, 1, F(0), F(3, 2))
    with pytest.raises(ValueError, match="earliest"):
        arm_value(arm, 1, F(0), F(1), earliest=-1)
    with pytest.raises(ValueError, match="belief_marginals"):
        arms_from_monitoring(spec, [F(1, 2)])
    with pytest.raises(ValueError, match=r"belief_marginals\[1\]"):
        arms_from_monitoring(spec, [F(1, 2), F(3, 2)])
    with pytest.raises(ExactValueError, match=r"belief_marginals\[0\]"):
        arms_from_monitoring(spec, [0.5, F(1, 2)])
    with pytest.raises(TypeError, match="MOMDP or a Monitoring"):
        whittle_bound("spec", None, 1)
    with pytest.raises(ValueError, match="n_observations"):
        lambda_grid(0)


def test_bad_arm() -> None:
    good = dict(belief=(F(1, 2), F(1, 2)), sense=((1, 0), (0, 1)), rest=((1, 0), (0, 1)))
    good["observation"] = ((1, 0), (0, 1))
    assert Arm(name=0, **good).size == 2
    with pytest.raises(ValueError, match="sense"):
        Arm(name=0, **{**good, "sense": ((F(1, 2), F(1, 3)), (0, 1))})
    with pytest.raises(ValueError, match="belief"):
        Arm(name=0, **{**good, "belief": (F(1, 2), F(1, 3))})
    with pytest.raises(ValueError, match="rest"):
        Arm(name=0, **{**good, "rest": ((1, 0),)})
    with pytest.raises(ValueError, match="observation"):
        Arm(name=0, **{**good, "observation": ((1, 0), (0, 1, 0))})
    with pytest.raises(ValueError, match="no values"):
        Arm(name=0, **{**good, "belief": ()})
