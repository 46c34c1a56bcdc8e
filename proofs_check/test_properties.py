"""Properties 1-3 and the factored prior: the checkers against the generator and the domain.

Claim: ``random_momdp`` builds instances that satisfy Properties 1-3 with a
factored prior, or break exactly the condition named in ``violate``; the
monitoring domain satisfies Properties 1-3 in Case 1 (r_i stationary) and
breaks Property 2 in Case 2 (r_i = w_i) as soon as some w_i is not the
identity (Section V).  Checked exactly by the structural checkers of
``reference.theory`` on hypothesis instances; what the other checkers say
on a violating instance is asserted too.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mabsense.reference.domains import Monitoring
from mabsense.reference.model import MOMDP
from mabsense.reference.theory.checks import (
    Check,
    check_factored_prior,
    check_property1,
    check_property2,
    check_property3,
    infer_related,
)
from mabsense.reference.theory.random_problems import VIOLATIONS
from mabsense.testing.strategies import factored_momdps, momdps, monitoring_problems

CHECKERS: dict[str, Callable[..., Check]] = {
    "property1": check_property1,
    "property2": check_property2,
    "property3": check_property3,
    "factored_prior": check_factored_prior,
}


def verdicts(problem: MOMDP, related: object = None) -> dict[str, Check]:
    return {name: check(problem, related) for name, check in CHECKERS.items()}


@given(factored_momdps())
def test_no_violation_passes_every_checker(problem: MOMDP) -> None:
    assert all(c.holds for c in verdicts(problem).values()), verdicts(problem)
    # the inferred Y_a (what moves or is observed under a) lie inside the declared
    # blocks, and pass Properties 1-3 as well
    inferred = infer_related(problem)
    assert all(inferred[a] <= problem.related[a] for a in problem.action_order)
    checks = verdicts(problem, inferred)
    assert checks["property2"].holds and checks["property3"].holds
    assert checks["property1"].holds == all(inferred.values())


@pytest.mark.parametrize("violation", VIOLATIONS)
@given(data=st.data())
def test_one_violation(violation: str, data: st.DataObject) -> None:
    """Exactly the matching checker fails; the other three hold (as found and asserted)."""
    problem = data.draw(momdps(violate=(violation,)))
    checks = verdicts(problem)
    assert not checks[violation].holds
    assert all(c.holds for name, c in checks.items() if name != violation), checks
    failure = checks[violation].failures[0]
    declared = problem.related
    if violation == "property1":  # the generator adds Y_0's first variable to Y_1
        assert (failure.condition, failure.action, failure.variables) == ("Y_a overlap", 0, (0,))
    elif violation == "property2":  # a variable outside Y_a moves under a
        assert failure.condition == "stationary outside Y_a"
        assert not set(failure.variables) & declared[failure.action]
    elif violation == "property3":  # z' under a reads a variable outside Y_a
        assert failure.condition == "observation depends only on Y_a"
        assert not set(failure.variables) & declared[failure.action]
        assert failure.value is not None and failure.other is not None
    else:
        assert failure.condition == "factored prior"
        assert failure.found != failure.expected


@pytest.mark.parametrize("violation", ["property2", "property3"])
@given(data=st.data())
def test_inferred_sets_turn_the_violation_into_an_overlap(
    violation: str, data: st.DataObject
) -> None:
    """With Y_a inferred, the variable that breaks Property 2 or 3 joins Y_a.

    Properties 2 and 3 then hold by construction, and Property 1 fails exactly
    when that variable is also in the inferred Y_c of another action.
    """
    problem = data.draw(momdps(violate=(violation,)))
    inferred = infer_related(problem)
    checks = verdicts(problem, inferred)
    assert checks["property2"].holds and checks["property3"].holds
    extra = {(a, i) for a in problem.action_order for i in inferred[a] - problem.related[a]}
    assert extra  # the breaking variable was picked up
    shared = any(i in inferred[c] for a, i in extra for c in problem.action_order if c != a)
    empty = not all(inferred.values())
    assert checks["property1"].holds == (not shared and not empty)


@given(monitoring_problems(unsensed="stationary"))
def test_monitoring_case1_satisfies_properties(instance: Monitoring) -> None:
    assert all(c.holds for c in verdicts(instance.to_momdp()).values())


def identity(chain: tuple) -> bool:
    p01, p11 = chain
    return p01 == 0 and p11 == 1


@given(monitoring_problems(unsensed="same"))
def test_monitoring_case2_breaks_property2(instance: Monitoring) -> None:
    """Case 2: under a, every cell i != a with w_i != identity moves; nothing else fails."""
    checks = verdicts(instance.to_momdp())
    moving = [i for i in range(instance.cells) if not identity(instance.sensed[i])]
    found = {(f.action, f.variables) for f in checks["property2"].failures}
    expected = {(a, (i,)) for a in range(instance.cells) for i in moving if i != a}
    assert found == expected
    assert checks["property2"].holds == (not moving)
    assert all(f.condition == "stationary outside Y_a" for f in checks["property2"].failures)
    assert checks["property1"].holds and checks["property3"].holds
    assert checks["factored_prior"].holds
