"""Random instances of a problem family, and the paper's four (Section VI).

An *instance family* (:class:`InstanceSpec`) says how to draw one exact Monitoring
problem from a ``np.random.Generator``: the graph (a width x height 4-connected grid,
or an edge list), the start cell (uniform over the cells, one cell, or a
distribution), the cells, the sensor and gamma.  Binary cells (:class:`BinaryCells`)
give P(Y_i = 1), p01 and p11 each as a fixed exact value or a uniform range [lo, hi]
drawn independently per cell, as Section VI does, with the sensor (q_minus, q_plus)
of eq. (12) fixed or drawn once per instance; n-state cells (:class:`GeneralCells`)
give the exact reference's general form with fixed values: one prior, sensed (and
unsensed) transition matrix and likelihood for every cell or one per cell.

:func:`draw_instance` draws, in this order and only for what is a range: the start
cell, the priors (one per cell), p01 (one per cell), p11 (one per cell), q_minus, then
q_plus.  A float drawn is made exact by ``reference.exact.as_fraction`` (its shortest
decimal repr), so both halves of the project read the same instance.

The paper's domain is the family :func:`paper_spec`: on a width x height grid (6 x 6 in
the paper) with q_minus = q_plus = q and discount gamma:

* x0 uniform over the cells, P(Y_i = 1) ~ U[0, 1] independently (a factored
  prior, as the paper's "independence assumption between inference variables");
* Case 1 (``"1"``): r_i = identity and w_i with p01 ~ U[0, 0.2], p11 ~ U[0.8, 1];
* Case 2 (``"2-slow"``, ``"2-medium"``, ``"2-fast"``): r_i = w_i with
  (p01, p11) ~ U[0, 0.2] x U[0.8, 1], U[0.2, 0.4] x U[0.6, 0.8] and
  U[0.4, 0.6] x U[0.4, 0.6].

:func:`paper_instance` draws one of them; its draws are the ones it made before
families existed (x0, then the priors, p01 and p11), so the experiments' records are
unchanged (tests/test_families.py ``test_paper_instance_draws_as_before``).

The experiments' configurations are these four cases (:data:`CONFIGS`), and instance
i of configuration c is drawn from ``np.random.default_rng([seed, CONFIG_ID[c], i])``
(:func:`instance_rng`): ``mabsense reproduce``, ``certify --results`` and the search
for counterexamples at the paper's size (module ``theory.paper_size``) all read the
instances of a stored run through it.  Other families' instances draw from a key
derived from their content (fast/experiments/families/).

    python -m mabsense.reference.paper CONFIG SEED OUT.json [--width W --height H]

writes one instance (of ``np.random.default_rng(SEED)``) as a problem file.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy and the domain load where used: the constants load cheaply
    import networkx as nx
    import numpy as np

    from mabsense.reference.domains import Monitoring

__all__ = [
    "CASES",
    "CONFIGS",
    "CONFIG_ID",
    "BinaryCells",
    "GeneralCells",
    "InstanceSpec",
    "Value",
    "centre_cell",
    "draw_instance",
    "instance_rng",
    "paper_instance",
    "paper_spec",
]

#: (p01 range, p11 range, unsensed) of each case of Section VI.
CASES: dict[str, tuple[tuple[float, float], tuple[float, float], str]] = {
    "1": ((0.0, 0.2), (0.8, 1.0), "stationary"),
    "2-slow": ((0.0, 0.2), (0.8, 1.0), "same"),
    "2-medium": ((0.2, 0.4), (0.6, 0.8), "same"),
    "2-fast": ((0.4, 0.6), (0.4, 0.6), "same"),
}

#: A number of an instance family: a fixed exact value, or a uniform range (lo, hi).
Value = Fraction | tuple[Fraction, Fraction]


@dataclass(frozen=True)
class BinaryCells:
    """Binary cells as Section VI draws them: each field a :data:`Value`.

    Attributes:
        prior: P(Y_i = 1) at the start, per cell.
        p01: P(0 -> 1) of w_i, the chain of a sensed cell.
        p11: P(1 -> 1) of w_i.
        unsensed: ``"stationary"`` (r_i = identity, Case 1) or ``"same"`` (r_i = w_i,
            Case 2).
        q_minus: the false-negative probability of eq. (12), one per instance.
        q_plus: the false-positive probability of eq. (12), one per instance.
    """

    prior: Value
    p01: Value
    p11: Value
    unsensed: str
    q_minus: Value
    q_plus: Value


@dataclass(frozen=True)
class GeneralCells:
    """n-state cells and a |Z|-ary sensor with fixed exact values, in the form of
    ``Monitoring.general`` (each field one value for every cell or a tuple per cell).

    Attributes:
        prior: a distribution over a cell's values (or one per cell).
        sensed: w_i, n x n row-stochastic (or one per cell).
        unsensed: ``"stationary"``, ``"same"`` or r_i as ``sensed``.
        likelihood: p(z' | y'_i), n x |Z| (or one per cell).
    """

    prior: tuple
    sensed: tuple
    unsensed: str | tuple
    likelihood: tuple


@dataclass(frozen=True)
class InstanceSpec:
    """How one instance of a family is drawn (module docstring).

    Attributes:
        cells: the number of cells M.
        grid: (width, height) of a 4-connected grid with row-major cells, or None.
        edges: the undirected edges (i, j) when ``grid`` is None.
        start: ``"uniform"`` (x0 uniform over the cells), one cell, or a distribution
            over the cells (a tuple of M exact weights summing to one).
        model: the cells and the sensor.
        gamma: the discount factor.
    """

    cells: int
    grid: tuple[int, int] | None
    edges: tuple[tuple[int, int], ...]
    start: str | int | tuple[Fraction, ...]
    model: BinaryCells | GeneralCells
    gamma: Fraction

    def graph(self) -> nx.Graph:
        """The networkx graph of the family, nodes 0..M-1."""
        import networkx as nx

        from mabsense.reference.domains import grid_graph

        if self.grid is not None:
            return grid_graph(*self.grid)
        graph = nx.Graph()
        graph.add_nodes_from(range(self.cells))
        graph.add_edges_from(self.edges)
        return graph


def _draw(rng: np.random.Generator, value: Value, size: int | None) -> list | Fraction:
    """``size`` draws of U[lo, hi] as floats (one if ``size`` is None), or the fixed value."""
    if isinstance(value, tuple):
        lo, hi = value
        drawn = rng.uniform(float(lo), float(hi), size)
        return float(drawn) if size is None else [float(v) for v in drawn]
    return value if size is None else [value] * size


def _start(rng: np.random.Generator, spec: InstanceSpec) -> int:
    if spec.start == "uniform":
        return int(rng.integers(spec.cells))
    if isinstance(spec.start, int):
        return spec.start
    weights = [float(w) for w in spec.start]
    total = sum(weights)
    return int(rng.choice(spec.cells, p=[w / total for w in weights]))


def draw_instance(spec: InstanceSpec, rng: np.random.Generator) -> Monitoring:
    """One instance of ``spec`` drawn from ``rng`` (the order: module docstring)."""
    from mabsense.reference.domains import Monitoring

    m = spec.cells
    x0 = _start(rng, spec)
    model = spec.model
    if isinstance(model, GeneralCells):
        return Monitoring.general(
            spec.graph(),
            x0=x0,
            prior=model.prior,
            sensed=model.sensed,
            likelihood=model.likelihood,
            unsensed=model.unsensed,
            gamma=spec.gamma,
            grid=spec.grid,
        )
    prior = _draw(rng, model.prior, m)
    p01 = _draw(rng, model.p01, m)
    p11 = _draw(rng, model.p11, m)
    q_minus = _draw(rng, model.q_minus, None)
    q_plus = _draw(rng, model.q_plus, None)
    return Monitoring.from_graph(
        spec.graph(),
        x0=x0,
        prior=prior,
        sensed=list(zip(p01, p11, strict=True)),
        unsensed=model.unsensed,
        q_minus=q_minus,
        q_plus=q_plus,
        gamma=spec.gamma,
        grid=spec.grid,
    )


def _exact(value: float) -> Fraction:
    from mabsense.reference.exact import as_fraction

    return as_fraction(value)


def paper_spec(
    case: str, *, width: int = 6, height: int = 6, q: float = 0.05, gamma: float = 0.95
) -> InstanceSpec:
    """The family of Section VI's ``case`` (module docstring) on a width x height grid."""
    if case not in CASES:
        raise ValueError(f"case: expected one of {sorted(CASES)}, got {case!r}")
    (lo01, hi01), (lo11, hi11), unsensed = CASES[case]
    rng01 = (_exact(lo01), _exact(hi01))
    rng11 = (_exact(lo11), _exact(hi11))
    cells = BinaryCells(
        prior=(Fraction(0), Fraction(1)),
        p01=rng01,
        p11=rng11,
        unsensed=unsensed,
        q_minus=_exact(q),
        q_plus=_exact(q),
    )
    return InstanceSpec(width * height, (width, height), (), "uniform", cells, _exact(gamma))


def paper_instance(
    rng: np.random.Generator,
    case: str,
    *,
    width: int = 6,
    height: int = 6,
    q: float = 0.05,
    gamma: float = 0.95,
) -> Monitoring:
    """One random instance of Section VI (module docstring), drawn from ``rng``.

    Draws, in order: x0, the prior, then p01 and p11 of every cell.
    """
    return draw_instance(paper_spec(case, width=width, height=height, q=q, gamma=gamma), rng)


#: The experiments' configurations, in the order of their instance streams.
CONFIGS = ("1", "2-slow", "2-medium", "2-fast")
#: The id of each configuration in its instances' generator key.
CONFIG_ID = {c: i + 1 for i, c in enumerate(CONFIGS)}


def instance_rng(seed: int, config: str, instance: int) -> np.random.Generator:
    """The generator of instance ``instance`` of ``config`` (module docstring)."""
    import numpy as np

    return np.random.default_rng([seed, CONFIG_ID[config], instance])


def centre_cell(width: int = 6, height: int = 6) -> int:
    """The cell (row height // 2, column width // 2), row-major: 21 on the 6 x 6 grid."""
    return (height // 2) * width + width // 2


def main(argv: list[str] | None = None) -> int:
    """Write one instance as a problem file (module docstring)."""
    import argparse

    import numpy as np

    from mabsense.reference.problem_file import dump

    parser = argparse.ArgumentParser(prog="python -m mabsense.reference.paper")
    parser.add_argument("config", choices=sorted(CASES))
    parser.add_argument("seed", type=int)
    parser.add_argument("out")
    parser.add_argument("--width", type=int, default=6)
    parser.add_argument("--height", type=int, default=6)
    args = parser.parse_args(argv)
    spec = paper_instance(
        np.random.default_rng(args.seed), args.config, width=args.width, height=args.height
    )
    command = (
        f"python -m mabsense.reference.paper {args.config} {args.seed} "
        f"{Path(args.out).name} --width {args.width} --height {args.height}"
    )
    dump(spec, args.out, notes={"made_by": command})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
