"""Corollary 1, exactly: posterior separation (eq. 9) and MI separation (eq. 10).

Claim (paper): with Properties 2 and 3 and a prior that factorises over the
Y_a, every posterior factorises (eq. 9) and I(Y; Z | a) = I(Y_a; Z) (eq. 10).
Checked with exact Fractions and information numbers at beliefs reached from
the prior by random action/observation histories of length 0-2.

The premises are then broken one at a time, and what holds is asserted:

* eq. (10) needs only Property 3.  By the chain rule I(Y'; Z') = I(Y'_a; Z')
  + I(Y'_rest; Z' | Y'_a), and Property 3 makes the last term 0 at every
  belief, correlated or not.  When Property 3 fails, eq. (10) holds exactly
  when Z' and Y'_rest are conditionally independent given Y'_a under the
  predictive (an exact Fraction criterion, independent of the information
  numbers), and the gap is never negative.
* eq. (9) needs the factored prior: with the generator's correlated prior
  and three arms it fails at the prior for every action.
"""

from __future__ import annotations

from fractions import Fraction

import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from mabsense.reference.belief import Belief, initial_belief, predict, successors
from mabsense.reference.exact import compare
from mabsense.reference.information import mutual_information
from mabsense.reference.model import MOMDP
from mabsense.reference.theory.checks import (
    arm_information,
    check_factored_prior,
    check_mi_separation,
    check_posterior_separation,
    check_property3,
    conditionally_independent,
)
from mabsense.testing.strategies import factored_momdps, momdps


@st.composite
def reachable(draw: st.DrawFn, problem: MOMDP, steps: tuple[int, int] = (0, 2)) -> Belief:
    """A belief reached from the prior by a random history of ``steps`` steps."""
    belief = initial_belief(problem)
    for _ in range(draw(st.integers(*steps))):
        action = draw(st.sampled_from(problem.actions[belief.x]))
        _, _, belief = draw(st.sampled_from(successors(problem, belief, action)))
    return belief


@given(data=st.data())
def test_corollary_on_factored_instances(data: st.DataObject) -> None:
    problem = data.draw(factored_momdps())
    belief = data.draw(reachable(problem))
    assert check_factored_prior(problem, belief=belief).holds  # eq. (9) at the step before
    for action in problem.actions[belief.x]:
        assert check_posterior_separation(problem, belief, action).holds
        mi = check_mi_separation(problem, belief, action)
        assert mi.holds, mi
        assert mutual_information(problem, belief, action) == arm_information(
            problem, belief, action
        )


@pytest.mark.parametrize("violation", ["factored_prior", "property2", "property1"])
@given(data=st.data())
def test_eq10_needs_only_property3(violation: str, data: st.DataObject) -> None:
    """Eq. (10) holds whenever Property 3 does, even where eq. (9) fails."""
    problem = data.draw(momdps(violate=(violation,)))
    belief = data.draw(reachable(problem))
    assert check_property3(problem).holds
    for action in problem.actions[belief.x]:
        assert check_mi_separation(problem, belief, action).holds
        separated = check_posterior_separation(problem, belief, action).holds
        event(f"{violation}: eq. (9) {'holds' if separated else 'fails'}")


@given(momdps(violate=("factored_prior",), arms=(3, 3)))
def test_correlated_prior_breaks_eq9_with_three_arms(problem: MOMDP) -> None:
    """Eq. (9) fails at the correlated prior for every action.

    The prior is 1/2 uniform + 1/4 on all-zeros + 1/4 on all-ones.  Sensing
    arm a leaves the other two arms in place, and some z' has positive weight
    on the all-zeros component, so their posterior joint is a mixture of the
    uniform and a point mass at (0, 0) (and maybe (1, 1)), whose 2 x 2 minor
    p(0,0) p(1,1) - p(0,1) p(1,0) is positive: not a product.
    """
    belief = initial_belief(problem)
    for action in problem.actions[belief.x]:
        check = check_posterior_separation(problem, belief, action)
        assert not check.holds
        assert check.failures[0].action == action


@given(data=st.data())
def test_correlated_prior_eq9_iff_predictive_factorises(data: st.DataObject) -> None:
    """Where p(z' | y', a) > 0 for all y', p(y' | z', a, b) factorises iff p(y' | a, b) does.

    Multiplying by a positive function of y'_a keeps (or keeps breaking) a
    product over blocks; so a correlated predictive is never repaired by z'.
    """
    problem = data.draw(momdps(violate=("factored_prior",)))
    belief = data.draw(reachable(problem))
    for action in problem.actions[belief.x]:
        predicted = Belief(belief.x, predict(problem, belief, action))
        factored = check_factored_prior(problem, belief=predicted).holds
        rows = problem.observation[action]
        for z, _, child in successors(problem, belief, action):
            index = problem.observations.index(z)
            if all(dict(row).get(index, Fraction(0)) > 0 for row in rows):
                assert check_factored_prior(problem, belief=child).holds == factored
                event(f"positive channel, predictive {'factored' if factored else 'correlated'}")


@given(data=st.data())
def test_property3_broken_eq10_iff_conditional_independence(data: st.DataObject) -> None:
    """Without Property 3, eq. (10) holds exactly when the exact CI criterion does."""
    problem = data.draw(momdps(violate=("property3",)))
    uniform = Belief(problem.x0, [Fraction(1, problem.size)] * problem.size)
    belief = data.draw(st.one_of(reachable(problem), st.just(uniform)))
    broken = {f.action for f in check_property3(problem).failures}
    for action in problem.actions[belief.x]:
        holds = check_mi_separation(problem, belief, action).holds
        assert holds == conditionally_independent(problem, belief, action)
        total = mutual_information(problem, belief, action)
        assert compare(total, arm_information(problem, belief, action)) >= 0
        if action in broken:
            event(f"action breaking Property 3: eq. (10) {'holds' if holds else 'fails'}")
        else:
            assert holds
