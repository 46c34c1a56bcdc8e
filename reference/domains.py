"""The "Monitoring reactive targets" domain of Section V, on a grid or a graph.

An agent stands on a cell x of an undirected graph with cells 0..M-1.  Its
actions are A(x) = {x} + N(x): action a moves it to cell a and senses Y_a, a
binary target-presence variable of that cell.  Each Y_i is a two-state Markov
chain: it moves by w_i when it is sensed (a = i) and by r_i otherwise, and the
sensor reads z' in {0, 1} with (eq. 12)

    p(z' = 0 | y'_a = 0) = 1 - q_minus,     p(z' = 0 | y'_a = 1) = q_plus.

Case 1 of Section VI has r_i = identity (``unsensed="stationary"``); Case 2
has r_i = w_i (``unsensed="same"``).  A chain is given by (p01, p11) =
(P(0 -> 1), P(1 -> 1)).  The grid is 4-connected with cells numbered
row-major: cell = row * width + column.

:class:`Monitoring` is the problem description shared by reference/ (through
:meth:`Monitoring.to_momdp`, the joint exact MOMDP) and fast/ (which builds
its factored float arrays from the same fields).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import networkx as nx

from mabsense.reference.exact import as_fraction
from mabsense.reference.model import MAX_JOINT_STATES, MOMDP, ProblemError

__all__ = ["MAX_KERNEL_ENTRIES", "Chain", "Monitoring", "chain_kernel", "grid_graph"]

#: The exact reference refuses instances whose joint kernels hold more entries.
MAX_KERNEL_ENTRIES = 1 << 22

#: A two-state Markov chain (p01, p11).
Chain = tuple[Fraction, Fraction]


def grid_graph(width: int, height: int) -> nx.Graph:
    """The 4-connected width x height grid, cells numbered row-major."""
    if width < 1 or height < 1:
        raise ProblemError("grid", f"width and height must be positive, got {width}x{height}")
    g = nx.Graph()
    g.add_nodes_from(range(width * height))
    for r in range(height):
        for c in range(width):
            cell = r * width + c
            if c + 1 < width:
                g.add_edge(cell, cell + 1)
            if r + 1 < height:
                g.add_edge(cell, cell + width)
    return g


def chain_kernel(chain: Chain) -> tuple[tuple[Fraction, Fraction], tuple[Fraction, Fraction]]:
    """The 2x2 row-stochastic matrix of a chain: rows y, columns y'."""
    p01, p11 = chain
    return ((1 - p01, p01), (1 - p11, p11))


@dataclass(frozen=True)
class Monitoring:
    """A monitoring problem instance, exactly (Section V).

    Attributes:
        neighbors: N(i) for every cell i, sorted; cells are 0..M-1.
        x0: the agent's initial cell.
        prior: P(Y_i = 1) for every cell (independent across cells).
        sensed: w_i = (p01, p11) for every cell.
        unsensed: ``"stationary"`` (r_i = identity, Case 1), ``"same"``
            (r_i = w_i, Case 2), or r_i = (p01, p11) for every cell.
        q_minus: false-negative probability of eq. (12).
        q_plus: false-positive probability of eq. (12).
        gamma: the discount factor.
        grid: (width, height) when the graph is a grid, else None.
    """

    neighbors: tuple[tuple[int, ...], ...]
    x0: int
    prior: tuple[Fraction, ...]
    sensed: tuple[Chain, ...]
    unsensed: str | tuple[Chain, ...]
    q_minus: Fraction
    q_plus: Fraction
    gamma: Fraction
    grid: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        m = len(self.neighbors)
        if m == 0:
            raise ProblemError("graph", "there are no cells")
        for i, nbrs in enumerate(self.neighbors):
            for j in nbrs:
                if not 0 <= j < m or j == i or i not in self.neighbors[j]:
                    raise ProblemError("graph", f"edge {i}-{j} is not a valid undirected edge")
        if not 0 <= self.x0 < m:
            raise ProblemError("x0", f"cell {self.x0} is not in 0..{m - 1}")
        for name in ("prior", "sensed"):
            if len(getattr(self, name)) != m:
                raise ProblemError(name, f"expected {m} entries, one per cell")
        if isinstance(self.unsensed, str):
            if self.unsensed not in ("stationary", "same"):
                raise ProblemError("unsensed", f"unknown value {self.unsensed!r}")
        elif len(self.unsensed) != m:
            raise ProblemError("unsensed", f"expected {m} entries, one per cell")
        numbers = [(f"prior[{i}]", p) for i, p in enumerate(self.prior)]
        chains = [("sensed", self.sensed)]
        if not isinstance(self.unsensed, str):
            chains.append(("unsensed", self.unsensed))
        for name, cs in chains:
            for i, (p01, p11) in enumerate(cs):
                numbers += [(f"{name}[{i}].p01", p01), (f"{name}[{i}].p11", p11)]
        numbers += [("q_minus", self.q_minus), ("q_plus", self.q_plus), ("gamma", self.gamma)]
        for name, value in numbers:
            if not isinstance(value, Fraction):
                raise ProblemError(name, f"expected a Fraction, got {value!r}")
            if not 0 <= value <= 1:
                raise ProblemError(name, f"{value} is outside [0, 1]")

    @classmethod
    def from_graph(
        cls,
        graph: nx.Graph,
        *,
        x0: int,
        prior,
        sensed,
        unsensed="stationary",
        q_minus=Fraction(1, 20),
        q_plus=Fraction(1, 20),
        gamma=Fraction(19, 20),
        grid: tuple[int, int] | None = None,
    ) -> Monitoring:
        """Build from a networkx graph with nodes 0..M-1; numbers are read exactly."""
        m = graph.number_of_nodes()
        if set(graph.nodes) != set(range(m)):
            raise ProblemError("graph", "nodes must be the integers 0..M-1")
        neighbors = tuple(tuple(sorted(graph.neighbors(i))) for i in range(m))
        chains = lambda raw, name: tuple(  # noqa: E731
            (as_fraction(p01, f"{name}[{i}].p01"), as_fraction(p11, f"{name}[{i}].p11"))
            for i, (p01, p11) in enumerate(raw)
        )
        return cls(
            neighbors=neighbors,
            x0=x0,
            prior=tuple(as_fraction(p, f"prior[{i}]") for i, p in enumerate(prior)),
            sensed=chains(sensed, "sensed"),
            unsensed=unsensed if isinstance(unsensed, str) else chains(unsensed, "unsensed"),
            q_minus=as_fraction(q_minus, "q_minus"),
            q_plus=as_fraction(q_plus, "q_plus"),
            gamma=as_fraction(gamma, "gamma"),
            grid=grid,
        )

    # -- views ---------------------------------------------------------------
    @property
    def cells(self) -> int:
        """M, the number of cells."""
        return len(self.neighbors)

    @property
    def graph(self) -> nx.Graph:
        """The cell graph as a networkx Graph."""
        g = nx.Graph()
        g.add_nodes_from(range(self.cells))
        g.add_edges_from((i, j) for i, nbrs in enumerate(self.neighbors) for j in nbrs)
        return g

    def actions(self, x: int) -> tuple[int, ...]:
        """A(x) = {x} + N(x), sorted (the tie-break order)."""
        return tuple(sorted((x, *self.neighbors[x])))

    def rest_chain(self, i: int) -> Chain:
        """r_i, the chain of cell i when it is not sensed."""
        if self.unsensed == "stationary":
            return (Fraction(0), Fraction(1))
        if self.unsensed == "same":
            return self.sensed[i]
        return self.unsensed[i]

    def observation_row(self, y: int) -> tuple[Fraction, Fraction]:
        """(p(z'=0 | y'_a = y), p(z'=1 | y'_a = y)), eq. (12)."""
        p0 = 1 - self.q_minus if y == 0 else self.q_plus
        return (p0, 1 - p0)

    @staticmethod
    def _support(chain: Chain) -> set[int]:
        """The next values a chain can reach from some value (1 or 2 of them)."""
        return {j for row in chain_kernel(chain) for j, p in enumerate(row) if p}

    def with_x0(self, x0: int) -> Monitoring:
        """The same instance with another initial cell."""
        return Monitoring(**{**self.__dict__, "x0": x0})

    def to_momdp(self) -> MOMDP:
        """The joint exact MOMDP of this instance (Y over 2^M values)."""
        m = self.cells
        if 2**m > MAX_JOINT_STATES:
            raise ProblemError(
                "graph",
                f"{m} cells give 2^{m} joint values; the exact reference handles at "
                f"most {MAX_JOINT_STATES} (12 cells)",
            )
        entries = m * 2**m
        for i in range(m):
            entries *= max(
                len(self._support(self.sensed[i])), len(self._support(self.rest_chain(i)))
            )
        if entries > MAX_KERNEL_ENTRIES:
            raise ProblemError(
                "graph",
                f"the joint transition kernels would hold about {entries} entries; the "
                f"exact reference handles at most {MAX_KERNEL_ENTRIES} (use fast/ instead)",
            )
        cells = range(m)
        joint = [tuple((y >> (m - 1 - i)) & 1 for i in cells) for y in range(2**m)]
        rest = [chain_kernel(self.rest_chain(i)) for i in cells]
        sense = [chain_kernel(self.sensed[i]) for i in cells]
        transition, observation = {}, {}
        for a in cells:
            kernels = [sense[i] if i == a else rest[i] for i in cells]
            transition[a] = [_product_row(kernels, y) for y in joint]
            observation[a] = [self.observation_row(y[a]) for y in joint]
        prior = []
        for y in joint:
            p = Fraction(1)
            for i in cells:
                p *= self.prior[i] if y[i] else 1 - self.prior[i]
            prior.append(p)
        return MOMDP(
            states=tuple(cells),
            actions={x: self.actions(x) for x in cells},
            successor={(x, a): a for x in cells for a in self.actions(x)},
            domains=((0, 1),) * m,
            transition=transition,
            observations=(0, 1),
            observation=observation,
            discount=self.gamma,
            x0=self.x0,
            prior=tuple(prior),
            action_order=tuple(cells),
            related={a: frozenset({a}) for a in cells},
            names=tuple(f"Y{i}" for i in cells),
        )


def _product_row(kernels, y: tuple[int, ...]) -> dict[int, Fraction]:
    """Row y of the product kernel prod_i K_i(y'_i | y_i), sparse."""
    row: dict[int, Fraction] = {0: Fraction(1)}
    for k, yi in zip(kernels, y, strict=True):
        nxt: dict[int, Fraction] = {}
        for index, p in row.items():
            for bit in (0, 1):
                q = k[yi][bit]
                if q:
                    nxt[2 * index + bit] = p * q
        row = nxt
    return row
