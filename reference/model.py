"""The finite mixed-observability POMDP of Section II, with exact probabilities.

A problem P = <S, A, Z, D, O, R, b_0, gamma> has

* internal states X, fully observable, with allowed actions A(x) (non-empty)
  and deterministic dynamics x' = f_a(x);
* inference variables Y = (Y_1, ..., Y_n), each with a finite domain; the
  joint values y are numbered in lexicographic order (last variable fastest,
  as ``itertools.product``), and every kernel is indexed by that number;
* a Markov chain p(y' | y, a) and an observation model p(z' | y', a) over the
  joint Y (they depend on the action, not on x);
* a discount gamma in [0, 1] and an initial belief b_0 = (x_0, p(y)).

The reward is the mutual information of eq. (2) (module ``information``).
Every probability is a Fraction; construction validates ranges, sums and
supports, and a :class:`ProblemError` names the offending entry.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property
from typing import TypeGuard

from mabsense.reference.exact import ExactValueError, InfoNumber, as_fraction, entropy

__all__ = ["MAX_JOINT_STATES", "MOMDP", "Kernel", "ProblemError", "check_problem"]

#: A kernel row is a tuple of (column index, probability) with probability > 0.
Row = tuple[tuple[int, Fraction], ...]
#: A kernel: one row per source index (joint y, or joint y' for observations).
Kernel = tuple[Row, ...]

#: The exact reference refuses joint spaces larger than this (2^12).
MAX_JOINT_STATES = 4096


class ProblemError(ValueError):
    """A malformed problem; ``field`` names the offending entry."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


def _fraction(value: object, field: str) -> Fraction:
    try:
        return as_fraction(value, field)
    except ExactValueError as error:
        raise ProblemError(error.field, str(error).split(": ", 1)[1]) from None


def _probability(value: object, field: str) -> Fraction:
    p = _fraction(value, field)
    if not 0 <= p <= 1:
        raise ProblemError(field, f"probability {p} is outside [0, 1]")
    return p


def _is_sparse_row(raw: object) -> TypeGuard[tuple[tuple[object, object], ...]]:
    """A Row: a tuple of (index, probability) pairs, as kept by a Kernel."""
    return (
        isinstance(raw, tuple)
        and bool(raw)
        and all(isinstance(item, tuple) and len(item) == 2 for item in raw)
    )


def read_row(raw: object, width: int, field: str) -> Row:
    """Read one distribution exactly: dense sequence, {index: p} or a Row.

    The row must sum to exactly 1; zero entries are dropped.
    """
    if isinstance(raw, Mapping):
        items = list(raw.items())
    elif _is_sparse_row(raw):
        items = list(raw)
    elif isinstance(raw, Sequence) and not isinstance(raw, str | bytes):
        if len(raw) != width:
            raise ProblemError(field, f"has {len(raw)} entries, expected {width}")
        items = list(enumerate(raw))
    else:
        raise ProblemError(field, "expected a sequence or a mapping of probabilities")
    row: dict[int, Fraction] = {}
    for j, value in items:
        if isinstance(j, bool) or not isinstance(j, int) or not 0 <= j < width:
            raise ProblemError(field, f"index {j!r} is outside 0..{width - 1}")
        if j in row:
            raise ProblemError(field, f"index {j} is given twice")
        p = _probability(value, f"{field}[{j}]")
        if p:
            row[j] = p
    total = sum(row.values(), Fraction(0))
    if total != 1:
        raise ProblemError(field, f"sums to {total}, not 1")
    return tuple(sorted(row.items()))


def read_kernel(raw: object, rows: int, width: int, field: str) -> Kernel:
    """Read a row-stochastic kernel with ``rows`` rows over ``width`` columns."""
    if isinstance(raw, Mapping):
        if set(raw) != set(range(rows)):
            raise ProblemError(field, f"rows must be exactly 0..{rows - 1}")
        raw = [raw[i] for i in range(rows)]
    if not isinstance(raw, Sequence) or isinstance(raw, str | bytes) or len(raw) != rows:
        raise ProblemError(field, f"expected {rows} rows")
    return tuple(read_row(r, width, f"{field}[{i}]") for i, r in enumerate(raw))


@dataclass(frozen=True, eq=False)
class MOMDP:
    """A finite MOMDP (Section II).  Field order is the paper's.

    Attributes:
        states: the internal states X.
        actions: A(x) for every x, non-empty.
        successor: f_a(x) for every x and every a in A(x), keyed (x, a).
        domains: the domain of each inference variable Y_i.
        transition: p(y'|y, a) for every action in A-hat, a kernel over the
            joint index (dense rows, sparse {index: p} rows, or a Kernel).
        observations: the observation set Z.
        observation: p(z'|y', a) for every action, rows indexed by joint y',
            columns by the position of z' in ``observations``.
        discount: gamma in [0, 1].
        x0: the initial internal state.
        prior: the initial p(y) over the joint index.
        action_order: all actions A-hat in tie-break order (default: first
            seen over ``states`` then A(x)); exact ties between actions are
            broken in favour of the earliest.
        related: optional declared Y_a (variable indices) per action, used by
            the Property checkers (module ``theory``); inferred when absent.
        names: optional names of the inference variables.
    """

    states: tuple[Hashable, ...]
    actions: Mapping[Hashable, tuple[Hashable, ...]]
    successor: Mapping[tuple[Hashable, Hashable], Hashable]
    domains: tuple[tuple[Hashable, ...], ...]
    transition: Mapping[Hashable, Kernel]
    observations: tuple[Hashable, ...]
    observation: Mapping[Hashable, Kernel]
    discount: Fraction
    x0: Hashable
    prior: tuple[Fraction, ...]
    action_order: tuple[Hashable, ...] = ()
    related: Mapping[Hashable, frozenset[int]] | None = None
    names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        states = tuple(self.states)
        if not states:
            raise ProblemError("states", "X is empty")
        if len(set(states)) != len(states):
            raise ProblemError("states", "contains duplicates")
        set_("states", states)
        domains = tuple(tuple(d) for d in self.domains)
        if not domains:
            raise ProblemError("domains", "there are no inference variables")
        for i, d in enumerate(domains):
            if not d or len(set(d)) != len(d):
                raise ProblemError(f"domains[{i}]", "must be non-empty without duplicates")
        set_("domains", domains)
        size = 1
        for d in domains:
            size *= len(d)
        if size > MAX_JOINT_STATES:
            raise ProblemError(
                "domains",
                f"the joint space has {size} values; the exact reference handles "
                f"at most {MAX_JOINT_STATES}",
            )
        actions: dict[Hashable, tuple[Hashable, ...]] = {}
        successor: dict[tuple[Hashable, Hashable], Hashable] = {}
        seen: list[Hashable] = []
        for x in states:
            if x not in self.actions:
                raise ProblemError(f"actions[{x!r}]", "A(x) is missing")
            ax = tuple(self.actions[x])
            if not ax:
                raise ProblemError(f"actions[{x!r}]", "A(x) is empty")
            if len(set(ax)) != len(ax):
                raise ProblemError(f"actions[{x!r}]", "contains duplicates")
            for a in ax:
                if (x, a) not in self.successor:
                    raise ProblemError(f"successor[{x!r}, {a!r}]", "f_a(x) is missing")
                nxt = self.successor[(x, a)]
                if nxt not in set(states):
                    raise ProblemError(f"successor[{x!r}, {a!r}]", f"{nxt!r} is not in X")
                successor[(x, a)] = nxt
                if a not in seen:
                    seen.append(a)
            actions[x] = ax
        order = tuple(self.action_order) or tuple(seen)
        if set(order) != set(seen) or len(order) != len(seen):
            raise ProblemError("action_order", "must list every action of A-hat once")
        rank = {a: i for i, a in enumerate(order)}
        actions = {x: tuple(sorted(ax, key=rank.__getitem__)) for x, ax in actions.items()}
        set_("actions", actions)
        set_("successor", successor)
        set_("action_order", order)
        width_z = len(tuple(self.observations))
        if width_z == 0:
            raise ProblemError("observations", "Z is empty")
        set_("observations", tuple(self.observations))
        transition, observation = {}, {}
        for a in order:
            if a not in self.transition:
                raise ProblemError(f"transition[{a!r}]", "missing for an action of A-hat")
            if a not in self.observation:
                raise ProblemError(f"observation[{a!r}]", "missing for an action of A-hat")
            transition[a] = read_kernel(self.transition[a], size, size, f"transition[{a!r}]")
            observation[a] = read_kernel(self.observation[a], size, width_z, f"observation[{a!r}]")
        set_("transition", transition)
        set_("observation", observation)
        gamma = _fraction(self.discount, "discount")
        if not 0 <= gamma <= 1:
            raise ProblemError("discount", f"gamma = {gamma} is outside [0, 1]")
        set_("discount", gamma)
        if self.x0 not in actions:
            raise ProblemError("x0", f"{self.x0!r} is not in X")
        set_("prior", tuple(p for _, p in _dense(read_row(self.prior, size, "prior"), size)))
        if self.related is not None:
            related = {}
            for a, ys in self.related.items():
                if a not in rank:
                    raise ProblemError(f"related[{a!r}]", "is not an action")
                ys = frozenset(ys)
                if not ys <= set(range(len(domains))):
                    raise ProblemError(f"related[{a!r}]", "names an unknown variable")
                related[a] = ys
            set_("related", related)
        names = tuple(self.names) or tuple(f"Y{i + 1}" for i in range(len(domains)))
        if len(names) != len(domains):
            raise ProblemError("names", f"expected {len(domains)} names")
        set_("names", names)

    # -- derived views -------------------------------------------------------
    @cached_property
    def size(self) -> int:
        """|Y|, the number of joint values of the inference variables."""
        n = 1
        for d in self.domains:
            n *= len(d)
        return n

    @cached_property
    def joint_values(self) -> tuple[tuple[int, ...], ...]:
        """Joint index -> tuple of per-variable value positions."""
        return tuple(itertools.product(*(range(len(d)) for d in self.domains)))

    @cached_property
    def observation_noise(self) -> dict[Hashable, tuple[tuple[int, ...], tuple[InfoNumber, ...]]]:
        """H(Z' | y', a) for every action, grouped by distinct observation row.

        For each action: (group of each joint y', entropy of each group), so
        that sum_y' p(y') H(Z' | y', a) of eq. (2) needs one multiplication per
        distinct row rather than per y'.
        """
        out = {}
        for a, kernel in self.observation.items():
            groups: dict[Row, int] = {}
            index = tuple(groups.setdefault(row, len(groups)) for row in kernel)
            out[a] = (index, tuple(entropy([p for _, p in row]) for row in groups))
        return out

    @cached_property
    def integer_transition(
        self,
    ) -> dict[Hashable, tuple[int, tuple[tuple[tuple[int, int], ...], ...]]]:
        """p(y'|y, a) as (D, rows of (y', n)) with p = n / D (exact, for speed)."""
        return {a: _integer_kernel(k) for a, k in self.transition.items()}

    @cached_property
    def integer_observation(
        self,
    ) -> dict[Hashable, tuple[int, tuple[tuple[tuple[int, int], ...], ...]]]:
        """p(z'|y', a) as (D, rows of (z, n)) with p = n / D (exact, for speed)."""
        return {a: _integer_kernel(k) for a, k in self.observation.items()}

    def index(self, values: Sequence[int]) -> int:
        """Joint index of per-variable value positions (inverse of joint_values)."""
        i = 0
        for v, d in zip(values, self.domains, strict=True):
            i = i * len(d) + v
        return i


def _integer_kernel(kernel: Kernel) -> tuple[int, tuple[tuple[tuple[int, int], ...], ...]]:
    """A kernel over one common denominator D: entries n with p = n / D."""
    d = math.lcm(*(p.denominator for row in kernel for _, p in row))
    return d, tuple(
        tuple((j, p.numerator * (d // p.denominator)) for j, p in row) for row in kernel
    )


def _dense(row: Row, width: int) -> list[tuple[int, Fraction]]:
    probs = dict(row)
    return [(j, probs.get(j, Fraction(0))) for j in range(width)]


def check_problem(problem: MOMDP) -> None:
    """Re-validate a problem (exact sums and supports); raises ProblemError.

    Construction already validates; this is the public checker that tests and
    users call on a problem they built or transformed (like ``check_env``).
    """
    MOMDP(
        states=problem.states,
        actions=problem.actions,
        successor=problem.successor,
        domains=problem.domains,
        transition=problem.transition,
        observations=problem.observations,
        observation=problem.observation,
        discount=problem.discount,
        x0=problem.x0,
        prior=problem.prior,
        action_order=problem.action_order,
        related=problem.related,
        names=problem.names,
    )
