"""The exact factored mode gives the joint reference's numbers, exactly (issue 11 item 1).

Claim: on every instance small enough for both, reference/factored/ and the joint reference
(reference/relaxations.py, reference/value_iteration.py) give identical exact values V*,
V^piG, V_k*, V_u*, V_k^piG, V_u^piG, identical root Q-values, the same optimal set and the
same greedy action, at b_0 and at beliefs reached from it (Corollary 1, eq. 9: those stay
factored).  Drawn by hypothesis: monitoring instances in Case 1, Case 2 and with own rest
chains, and random factored MOMDPs (blocks of one or two variables of two or three values,
two or three observations).  MOMDPs that break the factored structure are refused.
"""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.reference.belief import initial_belief, successors
from mabsense.reference.domains import Monitoring
from mabsense.reference.factored import FactoredModel, NotFactored, bounds, joint_factors, solve
from mabsense.reference.model import MOMDP
from mabsense.reference.relaxations import bounds as joint_bounds
from mabsense.reference.value_iteration import solve as joint_solve
from mabsense.testing.strategies import factored_momdps, momdps, monitoring_problems


def _same_bounds(problem: MOMDP | Monitoring, horizon: int) -> None:
    joint = joint_bounds(
        problem.to_momdp() if isinstance(problem, Monitoring) else problem, horizon=horizon
    )
    fact = bounds(problem, None, horizon)
    assert fact.values() == joint.values()
    assert fact.q_values == joint.q_values
    assert fact.optimal_actions == joint.optimal_actions
    assert fact.greedy_action == joint.greedy_action


@settings(deadline=None)
@given(monitoring_problems(cells=(1, 3), unsensed="stationary"), st.integers(1, 3))
def test_case1_matches_the_joint_reference(spec: Monitoring, horizon: int) -> None:
    _same_bounds(spec, horizon)


@settings(deadline=None)
@given(monitoring_problems(cells=(1, 3), unsensed="same"), st.integers(1, 3))
def test_case2_matches_the_joint_reference(spec: Monitoring, horizon: int) -> None:
    _same_bounds(spec, horizon)


@settings(deadline=None)
@given(monitoring_problems(cells=(2, 3), unsensed="chains"), st.integers(1, 2))
def test_own_rest_chains_match_the_joint_reference(spec: Monitoring, horizon: int) -> None:
    _same_bounds(spec, horizon)


@settings(deadline=None)
@given(factored_momdps(arms=(2, 3)), st.integers(1, 2))
def test_factored_momdps_match_the_joint_reference(problem: MOMDP, horizon: int) -> None:
    _same_bounds(problem, horizon)


@settings(deadline=None)
@given(
    st.one_of(monitoring_problems(cells=(2, 3)).map(Monitoring.to_momdp), factored_momdps()),
    st.data(),
)
def test_solve_matches_at_reached_beliefs(problem: MOMDP, data: st.DataObject) -> None:
    """At a belief two steps from b_0 (any actions and observations), given by its factors."""
    belief = initial_belief(problem)
    for _ in range(2):
        a = data.draw(st.sampled_from(problem.actions[belief.x]))
        belief = data.draw(st.sampled_from(successors(problem, belief, a)))[2]
    model = FactoredModel.from_momdp(problem)
    fact = solve(model, joint_factors(problem, belief), 2)
    joint = joint_solve(problem, belief, 2)
    assert fact.value == joint.value
    assert fact.q_values == joint.q_values
    assert fact.optimal_actions == joint.optimal_actions
    assert (fact.greedy_action, fact.greedy_value) == (joint.greedy_action, joint.greedy_value)


@settings(deadline=None)
@given(momdps(violate=["factored_prior"]))
def test_a_correlated_prior_is_refused(problem: MOMDP) -> None:
    try:
        FactoredModel.from_momdp(problem)
    except NotFactored as error:
        assert "belief" in str(error)
    else:
        raise AssertionError("a correlated prior was accepted as factored")


@settings(deadline=None)
@given(momdps(violate=["property3"]))
def test_an_observation_of_other_blocks_is_refused(problem: MOMDP) -> None:
    try:
        FactoredModel.from_momdp(problem)
    except NotFactored as error:
        assert "observation" in str(error)
    else:
        raise AssertionError("an observation depending on another block was accepted")


@settings(deadline=None)
@given(momdps(violate=["property2"]), st.integers(1, 2))
def test_a_moving_outside_variable_is_refused_or_exact(problem: MOMDP, horizon: int) -> None:
    """Property 2 broken: a variable outside Y_a moves under a.  That still decomposes when
    the variable moves by its own kernel (a rest kernel); then the values are the joint's."""
    try:
        FactoredModel.from_momdp(problem)
    except NotFactored:
        return
    _same_bounds(problem, horizon)
