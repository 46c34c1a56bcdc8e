"""Eq. (6): V^{pi_G} <= V* <= V_k* <= V_u*, with all four values exact.

The chain holds because A_b is contained in A-hat_k, which is contained in
A-hat (the relaxations only add actions) and the greedy policy is one policy
of P.  Checked with certified comparisons on random monitoring instances
(Case 1, Case 2, own r_i) and random MOMDPs, satisfying or breaking the
Properties: the chain does not need them.
"""

from hypothesis import given, settings
from hypothesis import strategies as st

from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import compare
from mabsense.reference.model import MOMDP
from mabsense.reference.relaxations import bounds
from mabsense.reference.theory.random_problems import VIOLATIONS
from mabsense.testing.strategies import momdps, monitoring_problems

problems = st.one_of(
    monitoring_problems(cells=(1, 3)).map(Monitoring.to_momdp),
    st.lists(st.sampled_from(VIOLATIONS), max_size=2, unique=True).flatmap(
        lambda v: momdps(violate=v)
    ),
)


def assert_chain(problem: MOMDP, horizon: int) -> None:
    v = bounds(problem, horizon=horizon)
    assert compare(v.V_greedy, v.V_star) <= 0
    assert compare(v.V_star, v.V_k_star) <= 0
    assert compare(v.V_k_star, v.V_u_star) <= 0
    # the greedy values are values of one policy of the relaxed problems
    assert compare(v.V_k_greedy, v.V_k_star) <= 0
    assert compare(v.V_u_greedy, v.V_u_star) <= 0


@settings(max_examples=4 * settings().max_examples)
@given(problems, st.integers(1, 3))
def test_chain_of_eq6(problem: MOMDP, horizon: int) -> None:
    assert_chain(problem, horizon)
