"""Random small problems: monitoring instances and general factored MOMDPs.

Every generator draws its choices from a :class:`Source`, so the same code
serves hypothesis (``mabsense/testing/strategies.py`` wraps ``data.draw`` in a
:class:`HypothesisSource`, and shrinking works) and seeded searches from the
command line (:class:`NumpySource` over an ``np.random.Generator``).

:func:`random_monitoring` draws the paper's binary cells; :func:`random_cells`
draws monitoring problems with n-state cells and a |Z|-ary sensor (issue 18: n_i and
|Z| in given ranges, one sensor for every cell or one per cell, Case 1, Case 2 or own
rest chains).

:func:`random_momdp` builds a MOMDP whose inference variables are grouped in
blocks Y_a, one per action, and can break each of the paper's conditions on
purpose (``violate``):

* ``"property1"``: the declared Y_a of two actions overlap;
* ``"property2"``: under some action a variable outside Y_a moves (eq. 7
  asks them to stay put);
* ``"property3"``: the observation under some action depends on a variable
  outside Y_a;
* ``"factored_prior"``: the prior is correlated across blocks.

Without ``violate`` the instance satisfies Properties 1-3 and has a factored
prior.  The checkers of module ``theory`` must agree (proofs_check tests it).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Protocol

import networkx as nx
import numpy as np

from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.model import MOMDP

__all__ = [
    "VIOLATIONS",
    "HypothesisSource",
    "NumpySource",
    "Source",
    "random_cells",
    "random_momdp",
    "random_monitoring",
]

VIOLATIONS = ("property1", "property2", "property3", "factored_prior")


class Source(Protocol):
    """Where a generator's choices come from."""

    def integer(self, lo: int, hi: int) -> int:
        """An integer in [lo, hi]."""
        ...


class NumpySource:
    """Choices from a seeded ``np.random.Generator``."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def integer(self, lo: int, hi: int) -> int:
        return int(self.rng.integers(lo, hi + 1))


class HypothesisSource:
    """Choices from hypothesis' ``data.draw`` (inside ``st.composite``)."""

    def __init__(self, draw: Callable) -> None:
        from hypothesis import strategies as st

        self._draw = draw
        self._st = st

    def integer(self, lo: int, hi: int) -> int:
        return self._draw(self._st.integers(lo, hi))


def fraction(source: Source, lo: Fraction = Fraction(0), hi: Fraction = Fraction(1)) -> Fraction:
    """A fraction in [lo, hi] with denominator at most 20."""
    d = source.integer(1, 20)
    a, b = -(-lo.numerator * d // lo.denominator), hi.numerator * d // hi.denominator
    if a > b:  # no multiple of 1/d in range: fall back to the midpoint
        return (lo + hi) / 2
    return Fraction(source.integer(a, b), d)


def distribution(source: Source, n: int, positive: bool = False) -> tuple[Fraction, ...]:
    """A distribution on n points from small integer weights."""
    while True:
        w = [source.integer(1 if positive else 0, 6) for _ in range(n)]
        if sum(w):
            return tuple(Fraction(x, sum(w)) for x in w)


def random_graph(source: Source, cells: int) -> tuple[nx.Graph, tuple[int, int] | None]:
    """A connected graph on 0..cells-1: a grid when the source says so."""
    if source.integer(0, 1):
        width = cells if cells <= 2 else source.integer(1, cells)
        if cells % width == 0:
            return grid_graph(width, cells // width), (width, cells // width)
    g = nx.path_graph(cells)
    for i, j in itertools.combinations(range(cells), 2):
        if j > i + 1 and source.integer(0, 1):
            g.add_edge(i, j)
    return g, None


def random_monitoring(
    source: Source,
    *,
    cells: tuple[int, int] = (2, 3),
    unsensed: str | None = None,
    chain_ranges: tuple[tuple[Fraction, Fraction], tuple[Fraction, Fraction]] | None = None,
    noise: Fraction | None = None,
    gamma: Fraction | None = None,
) -> Monitoring:
    """A random monitoring instance (Section V).

    Args:
        cells: the range of the number of cells M.
        unsensed: "stationary" (Case 1), "same" (Case 2), "chains" (own r_i),
            or None to let the source choose.
        chain_ranges: ((p01 lo, hi), (p11 lo, hi)) for every chain; default
            the whole [0, 1].
        noise: q_minus = q_plus = noise; default both drawn from [0, 1/2).
        gamma: the discount; default drawn from [1/2, 1].
    """
    m = source.integer(*cells)
    graph, grid = random_graph(source, m)
    unit = (Fraction(0), Fraction(1))
    (a01, b01), (a11, b11) = chain_ranges or (unit, unit)
    chains = lambda: [  # noqa: E731
        (fraction(source, a01, b01), fraction(source, a11, b11)) for _ in range(m)
    ]
    kind = unsensed or ("stationary", "same", "chains")[source.integer(0, 2)]
    half = Fraction(1, 2)
    below_half = Fraction(49, 100)  # the paper asks q < 1/2 (an informative sensor)
    return Monitoring.from_graph(
        graph,
        x0=source.integer(0, m - 1),
        prior=[fraction(source) for _ in range(m)],
        sensed=chains(),
        unsensed=chains() if kind == "chains" else kind,
        q_minus=fraction(source, Fraction(0), below_half) if noise is None else noise,
        q_plus=fraction(source, Fraction(0), below_half) if noise is None else noise,
        gamma=fraction(source, half, Fraction(1)) if gamma is None else gamma,
        grid=grid,
    )


def random_cells(
    source: Source,
    *,
    cells: tuple[int, int] = (1, 4),
    states: tuple[int, int] = (2, 4),
    observations: tuple[int, int] = (2, 4),
    unsensed: str | None = None,
    max_joint: int | None = None,
) -> Monitoring:
    """A random monitoring problem with n-state cells and a |Z|-ary sensor.

    Args:
        cells: the range of the number of cells M.
        states: the range of each n_i (drawn per cell).
        observations: the range of |Z| (one for every cell).
        unsensed: "stationary" (Case 1), "same" (Case 2), "chains" (own r_i),
            or None to let the source choose.
        max_joint: when given, cells are drawn with fewer values until
            prod_i n_i <= max_joint (for checks on the joint MOMDP).

    Priors, chain rows and likelihood rows are distributions from small integer
    weights (``distribution``); the sensor is one likelihood for every cell or one
    per cell (the source chooses); gamma is drawn from [1/2, 1].  A draw whose cells
    are all binary with one sensor is a binary problem (``Monitoring``'s binary form).
    """
    m = source.integer(*cells)
    graph, grid = random_graph(source, m)
    sizes = [source.integer(*states) for _ in range(m)]
    if max_joint is not None:
        while math.prod(sizes) > max_joint:
            i = max(range(m), key=sizes.__getitem__)
            sizes[i] -= 1
    z = source.integer(*observations)
    kind = unsensed or ("stationary", "same", "chains")[source.integer(0, 2)]
    kernel = lambda n, width: [distribution(source, width) for _ in range(n)]  # noqa: E731
    shared = source.integer(0, 1) and len(set(sizes)) == 1
    likelihood = kernel(sizes[0], z) if shared else [kernel(n, z) for n in sizes]
    return Monitoring.general(
        graph,
        x0=source.integer(0, m - 1),
        prior=[distribution(source, n) for n in sizes],
        sensed=[kernel(n, n) for n in sizes],
        unsensed=[kernel(n, n) for n in sizes] if kind == "chains" else kind,
        likelihood=likelihood,
        gamma=fraction(source, Fraction(1, 2), Fraction(1)),
        grid=grid,
    )


def random_momdp(
    source: Source, *, violate: Sequence[str] = (), arms: tuple[int, int] = (2, 3)
) -> MOMDP:
    """A random small MOMDP with blocks Y_a, breaking the conditions in ``violate``.

    The internal state is the last action (as in the monitoring domain) on a
    random connected graph of actions.  Action a owns a block of one or two
    variables (2 or 3 values); under a, each block variable moves by a kernel
    p(y_i' | u_i) with u_i a random subset of the block (eq. 7), every other
    variable is stationary, and z' (2 or 3 values) depends on the block only.
    The joint Y has at most 48 values.
    """
    unknown = set(violate) - set(VIOLATIONS)
    if unknown:
        raise ValueError(f"unknown violations {sorted(unknown)}; known: {VIOLATIONS}")
    n_arms = source.integer(*arms)
    graph, _ = random_graph(source, n_arms)
    blocks: list[list[int]] = []
    sizes: list[int] = []
    for a in range(n_arms):
        width = source.integer(1, 2) if a == 0 else 1
        blocks.append(list(range(len(sizes), len(sizes) + width)))
        sizes.extend([2] * width)
    if source.integer(0, 1):
        sizes[-1] = 3
    n_vars = len(sizes)
    joint = list(itertools.product(*(range(s) for s in sizes)))
    index = {y: i for i, y in enumerate(joint)}
    n_z = source.integer(2, 3)
    related = {a: list(b) for a, b in enumerate(blocks)}
    if "property1" in violate:
        related[1].append(blocks[0][0])  # Y_0 and Y_1 overlap
    # Actions with a variable outside Y_a, the only ones that can break Property 2 or 3.
    open_ = [a for a in range(n_arms) if set(range(n_vars)) - set(related[a])]
    broken2 = open_[source.integer(0, len(open_) - 1)] if "property2" in violate else None
    broken3 = open_[source.integer(0, len(open_) - 1)] if "property3" in violate else None
    transition, observation = {}, {}
    for a in range(n_arms):
        ya = sorted(set(related[a]))
        outside = [i for i in range(n_vars) if i not in ya]
        parents: dict[int, list[int]] = {}
        kernels: dict[int, dict[tuple[int, ...], tuple[Fraction, ...]]] = {}
        for i in ya:
            parents[i] = [j for j in ya if j == i or source.integer(0, 1)]
            combos = itertools.product(*(range(sizes[j]) for j in parents[i]))
            kernels[i] = {u: distribution(source, sizes[i]) for u in combos}
        if broken2 == a:  # a variable outside Y_a moves under a
            i = outside[source.integer(0, len(outside) - 1)]
            parents[i] = [i]
            kernels[i] = {(v,): row for v, row in enumerate(_moving_rows(source, sizes[i]))}
        transition[a] = [_product_row(y, joint, index, parents, kernels) for y in joint]
        watched = [*ya, outside[0]] if broken3 == a else ya
        table = {
            key: distribution(source, n_z)
            for key in itertools.product(*(range(sizes[j]) for j in watched))
        }
        if broken3 == a:  # z' really depends on the outside variable
            own = (0,) * len(ya)
            table[(*own, 0)] = tuple(Fraction(z == 0) for z in range(n_z))
            table[(*own, 1)] = tuple(Fraction(z == 1) for z in range(n_z))
        observation[a] = [table[tuple(y2[j] for j in watched)] for y2 in joint]
    if "factored_prior" in violate:
        prior = _correlated_prior(joint)
    else:
        prior = _block_prior(source, blocks, sizes, joint)
    actions = {x: tuple(sorted({x, *graph.neighbors(x)})) for x in range(n_arms)}
    return MOMDP(
        states=tuple(range(n_arms)),
        actions=actions,
        successor={(x, a): a for x in actions for a in actions[x]},
        domains=tuple(tuple(range(s)) for s in sizes),
        transition=transition,
        observations=tuple(range(n_z)),
        observation=observation,
        discount=fraction(source, Fraction(1, 2), Fraction(1)),
        x0=source.integer(0, n_arms - 1),
        prior=prior,
        action_order=tuple(range(n_arms)),
        related={a: frozenset(s) for a, s in related.items()},
    )


def _moving_rows(source: Source, size: int) -> list[tuple[Fraction, ...]]:
    """A kernel on one variable that is certainly not the identity."""
    rows = [distribution(source, size) for _ in range(size)]
    if all(r[i] == 1 for i, r in enumerate(rows)):
        rows[0] = tuple(Fraction(1, size) for _ in range(size))
    return rows


def _product_row(y, joint, index, parents, kernels) -> dict[int, Fraction]:
    """Row y of prod_i p(y_i' | u_i), stationary variables where no kernel is given."""
    row: dict[int, Fraction] = {}
    for y2 in joint:
        p = Fraction(1)
        for i in range(len(y)):
            if i in kernels:
                p *= kernels[i][tuple(y[j] for j in parents[i])][y2[i]]
            elif y2[i] != y[i]:
                p = Fraction(0)
            if not p:
                break
        if p:
            row[index[y2]] = p
    return row


def _block_prior(source: Source, blocks, sizes, joint) -> tuple[Fraction, ...]:
    """prod_a p(y_a): a random distribution per block (correlated within it)."""
    dists = [distribution(source, math.prod(sizes[j] for j in b)) for b in blocks]
    out = []
    for y in joint:
        p = Fraction(1)
        for b, dist in zip(blocks, dists, strict=True):
            k = 0
            for j in b:
                k = k * sizes[j] + y[j]
            p *= dist[k]
        out.append(p)
    return tuple(out)


def _correlated_prior(joint) -> tuple[Fraction, ...]:
    """1/2 uniform + 1/4 (all zeros) + 1/4 (all ones): correlated across blocks."""
    n = len(joint)
    zeros, ones = joint[0], tuple(1 for _ in joint[0])
    return tuple(
        Fraction(1, 2 * n) + Fraction(y == zeros, 4) + Fraction(y == ones, 4) for y in joint
    )
