"""The "Monitoring reactive targets" domain of Section V, on a grid or a graph.

An agent stands on a cell x of an undirected graph with cells 0..M-1.  Its
actions are A(x) = {x} + N(x): action a moves it to cell a and senses Y_a, the
state of that cell.  Each Y_i is a Markov chain on n_i >= 2 values: it moves by
w_i when it is sensed (a = i) and by r_i otherwise, and the sensor reads z' in
Z, |Z| >= 2 the same for every cell, with likelihood p(z' | y'_a) of the sensed
cell after its transition (one n_a x |Z| matrix per cell).  Case 1 of Section VI
has r_i = identity (``unsensed="stationary"``); Case 2 has r_i = w_i
(``unsensed="same"``).  The grid is 4-connected with cells numbered row-major:
cell = row * width + column.

The paper's cells are binary, with one sensor for every cell (eq. 12):

    p(z' = 0 | y'_a = 0) = 1 - q_minus,     p(z' = 0 | y'_a = 1) = q_plus,

that is the likelihood [[1 - q_minus, q_minus], [q_plus, 1 - q_plus]] (row y',
column z'), and a chain is given by (p01, p11) = (P(0 -> 1), P(1 -> 1)).

Two forms, one model.  A :class:`Monitoring` holds its cells in one of two forms,
decided by what the cells are, never by how they were written:

* the *binary form* (``likelihood`` is None) when every cell has two values,
  |Z| = 2 and every cell has the same sensor: ``prior[i]`` = P(Y_i = 1),
  ``sensed[i]`` = (p01, p11), ``unsensed`` "stationary", "same" or (p01, p11)
  per cell, and (``q_minus``, ``q_plus``) of eq. (12);
* the *general form* otherwise: ``prior[i]`` a distribution over cell i's n_i
  values, ``sensed[i]`` and (unless "stationary"/"same") ``unsensed[i]``
  n_i x n_i row-stochastic matrices (row = value now, column = value next),
  ``likelihood[i]`` an n_i x |Z| matrix (row = value, column = observation),
  ``q_minus`` = ``q_plus`` = None.

A problem written in the general form whose cells are binary with one sensor is
stored in the binary form, so the two spellings of one problem are equal
(tests/test_domains.py ``test_binary_problem_in_general_form_is_the_binary_one``).
Code that works on any cell reads the general views: :attr:`Monitoring.states`,
:attr:`Monitoring.observations`, :meth:`Monitoring.cell` (a :class:`Cell`: prior,
w_i, r_i, likelihood as matrices, in either form).  Code that needs the binary
fields checks :attr:`Monitoring.is_binary` or calls :meth:`Monitoring.require_binary`,
which raises one clear line naming what is not binary.

:class:`Monitoring` is the problem description shared by reference/ (through
:meth:`Monitoring.to_momdp`, the joint exact MOMDP, and the factored models built
on :meth:`Monitoring.cell`) and fast/ (which builds its factored float arrays
from the binary fields).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property
from typing import cast

import networkx as nx

from mabsense.reference.exact import as_fraction
from mabsense.reference.model import MAX_JOINT_STATES, MOMDP, ProblemError

__all__ = [
    "MAX_KERNEL_ENTRIES",
    "Cell",
    "Chain",
    "Distribution",
    "Matrix",
    "Monitoring",
    "chain_kernel",
    "grid_graph",
]

#: The exact reference refuses instances whose joint kernels hold more entries.
MAX_KERNEL_ENTRIES = 1 << 22

#: A two-state Markov chain (p01, p11).
Chain = tuple[Fraction, Fraction]
#: A distribution over a cell's values.
Distribution = tuple[Fraction, ...]
#: A row-stochastic matrix, rows of Fractions.
Matrix = tuple[tuple[Fraction, ...], ...]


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


def _identity(n: int) -> Matrix:
    return tuple(tuple(Fraction(int(i == j)) for j in range(n)) for i in range(n))


@dataclass(frozen=True)
class Cell:
    """One cell's exact model in the general form (either form of :class:`Monitoring`).

    Attributes:
        prior: b_0(y_i), a distribution over the cell's n values.
        sensed: w_i (n x n), the chain when the cell is sensed; row y, column y'.
        rest: r_i (n x n), the chain when another cell is sensed.
        likelihood: p(z' | y'_i) (n x |Z|) when the cell is sensed; row y', column z'.
    """

    prior: Distribution
    sensed: Matrix
    rest: Matrix
    likelihood: Matrix

    @property
    def size(self) -> int:
        """n, the number of values of the cell."""
        return len(self.prior)

    @property
    def observations(self) -> int:
        """|Z|."""
        return len(self.likelihood[0])


@dataclass(frozen=True)
class Monitoring:
    """A monitoring problem instance, exactly (Section V; module docstring for the forms).

    Attributes:
        neighbors: N(i) for every cell i, sorted; cells are 0..M-1.
        x0: the agent's initial cell.
        prior: per cell, P(Y_i = 1) (binary form) or a distribution over its values.
        sensed: per cell, w_i = (p01, p11) (binary form) or an n_i x n_i matrix.
        unsensed: ``"stationary"`` (r_i = identity, Case 1), ``"same"``
            (r_i = w_i, Case 2), or r_i per cell in the form of ``sensed``.
        q_minus: false-negative probability of eq. (12); None in the general form.
        q_plus: false-positive probability of eq. (12); None in the general form.
        gamma: the discount factor.
        grid: (width, height) when the graph is a grid, else None.
        likelihood: None (binary form) or, per cell, p(z' | y'_i) as an n_i x |Z|
            matrix (general form).
    """

    neighbors: tuple[tuple[int, ...], ...]
    x0: int
    prior: tuple[Fraction, ...] | tuple[Distribution, ...]
    sensed: tuple[Chain, ...] | tuple[Matrix, ...]
    unsensed: str | tuple[Chain, ...] | tuple[Matrix, ...]
    q_minus: Fraction | None
    q_plus: Fraction | None
    gamma: Fraction
    grid: tuple[int, int] | None = None
    likelihood: tuple[Matrix, ...] | None = None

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
        if self.likelihood is None:
            self._check_binary()
        else:
            self._check_general()
            binary = self._binary_fields()
            if binary is not None:
                for name, value in binary.items():
                    object.__setattr__(self, name, value)

    def _check_binary(self) -> None:
        numbers = [(f"prior[{i}]", p) for i, p in enumerate(self.prior)]
        chains = [("sensed", self.sensed)]
        if not isinstance(self.unsensed, str):
            chains.append(("unsensed", self.unsensed))
        for name, cs in chains:
            for i, chain in enumerate(cs):
                if not isinstance(chain, tuple) or len(chain) != 2:
                    raise ProblemError(f"{name}[{i}]", "expected a chain (p01, p11)")
                p01, p11 = chain
                numbers += [(f"{name}[{i}].p01", p01), (f"{name}[{i}].p11", p11)]
        numbers += [("q_minus", self.q_minus), ("q_plus", self.q_plus), ("gamma", self.gamma)]
        for name, value in numbers:
            _check_probability(name, value)

    def _check_general(self) -> None:
        if self.q_minus is not None or self.q_plus is not None:
            raise ProblemError("q_minus", "the general form gives the sensor as likelihood")
        m = len(self.neighbors)
        if not isinstance(self.likelihood, tuple) or len(self.likelihood) != m:
            raise ProblemError("likelihood", f"expected {m} matrices, one per cell")
        _check_probability("gamma", self.gamma)
        sizes = []
        for i, p in enumerate(self.prior):
            if not isinstance(p, tuple) or len(p) < 2:
                raise ProblemError(f"prior[{i}]", "expected a distribution over n_i >= 2 values")
            _check_row(f"prior[{i}]", p, len(p))
            sizes.append(len(p))
        kernels = [("sensed", self.sensed)]
        if not isinstance(self.unsensed, str):
            kernels.append(("unsensed", self.unsensed))
        for name, ks in kernels:
            for i, k in enumerate(ks):
                _check_matrix(f"{name}[{i}]", k, sizes[i], sizes[i])
        width = None
        for i, k in enumerate(self.likelihood):
            if width is None:
                if not isinstance(k, tuple) or not k or not isinstance(k[0], tuple):
                    raise ProblemError(f"likelihood[{i}]", "expected an n_i x |Z| matrix")
                width = len(k[0])
                if width < 2:
                    raise ProblemError(f"likelihood[{i}]", f"|Z| = {width}; a sensor needs >= 2")
            _check_matrix(f"likelihood[{i}]", k, sizes[i], width)

    def _binary_fields(self) -> dict | None:
        """The binary-form fields of a general-form problem whose cells are binary with
        one sensor for every cell, else None (module docstring)."""
        like = self._likelihoods
        if any(len(p) != 2 for p in self._general_prior) or len(like[0][0]) != 2:
            return None
        if any(k != like[0] for k in like):
            return None
        chain = lambda k: (k[0][1], k[1][1])  # noqa: E731
        unsensed = self.unsensed
        return {
            "prior": tuple(p[1] for p in self._general_prior),
            "sensed": tuple(chain(k) for k in self.sensed),
            "unsensed": unsensed if isinstance(unsensed, str) else tuple(map(chain, unsensed)),
            "q_minus": like[0][0][1],
            "q_plus": like[0][1][0],
            "likelihood": None,
        }

    # -- constructors ----------------------------------------------------------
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
        """A binary problem from a networkx graph with nodes 0..M-1; numbers read exactly.

        ``prior`` gives P(Y_i = 1) per cell, ``sensed`` (and ``unsensed`` unless a
        string) (p01, p11) per cell, (``q_minus``, ``q_plus``) the sensor of eq. (12).
        """
        neighbors = _neighbors(graph)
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

    @classmethod
    def general(
        cls,
        graph: nx.Graph,
        *,
        x0: int,
        prior,
        sensed,
        likelihood,
        unsensed="stationary",
        gamma=Fraction(19, 20),
        grid: tuple[int, int] | None = None,
    ) -> Monitoring:
        """A problem with n-state cells and a |Z|-ary sensor, from a networkx graph.

        ``prior`` is one distribution for every cell or one per cell (n_i = its
        length); ``sensed``, ``likelihood`` and (unless "stationary" or "same")
        ``unsensed`` are one matrix for every cell or one per cell.  Numbers are read
        exactly (``exact.as_fraction``).  A binary problem with one sensor comes back
        in the binary form (module docstring).
        """
        neighbors = _neighbors(graph)
        m = len(neighbors)
        priors = tuple(
            tuple(as_fraction(v, f"prior[{i}][{j}]") for j, v in enumerate(p))
            for i, p in enumerate(_per_cell(prior, m, 1, "prior"))
        )
        return cls(
            neighbors=neighbors,
            x0=x0,
            prior=priors,
            sensed=_matrices(sensed, m, "sensed"),
            unsensed=unsensed if isinstance(unsensed, str) else _matrices(unsensed, m, "unsensed"),
            q_minus=None,
            q_plus=None,
            gamma=as_fraction(gamma, "gamma"),
            grid=grid,
            likelihood=_matrices(likelihood, m, "likelihood"),
        )

    # -- views ---------------------------------------------------------------
    @property
    def cells(self) -> int:
        """M, the number of cells."""
        return len(self.neighbors)

    @property
    def is_binary(self) -> bool:
        """Binary cells with one sensor of eq. (12) for every cell (the binary form)."""
        return self.likelihood is None

    # The fields hold one form or the other; these typed views read a field where its form
    # is known (a type checker cannot narrow the union from ``is_binary``).
    @property
    def _binary_prior(self) -> tuple[Fraction, ...]:
        return cast("tuple[Fraction, ...]", self.prior)

    @property
    def _general_prior(self) -> tuple[Distribution, ...]:
        return cast("tuple[Distribution, ...]", self.prior)

    @property
    def _likelihoods(self) -> tuple[Matrix, ...]:
        return cast("tuple[Matrix, ...]", self.likelihood)

    @property
    def states(self) -> tuple[int, ...]:
        """n_i, the number of values of Y_i, for every cell."""
        if self.is_binary:
            return (2,) * self.cells
        return tuple(len(p) for p in self._general_prior)

    @property
    def observations(self) -> int:
        """|Z|, the number of sensor readings (the same for every cell)."""
        return 2 if self.is_binary else len(self._likelihoods[0][0])

    @property
    def joint_size(self) -> int:
        """prod_i n_i, the number of joint values of Y."""
        return math.prod(self.states)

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

    def cell(self, i: int) -> Cell:
        """Cell i's prior, w_i, r_i and likelihood as matrices (either form)."""
        return self._cells[i]

    @cached_property
    def _cells(self) -> tuple[Cell, ...]:
        if self.is_binary:
            like = (self.observation_row(0), self.observation_row(1))
            return tuple(
                Cell(
                    prior=(1 - self._binary_prior[i], self._binary_prior[i]),
                    sensed=chain_kernel(cast(Chain, self.sensed[i])),
                    rest=chain_kernel(cast(Chain, self.rest_chain(i))),
                    likelihood=like,
                )
                for i in range(self.cells)
            )
        return tuple(
            Cell(
                prior=self._general_prior[i],
                sensed=cast(Matrix, self.sensed[i]),
                rest=cast(Matrix, self.rest_chain(i)),
                likelihood=self._likelihoods[i],
            )
            for i in range(self.cells)
        )

    def rest_chain(self, i: int) -> Chain | Matrix:
        """r_i, the chain of cell i when it is not sensed, in the form of ``sensed``:
        (p01, p11) in the binary form, an n_i x n_i matrix in the general form."""
        if self.unsensed == "stationary":
            return (Fraction(0), Fraction(1)) if self.is_binary else _identity(self.states[i])
        if self.unsensed == "same":
            return self.sensed[i]
        return cast("tuple[Chain | Matrix, ...]", self.unsensed)[i]

    def observation_row(self, y: int, cell: int | None = None) -> tuple[Fraction, ...]:
        """(p(z' = z | y'_a = y) for z in Z): eq. (12) in the binary form, else row y of
        the sensed cell's likelihood (``cell`` may be omitted when every cell has the
        same sensor)."""
        if self.is_binary:
            q_minus, q_plus = cast(Fraction, self.q_minus), cast(Fraction, self.q_plus)
            p0 = 1 - q_minus if y == 0 else q_plus
            return (p0, 1 - p0)
        if cell is None:
            if any(k != self._likelihoods[0] for k in self._likelihoods):
                raise ProblemError("likelihood", "the cells have different sensors; name the cell")
            cell = 0
        return self._likelihoods[cell][y]

    def binary_obstacle(self) -> tuple[str, str] | None:
        """None for a binary problem, else (field, what is not binary) for a message."""
        if self.is_binary:
            return None
        for i, n in enumerate(self.states):
            if n != 2:
                return "states", f"n = {n} in cell {i}"
        if self.observations != 2:
            return "sensor.likelihood", f"|Z| = {self.observations}"
        like = self._likelihoods
        first = next(i for i, k in enumerate(like) if k != like[0])
        return "sensor.likelihood", f"cells 0 and {first} have different sensors"

    def require_binary(self, user: str, instead: str) -> None:
        """Raise one line (a ``ProblemError`` naming the field) unless the problem is binary.

        ``user`` is who needs binary cells ("the fast planners"), ``instead`` what to use
        instead; e.g. "states: the fast planners take binary cells with one sensor of
        eq. (12) only (n = 3 in cell 0); use mabsense exact / certify".
        """
        obstacle = self.binary_obstacle()
        if obstacle is not None:
            field, what = obstacle
            raise ProblemError(
                field,
                f"{user} take binary cells with one sensor of eq. (12) only ({what}); {instead}",
            )

    def with_x0(self, x0: int) -> Monitoring:
        """The same instance with another initial cell."""
        return dataclasses.replace(self, x0=x0)

    def with_prior(self, prior: Sequence) -> Monitoring:
        """The same instance with another initial belief: one distribution per cell (any
        form), or P(Y_i = 1) per cell in the binary form; exact numbers."""
        if len(prior) != self.cells:
            raise ProblemError("prior", f"expected {self.cells} entries, one per cell")
        dists = []
        for i, p in enumerate(prior):
            if isinstance(p, Sequence):
                dists.append(tuple(as_fraction(v, f"prior[{i}][{j}]") for j, v in enumerate(p)))
            elif self.is_binary:
                q = as_fraction(p, f"prior[{i}]")
                dists.append((1 - q, q))
            else:
                raise ProblemError(f"prior[{i}]", "expected a distribution over the cell's values")
        if self.is_binary:
            for i, d in enumerate(dists):
                if len(d) != 2:
                    raise ProblemError(f"prior[{i}]", "expected 2 probabilities (a binary cell)")
                _check_row(f"prior[{i}]", d, 2)
            return dataclasses.replace(self, prior=tuple(d[1] for d in dists))
        return dataclasses.replace(self, prior=tuple(dists))

    def to_momdp(self) -> MOMDP:
        """The joint exact MOMDP of this instance (Y over prod_i n_i values, |Z| observations).

        Joint values are numbered lexicographically, cell 0 slowest (as ``model.MOMDP``).
        """
        m, size = self.cells, self.joint_size
        if size > MAX_JOINT_STATES:
            counted = f"2^{m}" if self.is_binary else str(size)
            raise ProblemError(
                "graph",
                f"{m} cells give {counted} joint values; the exact reference handles at "
                f"most {MAX_JOINT_STATES}" + (" (12 cells)" if self.is_binary else " joint values"),
            )
        cells = [self.cell(i) for i in range(m)]
        entries = m * size
        for c in cells:
            entries *= max(_support(c.sensed), _support(c.rest))
        if entries > MAX_KERNEL_ENTRIES:
            raise ProblemError(
                "graph",
                f"the joint transition kernels would hold about {entries} entries; the "
                f"exact reference handles at most {MAX_KERNEL_ENTRIES} (use fast/ instead)",
            )
        joint = list(_joint_values(self.states))
        transition, observation = {}, {}
        for a in range(m):
            kernels = [c.sensed if i == a else c.rest for i, c in enumerate(cells)]
            transition[a] = [_product_row(kernels, y) for y in joint]
            observation[a] = [cells[a].likelihood[y[a]] for y in joint]
        prior = []
        for y in joint:
            p = Fraction(1)
            for c, yi in zip(cells, y, strict=True):
                p *= c.prior[yi]
            prior.append(p)
        return MOMDP(
            states=tuple(range(m)),
            actions={x: self.actions(x) for x in range(m)},
            successor={(x, a): a for x in range(m) for a in self.actions(x)},
            domains=tuple(tuple(range(n)) for n in self.states),
            transition=transition,
            observations=tuple(range(self.observations)),
            observation=observation,
            discount=self.gamma,
            x0=self.x0,
            prior=tuple(prior),
            action_order=tuple(range(m)),
            related={a: frozenset({a}) for a in range(m)},
            names=tuple(f"Y{i}" for i in range(m)),
        )


def _check_probability(name: str, value: object) -> None:
    if not isinstance(value, Fraction):
        raise ProblemError(name, f"expected a Fraction, got {value!r}")
    if not 0 <= value <= 1:
        raise ProblemError(name, f"{value} is outside [0, 1]")


def _check_row(name: str, row: object, width: int) -> None:
    if not isinstance(row, tuple) or len(row) != width:
        raise ProblemError(name, f"expected {width} probabilities")
    for j, p in enumerate(row):
        _check_probability(f"{name}[{j}]", p)
    total = sum(row, Fraction(0))
    if total != 1:
        raise ProblemError(name, f"sums to {total}, not 1")


def _check_matrix(name: str, matrix: object, rows: int, width: int) -> None:
    if not isinstance(matrix, tuple) or len(matrix) != rows:
        raise ProblemError(name, f"expected {rows} rows (one per value of the cell)")
    for y, row in enumerate(matrix):
        _check_row(f"{name}[{y}]", row, width)


def _neighbors(graph: nx.Graph) -> tuple[tuple[int, ...], ...]:
    m = graph.number_of_nodes()
    if set(graph.nodes) != set(range(m)):
        raise ProblemError("graph", "nodes must be the integers 0..M-1")
    return tuple(tuple(sorted(graph.neighbors(i))) for i in range(m))


def _depth(value: object) -> int:
    """How many sequences are nested at the start of ``value`` (a number: 0)."""
    d = 0
    while isinstance(value, Sequence) and not isinstance(value, str) and value:
        value, d = value[0], d + 1
    return d


def _per_cell(value: object, m: int, depth: int, name: str) -> list:
    """``value`` for every cell: one item of ``depth`` nested sequences, or a list of m."""
    if _depth(value) == depth:
        return [value] * m
    if _depth(value) != depth + 1 or len(cast(Sequence, value)) != m:
        raise ProblemError(name, f"expected one entry for every cell or a list of {m}")
    return list(cast(Sequence, value))


def _matrices(value: object, m: int, name: str) -> tuple[Matrix, ...]:
    return tuple(
        tuple(
            tuple(as_fraction(v, f"{name}[{i}][{y}][{j}]") for j, v in enumerate(row))
            for y, row in enumerate(k)
        )
        for i, k in enumerate(_per_cell(value, m, 2, name))
    )


def _support(kernel: Matrix) -> int:
    """The number of next values a chain reaches from some value, at most (its widest
    set of columns with a positive entry)."""
    return len({j for row in kernel for j, p in enumerate(row) if p})


def _joint_values(states: tuple[int, ...]):
    """Joint values in lexicographic order, cell 0 slowest."""
    import itertools

    return itertools.product(*(range(n) for n in states))


def _product_row(kernels: Sequence[Matrix], y: tuple[int, ...]) -> dict[int, Fraction]:
    """Row y of the product kernel prod_i K_i(y'_i | y_i), sparse (mixed-radix index)."""
    row: dict[int, Fraction] = {0: Fraction(1)}
    for k, yi in zip(kernels, y, strict=True):
        n = len(k)
        nxt: dict[int, Fraction] = {}
        for index, p in row.items():
            for v, q in enumerate(k[yi]):
                if q:
                    nxt[n * index + v] = p * q
        row = nxt
    return row
