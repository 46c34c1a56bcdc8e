"""Public hypothesis strategies for small problems and beliefs.

Each strategy wraps a generator of ``reference.random_problems`` in a
``HypothesisSource``, so the instances are the same kind the ``mabsense
theory`` search draws from a seed, and hypothesis can shrink them.

``cell_problems`` and ``cell_instances`` draw the class of issue 18: 1-4 cells with
n_i in {2, 3, 4} values and a sensor of |Z| in {2, 3, 4} readings (one for every cell
or one per cell), with a horizon T <= 4 kept within a budget of belief nodes so that
exact checks stay quick (proofs_check/test_cells.py).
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
    random_cells,
    random_momdp,
    random_monitoring,
)

__all__ = [
    "beliefs",
    "cell_instances",
    "cell_problems",
    "factored_momdps",
    "momdps",
    "monitoring_problems",
    "small_problems",
]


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
def cell_problems(
    draw,
    cells: tuple[int, int] = (1, 4),
    states: tuple[int, int] = (2, 4),
    observations: tuple[int, int] = (2, 4),
    unsensed: str | None = None,
    max_joint: int | None = None,
) -> Monitoring:
    """Monitoring instances with n-state cells and a |Z|-ary sensor
    (``random_problems.random_cells``): n_i in ``states``, |Z| in ``observations``,
    Case 1 / Case 2 / own r_i as ``unsensed`` (None: any); ``max_joint`` caps
    prod_i n_i (for checks on the joint MOMDP)."""
    return random_cells(
        HypothesisSource(draw),
        cells=cells,
        states=states,
        observations=observations,
        unsensed=unsensed,
        max_joint=max_joint,
    )


@st.composite
def cell_instances(
    draw,
    problems: st.SearchStrategy[Monitoring] | None = None,
    horizons: tuple[int, int] = (1, 4),
    max_nodes: int = 400,
) -> tuple[Monitoring, int]:
    """(problem, T): a problem of ``problems`` (default ``cell_problems()``) and a
    horizon in ``horizons`` whose factored trees (V*, V_k*, V_u*; the closed-form
    estimates of reference/factored/limits.py) have at most ``max_nodes`` belief
    nodes, or the shortest horizon."""
    from mabsense.reference.factored.limits import tree_sizes
    from mabsense.reference.factored.model import FactoredModel

    spec = draw(cell_problems() if problems is None else problems)
    model = FactoredModel.from_monitoring(spec)
    low, top = horizons
    while top > low and max(tree_sizes(model, spec.x0, top, top - 1).values()) > max_nodes:
        top -= 1
    return spec, draw(st.integers(low, top))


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
