"""A monitoring problem as float enclosures of its exact Fractions, for the interval kernels.

Every input of the kernels (module ``kernels``) is a pair (lo, hi) of floats around an
exact number of the problem: the prior marginals, the chains w_i and r_i, the n-step
rest chains r_i^n (computed exactly as Fractions, then enclosed), the observation model
of eq. (12), the noise entropies H(Z' | y'_a) (arb at 200 bits), the discount and its
powers.  :func:`fraction_bounds` gives the tightest such pair, so the kernels start
from enclosures one ulp wide at most.

The belief is factored (Corollary, eqs. 9-10): fast/model/problem.py gives the
argument, for Case 1, Case 2 and own rest chains alike.  Cells are numbered as in
``Monitoring``; A(x) = {x} + N(x) in index order.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import NamedTuple

import networkx as nx
import numpy as np

from mabsense.reference.certify.rounding import arb_bounds, fraction_bounds
from mabsense.reference.domains import Monitoring
from mabsense.reference.value_iteration import check_horizon

__all__ = ["MAX_CELLS", "IntervalModel", "KernelModel", "interval_model", "rest_powers"]

#: The interval kernels refuse graphs with more cells (they hold an M x M distance table).
MAX_CELLS = 1024


class KernelModel(NamedTuple):
    """The arrays the kernels read (last axis: 0 = lower end, 1 = upper end).

    ``actions[x, :n_actions[x]]`` is A(x); ``prior[i]`` encloses P(Y_i = 1);
    ``sensed[i, y0]`` encloses w_i(y0 -> 1); ``rest_power[i, n, y0]`` encloses
    r_i^n(y0 -> 1), n = 0..T; ``like[z, y]`` encloses p(z' = z | y'_a = y) (eq. 12);
    ``noise[y]`` encloses H(Z' | y'_a = y); ``gamma`` encloses the discount;
    ``gamma_power[e]`` encloses gamma^e and ``discounts[t]`` = sum_{k<t} gamma^k
    (e, t = 0..T); ``distance[x, c]`` is the graph distance.
    """

    horizon: int
    actions: np.ndarray
    n_actions: np.ndarray
    prior: np.ndarray
    sensed: np.ndarray
    rest_power: np.ndarray
    like: np.ndarray
    noise: np.ndarray
    gamma: np.ndarray
    gamma_power: np.ndarray
    discounts: np.ndarray
    distance: np.ndarray


def rest_powers(chain: tuple[Fraction, Fraction], steps: int) -> list[tuple[Fraction, Fraction]]:
    """[(r^n(0 -> 1), r^n(1 -> 1)) for n = 0..steps], exactly.

    r^{n+1}(y0 -> 1) = (1 - r^n(y0 -> 1)) p01 + r^n(y0 -> 1) p11.
    """
    p01, p11 = chain
    out = [(Fraction(0), Fraction(1))]
    for _ in range(steps):
        out.append(tuple((1 - q) * p01 + q * p11 for q in out[-1]))
    return out


def _binary_entropy_bounds(q: Fraction) -> tuple[float, float]:
    """An enclosure of h(q) = -q ln q - (1 - q) ln(1 - q) from arb at 200 bits."""
    from flint import arb, ctx

    if q in (0, 1):
        return 0.0, 0.0
    old = ctx.prec
    ctx.prec = 200
    try:
        x = arb(q.numerator) / q.denominator
        return arb_bounds(-(x * x.log()) - (1 - x) * (1 - x).log())
    finally:
        ctx.prec = old


def _pairs(values: list[Fraction]) -> np.ndarray:
    return np.array([fraction_bounds(v) for v in values], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class IntervalModel:
    """A monitoring problem enclosed for searches of ``horizon`` decisions.

    Attributes:
        spec: the exact problem.
        horizon: T, the decisions the arrays serve (rest powers up to T).
        kernel: the kernel arrays (:class:`KernelModel`).
    """

    spec: Monitoring
    horizon: int
    kernel: KernelModel

    @property
    def cells(self) -> int:
        """M, the number of cells."""
        return self.spec.cells

    def actions(self, x: int) -> tuple[int, ...]:
        """A(x) in index order."""
        return self.spec.actions(x)

    def with_horizon(self, horizon: int) -> IntervalModel:
        """The same enclosures for searches of ``horizon`` <= self.horizon decisions."""
        horizon = check_horizon(horizon)
        if horizon > self.horizon:
            raise ValueError(f"horizon: {horizon} is beyond the model's {self.horizon}")
        return IntervalModel(self.spec, horizon, self.kernel._replace(horizon=horizon))


def interval_model(spec: Monitoring, horizon: int) -> IntervalModel:
    """The enclosures of ``spec`` for searches of ``horizon`` decisions (module docstring)."""
    horizon = check_horizon(horizon)
    if not isinstance(spec, Monitoring):
        raise ValueError(f"problem: expected a Monitoring instance, got {type(spec).__name__}")
    m = spec.cells
    if m > MAX_CELLS:
        raise ValueError(
            f"grid: {m} cells; certification handles at most {MAX_CELLS} (M x M distances)"
        )
    rows = [spec.actions(x) for x in range(m)]
    actions = np.full((m, max(len(r) for r in rows)), -1, dtype=np.int64)
    for x, r in enumerate(rows):
        actions[x, : len(r)] = r
    n_actions = np.array([len(r) for r in rows], dtype=np.int64)
    prior = _pairs(list(spec.prior))
    sensed = np.array(
        [
            [fraction_bounds(spec.sensed[i][0]), fraction_bounds(spec.sensed[i][1])]
            for i in range(m)
        ],
        dtype=np.float64,
    )
    power = np.array(
        [
            [
                [fraction_bounds(v) for v in pair]
                for pair in rest_powers(spec.rest_chain(i), horizon)
            ]
            for i in range(m)
        ],
        dtype=np.float64,
    )
    like = np.array(
        [
            [fraction_bounds(1 - spec.q_minus), fraction_bounds(spec.q_plus)],
            [fraction_bounds(spec.q_minus), fraction_bounds(1 - spec.q_plus)],
        ],
        dtype=np.float64,
    )
    # H(Z' | y'_a = 0) = h(q_minus), H(Z' | y'_a = 1) = h(q_plus)
    noise = np.array([_binary_entropy_bounds(spec.q_minus), _binary_entropy_bounds(spec.q_plus)])
    gamma = np.array(fraction_bounds(spec.gamma))
    gamma_power = _pairs([spec.gamma**e for e in range(horizon + 1)])
    discounts = _pairs(
        [sum((spec.gamma**k for k in range(t)), Fraction(0)) for t in range(horizon + 1)]
    )
    lengths = dict(nx.all_pairs_shortest_path_length(spec.graph))
    distance = np.full((m, m), m + horizon + 1, dtype=np.int64)  # unreachable: farther than T
    for x, row in lengths.items():
        for c, d in row.items():
            distance[x, c] = d
    kernel = KernelModel(
        horizon=horizon,
        actions=actions,
        n_actions=n_actions,
        prior=prior,
        sensed=sensed,
        rest_power=power,
        like=like,
        noise=noise,
        gamma=gamma,
        gamma_power=gamma_power,
        discounts=discounts,
        distance=distance,
    )
    return IntervalModel(spec, horizon, kernel)
