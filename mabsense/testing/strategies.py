"""Public hypothesis strategies for small problems and beliefs.

Each strategy wraps a generator of ``reference.random_problems`` in a
``HypothesisSource``, so the instances are the same kind the ``mabsense
theory`` search draws from a seed, and hypothesis can shrink them.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

from hypothesis import strategies as st

from mabsense.reference.belief import Belief
from mabsense.reference.domains import Monitoring
from mabsense.reference.model import MOMDP
from mabsense.reference.theory.random_problems import (
    HypothesisSource,
    distribution,
    random_momdp,
    random_monitoring,
)

__all__ = ["beliefs", "factored_momdps", "momdps", "monitoring_problems", "small_problems"]


@st.composite
def monitoring_problems(
    draw,
    cells: tuple[int, int] = (2, 3),
    unsensed: str | None = None,
    chain_ranges: tuple[tuple[Fraction, Fraction], tuple[Fraction, Fraction]] | None = None,
) -> Monitoring:
    """Monitoring instances with ``cells`` cells (Case 1 for "stationary",
    Case 2 for "same", own r_i for "chains", any of them for None); every
    chain's (p01, p11) in ``chain_ranges`` (default all of [0, 1])."""
    return random_monitoring(
        HypothesisSource(draw), cells=cells, unsensed=unsensed, chain_ranges=chain_ranges
    )


@st.composite
def momdps(draw, violate: Sequence[str] = (), arms: tuple[int, int] = (2, 3)) -> MOMDP:
    """General small MOMDPs with blocks Y_a; ``violate`` names the conditions
    (Properties 1-3, factored prior) that are broken on purpose."""
    return random_momdp(HypothesisSource(draw), violate=violate, arms=arms)


def factored_momdps(arms: tuple[int, int] = (2, 3)) -> st.SearchStrategy[MOMDP]:
    """MOMDPs satisfying Properties 1-3 with a factored prior."""
    return momdps(violate=(), arms=arms)


def small_problems(cells: tuple[int, int] = (2, 3)) -> st.SearchStrategy[MOMDP]:
    """Small joint MOMDPs: monitoring instances (any case) or general ones."""
    return st.one_of(
        monitoring_problems(cells=cells).map(Monitoring.to_momdp),
        momdps(),
    )


@st.composite
def beliefs(draw, problem: MOMDP) -> Belief:
    """A belief of ``problem``: any internal state, any rational p(y)."""
    source = HypothesisSource(draw)
    x = problem.states[source.integer(0, len(problem.states) - 1)]
    return Belief(x, distribution(source, problem.size))
