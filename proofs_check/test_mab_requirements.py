"""Proposition 1's four MAB requirements on every belief of P_u reachable within 2 steps.

Claim (paper, Section V): under Properties 1-3 and a factored prior, the
relaxations are MABs: 1) one arm per action, evolving by its own law; 2) arms
not played stay put; 3) arms are independent; 4) arms not played give no
reward.  ``reference.theory.check_mab_requirements`` decides each exactly on
all beliefs of the universal relaxation reachable within the horizon.

Then each premise is broken, and what the exact checks find is asserted:

* Property 2 broken (a variable outside Y_a moves): only requirement 2
  fails.  At the prior it may hold by accident (a marginal that happens to be
  stationary for the moving kernel), so the test asserts it at the point-mass
  belief on the witness y that ``check_property2`` reports, where it must fail.
* Property 3 broken: requirement 1 fails structurally (the arm has no channel
  of its own); requirement 4 fails exactly when the exact CI criterion fails;
  and whenever requirement 4 fails, requirement 2 or 3 fails too (under
  Property 2 and a factored belief, 2 and 3 together imply eq. 10).
* factored prior broken: requirements 1 and 4 hold, 3 fails at the root.
* Property 1 broken: requirement 1 fails; 3 and 4 still hold over the merged
  blocks.
"""

from __future__ import annotations

from fractions import Fraction

from hypothesis import event, given

from mabsense.reference.belief import Belief, initial_belief
from mabsense.reference.domains import Monitoring
from mabsense.reference.model import MOMDP
from mabsense.reference.relaxations import relaxed_belief, universal_relaxation
from mabsense.reference.theory.checks import (
    Check,
    check_mab_requirements,
    check_property2,
    check_property3,
    conditionally_independent,
)
from mabsense.testing.strategies import factored_momdps, momdps, monitoring_problems


def holds(checks: tuple[Check, ...]) -> tuple[bool, ...]:
    return tuple(c.holds for c in checks)


def record(label: str, checks: tuple[Check, ...]) -> None:
    """Report which requirements failed (hypothesis statistics)."""
    failed = [str(i) for i, c in enumerate(checks, 1) if not c.holds] or ["none"]
    event(f"{label}: requirements failing: {', '.join(failed)}")


@given(factored_momdps())
def test_requirements_hold_on_factored_instances(problem: MOMDP) -> None:
    checks = check_mab_requirements(problem, horizon=2)
    assert holds(checks) == (True,) * 4, checks


@given(monitoring_problems(unsensed="stationary"))
def test_requirements_hold_in_monitoring_case1(instance: Monitoring) -> None:
    checks = check_mab_requirements(instance.to_momdp(), horizon=2)
    assert holds(checks) == (True,) * 4, checks


def point_mass(problem: MOMDP, values: tuple[int, ...]) -> Belief:
    p = [Fraction(0)] * problem.size
    p[problem.index(values)] = Fraction(1)
    return Belief(problem.x0, p)


def assert_requirement2_fails_at_witness(problem: MOMDP) -> None:
    """At the point mass on the first y where Y_i moves under a, arm Y_i moves after a."""
    witness = check_property2(problem).failures[0]
    assert witness.condition == "stationary outside Y_a"
    one, two, three, four = check_mab_requirements(problem, point_mass(problem, witness.value), 1)
    assert one.holds and three.holds and four.holds
    (i,) = witness.variables
    assert any(f.action == witness.action and i in f.variables for f in two.failures), two


@given(momdps(violate=("property2",)))
def test_property2_broken_fails_only_requirement2(problem: MOMDP) -> None:
    one, _, three, four = checks = check_mab_requirements(problem, horizon=2)
    assert one.holds and three.holds and four.holds, checks
    record("property2 at the prior", checks)
    assert_requirement2_fails_at_witness(problem)


@given(monitoring_problems(unsensed="same"))
def test_monitoring_case2_fails_requirement2(instance: Monitoring) -> None:
    problem = instance.to_momdp()
    one, two, three, four = checks = check_mab_requirements(problem, horizon=2)
    assert one.holds and three.holds and four.holds, checks
    record("case 2 at the prior", checks)
    if check_property2(problem).holds:  # every w_i is the identity: Case 1 in disguise
        assert two.holds
    else:
        assert_requirement2_fails_at_witness(problem)


@given(momdps(violate=("property3",)))
def test_property3_broken(problem: MOMDP) -> None:
    broken = check_property3(problem).failures
    one, two, three, four = checks = check_mab_requirements(problem, horizon=1)
    # 1: structurally, for the action whose channel reads another arm
    lawless = [f for f in one.failures if f.condition == "arm channel depends only on Y_a"]
    assert {(f.action, f.variables) for f in lawless} == {(f.action, f.variables) for f in broken}
    # 4: at the root (horizon 1), exactly where the CI criterion fails
    relaxed = universal_relaxation(problem)
    root = relaxed_belief(initial_belief(problem))
    dependent = {a for a in relaxed.action_order if not conditionally_independent(relaxed, root, a)}
    assert {f.action for f in four.failures} == dependent
    if not four.holds:
        assert not (two.holds and three.holds)
    record("property3", checks)


@given(momdps(violate=("factored_prior",)))
def test_correlated_prior(problem: MOMDP) -> None:
    one, _, three, four = checks = check_mab_requirements(problem, horizon=2)
    assert one.holds and four.holds
    assert three.failures[0].condition == "independent arms"  # the root itself
    record("factored_prior", checks)


@given(momdps(violate=("property1",)))
def test_overlapping_arms(problem: MOMDP) -> None:
    one, _, three, four = checks = check_mab_requirements(problem, horizon=2)
    assert one.failures[0].condition == "Y_a overlap"
    assert three.holds and four.holds
    record("property1", checks)
