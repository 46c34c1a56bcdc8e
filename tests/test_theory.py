"""The theory checkers on hand-built one- and two-variable MOMDPs with known answers.

Each instance has binary Y1 (index 0) and, when there are two, Y2 (index 1);
action "s1" senses Y1 and "s2" senses Y2, both allowed in the single
internal state.  Every test states which condition holds or fails and checks
that the failure names the right action, variable and exact numbers.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from fractions import Fraction as F

import pytest

from mabsense.reference.belief import Belief, initial_belief, successors
from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import ZERO, ln
from mabsense.reference.information import mutual_information
from mabsense.reference.model import MOMDP
from mabsense.reference.theory.checks import (
    Check,
    arm_information,
    blocks,
    check_factored_prior,
    check_mab_requirements,
    check_mi_separation,
    check_posterior_separation,
    check_property1,
    check_property2,
    check_property3,
    infer_related,
    marginal,
    related_sets,
)

Y = tuple[int, ...]
Move = Callable[[Y], Mapping[Y, F]]
Sense = Callable[[Y], tuple[F, F]]
HALF = F(1, 2)
RELATED = {"s1": {0}, "s2": {1}}


def build(
    transition: Mapping[str, Move],
    observation: Mapping[str, Sense],
    prior: Callable[[Y], F],
    related: Mapping[str, set[int]] | None = None,
    n: int = 2,
) -> MOMDP:
    """A MOMDP on n binary variables from per-joint-value functions."""
    joint = list(itertools.product((0, 1), repeat=n))
    index = {y: i for i, y in enumerate(joint)}
    actions = tuple(transition)
    return MOMDP(
        states=(0,),
        actions={0: actions},
        successor={(0, a): 0 for a in actions},
        domains=((0, 1),) * n,
        transition={
            a: [{index[y2]: p for y2, p in f(y).items()} for y in joint]
            for a, f in transition.items()
        },
        observations=(0, 1),
        observation={a: [g(y2) for y2 in joint] for a, g in observation.items()},
        discount=F(1),
        x0=0,
        prior=[prior(y) for y in joint],
        related=related,
        names=("Y1", "Y2")[:n],
    )


def stay(y: Y) -> dict[Y, F]:
    return {y: F(1)}


def chain(i: int, p01: F, p11: F) -> Move:
    """Y_i moves by the two-state chain (p01, p11); every other variable stays."""

    def move(y: Y) -> dict[Y, F]:
        up = p11 if y[i] else p01
        return {(*y[:i], 1, *y[i + 1 :]): up, (*y[:i], 0, *y[i + 1 :]): 1 - up}

    return move


def sensor(i: int, q: F = F(1, 5)) -> Sense:
    """z' = y'_i with error probability q (eq. 12's model with q- = q+ = q)."""
    return lambda y2: (1 - q, q) if y2[i] == 0 else (q, 1 - q)


def independent(p1: F, p2: F) -> Callable[[Y], F]:
    """P(Y1 = 1) = p1 and P(Y2 = 1) = p2, independently."""
    return lambda y: (p1 if y[0] else 1 - p1) * (p2 if y[1] else 1 - p2)


def correlated(y: Y) -> F:
    """P(Y1 = Y2) = 3/4: 3/8 on (0, 0) and (1, 1), 1/8 elsewhere."""
    return F(3, 8) if y[0] == y[1] else F(1, 8)


def good(**change: object) -> MOMDP:
    """Properties 1-3 and a factored prior: s1 moves and senses Y1, s2 senses Y2."""
    fields: dict = {
        "transition": {"s1": chain(0, F(1, 4), F(2, 3)), "s2": stay},
        "observation": {"s1": sensor(0), "s2": sensor(1, F(1, 10))},
        "prior": independent(F(1, 3), F(3, 5)),
        "related": RELATED,
    }
    fields.update(change)
    return build(**fields)


def only(check: Check) -> tuple[str, object, tuple[int, ...]]:
    """(condition, action, variables) of the single failure of a check."""
    assert not check.holds
    assert len(check.failures) == 1, check.messages
    f = check.failures[0]
    return f.condition, f.action, f.variables


# -- the sets Y_a ---------------------------------------------------------------------
def test_related_sets_declared_given_and_inferred() -> None:
    p = good()
    assert related_sets(p) == {"s1": {0}, "s2": {1}}
    assert related_sets(p, {"s1": {0, 1}, "s2": set()}) == {"s1": {0, 1}, "s2": frozenset()}
    # inferred: s1 moves Y1 and senses it; s2 moves nothing and senses Y2
    assert infer_related(p) == {"s1": {0}, "s2": {1}}
    assert related_sets(good(related=None)) == infer_related(p)


def test_inference_adds_moving_and_observed_variables() -> None:
    p = good(
        transition={"s1": chain(0, F(1, 4), F(2, 3)), "s2": chain(0, F(1, 2), F(1, 2))},
        observation={"s1": lambda y2: (F(1), F(0)), "s2": sensor(1)},
    )
    # s1 moves Y1 but its observation is constant; s2 moves Y1 and senses Y2
    assert infer_related(p) == {"s1": {0}, "s2": {0, 1}}


def test_related_sets_refuses_incomplete_or_unknown() -> None:
    with pytest.raises(ValueError, match="no Y_a for the actions"):
        related_sets(good(), {"s1": {0}})
    with pytest.raises(ValueError, match=r"outside 0\.\.1"):
        related_sets(good(), {"s1": {0}, "s2": {2}})


def test_blocks_merge_overlaps_and_keep_the_rest() -> None:
    p = good()
    assert blocks(p) == ({0}, {1})
    assert blocks(p, {"s1": {0}, "s2": {0}}) == ({0}, {1})  # Y2 is in no Y_a: its own block
    assert blocks(p, {"s1": {0}, "s2": {0, 1}}) == ({0, 1},)


# -- Property 1 -----------------------------------------------------------------------
def test_property1_holds_for_disjoint_sets() -> None:
    check = check_property1(good())
    assert check.holds and check.failures == ()
    assert str(check) == "Property 1: holds"


def test_property1_empty_set_names_the_action() -> None:
    check = check_property1(good(), {"s1": {0}, "s2": set()})
    assert only(check) == ("Y_a is empty", "s2", ())
    assert "a='s2'" in check.messages[0]


def test_property1_overlap_names_both_actions_and_the_variable() -> None:
    check = check_property1(good(), {"s1": {0, 1}, "s2": {1}})
    assert only(check) == ("Y_a overlap", "s1", (1,))
    assert "b='s2' share {Y2}" in check.messages[0]


# -- Property 2 -----------------------------------------------------------------------
def test_property2_holds_for_a_sensed_chain_and_stationary_rest() -> None:
    assert check_property2(good()).holds


def both(first: Move, second: Move) -> Move:
    """``first`` and ``second`` in one step, independently (they move different variables)."""

    def move(y: Y) -> dict[Y, F]:
        out: dict[Y, F] = {}
        for y2, p in first(y).items():
            for y3, q in second(y2).items():
                out[y3] = out.get(y3, F(0)) + p * q
        return out

    return move


def test_property2_outside_variable_moves() -> None:
    # Case 2 of Section VI in miniature: under s1, Y2 also moves by its own chain.
    moving = both(chain(0, F(1, 4), F(2, 3)), chain(1, F(1, 5), F(1)))
    check = check_property2(good(transition={"s1": moving, "s2": stay}))
    assert only(check) == ("stationary outside Y_a", "s1", (1,))
    f = check.failures[0]
    # the first row y = (0, 0): Y2 stays with probability 1 - p01 = 4/5
    assert (f.value, f.expected, f.found) == ((0, 0), F(1), F(4, 5))
    assert type(f.found) is F
    assert "Y2 is outside Y_a and moves" in f.message


def test_property2_factor_depends_on_a_variable_outside_the_block() -> None:
    # under s1, Y1' copies Y2: the factor p(y1' | u_1) has u_1 = {Y2}, not in Y_a = {Y1}
    copy = lambda y: {(y[1], y[1]): F(1)}  # noqa: E731
    check = check_property2(good(transition={"s1": copy, "s2": stay}))
    assert only(check) == ("factor of Y1 depends only on Y_a", "s1", (1,))
    f = check.failures[0]
    # y = (0, 0) and (0, 1) differ only in Y2; P(Y1' = 0) is 1 and 0 there
    assert (f.value, f.other, f.expected, f.found) == ((0, 0), (0, 1), F(1), F(0))
    assert "depends on Y2, outside Y_a" in f.message


def test_property2_block_transition_not_a_product() -> None:
    # Y_a = {Y1, Y2} under s1: both become one fair coin, so p(y1', y2') != p(y1') p(y2')
    coin = lambda y: {(0, 0): HALF, (1, 1): HALF}  # noqa: E731
    related = {"s1": {0, 1}, "s2": set()}
    check = check_property2(good(transition={"s1": coin, "s2": stay}, related=related))
    assert only(check) == ("product form within Y_a", "s1", (0, 1))
    f = check.failures[0]
    assert (f.value, f.expected, f.found) == ((0, 0), F(1, 4), HALF)


# -- Property 3 -----------------------------------------------------------------------
def test_property3_holds_when_each_sensor_reads_its_own_variable() -> None:
    assert check_property3(good()).holds


def test_property3_observation_reads_a_variable_outside_y_a() -> None:
    check = check_property3(good(observation={"s1": sensor(1), "s2": sensor(1)}))
    assert only(check) == ("observation depends only on Y_a", "s1", (1,))
    f = check.failures[0]
    # y' = (0, 0) and (0, 1): P(z' = 0) is 4/5 and 1/5
    assert (f.value, f.other, f.expected, f.found) == ((0, 0), (0, 1), F(4, 5), F(1, 5))
    assert "a='s1'" in f.message and "Y2" in f.message


# -- the factored prior ---------------------------------------------------------------
def test_factored_prior_holds_for_independent_variables() -> None:
    assert check_factored_prior(good()).holds


def test_factored_prior_fails_for_a_correlated_prior() -> None:
    p = good(prior=correlated)
    check = check_factored_prior(p)
    f = check.failures[0]
    assert (f.condition, f.value, f.expected, f.found) == (
        "factored prior",
        (0, 0),
        F(1, 4),
        F(3, 8),
    )
    # a correlated prior factorises when both variables are in one block
    assert check_factored_prior(p, {"s1": {0, 1}, "s2": {0, 1}}).holds
    # and a belief other than the prior may be given
    assert check_factored_prior(p, belief=Belief(0, [F(1, 4)] * 4)).holds


# -- Corollary 1 ------------------------------------------------------------------------
def test_posterior_separation_holds_by_hand() -> None:
    p = good()
    b = initial_belief(p)
    assert check_posterior_separation(p, b, "s1").holds
    assert check_posterior_separation(p, b, "s2").holds
    # by hand: P(Y1'=1) = 2/3 * 1/4 + 1/3 * 2/3 = 7/18; after z'=1 it is
    # (7/18 * 4/5) / (7/18 * 4/5 + 11/18 * 1/5) = 28/39, and Y2 keeps 3/5
    child = dict((z, c) for z, _, c in successors(p, b, "s1"))[1]
    assert marginal(p, child.p, [0]) == {(0,): F(11, 39), (1,): F(28, 39)}
    assert marginal(p, child.p, [1]) == {(0,): F(2, 5), (1,): F(3, 5)}


def test_posterior_separation_fails_with_a_correlated_prior() -> None:
    p = good(prior=correlated)
    check = check_posterior_separation(p, initial_belief(p), "s2")
    f = check.failures[0]
    assert (f.condition, f.action) == ("posterior separation", "s2")
    # s2 leaves Y1 and Y2 in place; after z'=0 the posterior on (0, 0) is
    # (3/8 * 9/10) / (1/2 * 9/10 + 1/2 * 1/10) = 27/40; the marginals are
    # P(Y1=0) = (27 + 1)/40 = 7/10 and P(Y2=0) = 9/10, product 63/100
    assert (f.value, f.found, f.expected) == ((0, 0), F(27, 40), F(63, 100))
    assert "z'=0" in f.message


def test_mi_separation_by_hand_on_one_variable() -> None:
    p = build({"s1": stay}, {"s1": sensor(0, F(0))}, lambda y: HALF, {"s1": {0}}, n=1)
    b = initial_belief(p)
    # a perfect sensor on a fair coin: I = ln 2
    assert mutual_information(p, b, "s1") == arm_information(p, b, "s1") == ln(2)
    assert check_mi_separation(p, b, "s1").holds


def test_mi_separation_holds_with_a_correlated_prior() -> None:
    # Property 3 holds, the prior is correlated: eq. (10) still holds exactly
    p = good(prior=correlated)
    b = initial_belief(p)
    for a in ("s1", "s2"):
        assert check_mi_separation(p, b, a).holds
        assert mutual_information(p, b, a) == arm_information(p, b, a)


def test_mi_separation_fails_when_the_sensor_reads_another_variable() -> None:
    # s1 reads Y2 perfectly; Y_s1 = {Y1} is independent of z': I(Y1'; Z') = 0
    p = good(observation={"s1": sensor(1, F(0)), "s2": sensor(1)}, prior=independent(HALF, HALF))
    b = initial_belief(p)
    check = check_mi_separation(p, b, "s1")
    f = check.failures[0]
    assert (f.condition, f.action, f.expected, f.found) == ("MI separation", "s1", ln(2), ZERO)
    assert "Y_a = {Y1}" in f.message


# -- the MAB requirements ---------------------------------------------------------------
def two_cells(unsensed: object) -> MOMDP:
    return Monitoring.from_graph(
        grid_graph(2, 1),
        x0=0,
        prior=[F(1, 10), F(3, 20)],
        sensed=[(F(1, 5), F(1)), (F(3, 20), F(4, 5))],
        unsensed=unsensed,
    ).to_momdp()


def test_mab_requirements_hold_in_monitoring_case1() -> None:
    checks = check_mab_requirements(two_cells("stationary"), horizon=2)
    assert [c.holds for c in checks] == [True] * 4
    assert [c.name.split(" (")[0] for c in checks] == [f"MAB requirement {i}" for i in (1, 2, 3, 4)]


def test_mab_requirement2_fails_in_monitoring_case2() -> None:
    one, two, three, four = check_mab_requirements(two_cells("same"), horizon=1)
    assert one.holds and three.holds and four.holds
    # sensing cell 0 lets cell 1 (variable Y1) move by w_1 = (3/20, 4/5): P(Y1 = 0)
    # goes from 17/20 to 17/20 * 17/20 + 3/20 * 1/5 = 301/400, whatever z' is
    f = next(f for f in two.failures if f.action == 0)
    assert (f.condition, f.variables) == ("arm not played stays put", (1,))
    assert (f.expected, f.found) == (F(17, 20), F(301, 400))
    assert "arm {Y1} moved" in f.message


def test_mab_requirements_when_the_sensor_reads_another_variable() -> None:
    p = good(observation={"s1": sensor(1), "s2": sensor(1)})
    one, two, three, four = check_mab_requirements(p, horizon=1)
    assert one.failures[0].condition == "arm channel depends only on Y_a"
    assert one.failures[0].action == "s1"
    # observing Y2 under s1 moves arm Y_s2's marginal, and I(Y'; Z') > I(Y1'; Z')
    assert any(f.action == "s1" and f.variables == (1,) for f in two.failures)
    assert three.holds  # the posterior of a factored belief stays factored: z' reads Y2 only
    assert [f.action for f in four.failures] == ["s1"]


def test_mab_requirement1_detects_overlapping_arms() -> None:
    one, *_ = check_mab_requirements(good(), related={"s1": {0, 1}, "s2": {1}})
    assert one.failures[0].condition == "Y_a overlap"


def test_check_messages_render() -> None:
    check = check_property2(good(transition={"s1": chain(1, F(1, 2), F(1, 2)), "s2": stay}))
    text = str(check)
    assert text.startswith("Property 2: fails\n  - stationary outside Y_a: a='s1': ")
