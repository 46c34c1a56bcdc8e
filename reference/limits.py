"""Size estimates in closed form, checked before any work starts.

Every estimate here is computed from the problem's description alone, in time
independent of the quantity it bounds (no tree is built, no number is factored,
nothing is allocated), and without recursion, so a horizon of 10^9 is refused in
microseconds instead of raising RecursionError or hanging.

Belief-tree nodes.  A full belief tree to depth T from internal state x0 has

    N(x, 0) = 1,   N(x, h) = 1 + sum_{a in A(x)} |Z| N(f_a(x), h - 1)

nodes (every action, every observation).  Memoisation and observations of
probability 0 make a real search smaller, so N is an upper bound.  It is
computed layer by layer over the internal states reachable from x0, saturating
at a cap: N(x0, h) >= 2^h when |Z| >= 2, so at most about log2(cap) layers are
ever computed (:func:`belief_tree_size`).  Above the cap, the message quotes the
lower bound N(x0, T) >= (|Z| a_min)^T, a_min = min |A(x)| over the reachable
states (every node above depth T has at least a_min |Z| children).  Checked by
tests/test_faults_limits.py::test_tree_size_matches_the_recursive_definition.

Digits of exact numbers.  The exact reference writes ln q of every observation
probability q = p(z' | b, a) through the prime factorisations of q's numerator
and denominator (reference/exact.py).  In a monitoring problem the belief stays a
product of per-cell marginals (the Corollary, eqs. 9-10), and p(z' | b, a)
depends on the marginal of the sensed cell a only, which depends on that cell's
own history only.  Write den(x) for the denominator of x, and for cell i

    P_i = lcm(den of b_0(y_i)),   C_i = lcm(den of the entries of w_i and r_i),
    O_i = lcm(den of the entries of cell i's likelihood p(z' | y'_i))

(for a binary cell: den(prior_i), the denominators of p01, p11 and lcm(den(q_minus),
den(q_plus)); the argument holds for n_i values and |Z| readings alike).

After d steps with n <= d observations of cell i, the unnormalised marginal
P(y_i, its observations) has denominator dividing P_i C_i^d O_i^n; an observation
probability at depth d is the ratio of two such numbers (d + 1 and d steps), so in
lowest terms its numerator and denominator are at most P_i C_i^(d+1) O_i^(n+1) <=
P_i C_i^T O_i^T (probabilities are <= 1, d < T).  Every integer factored at horizon T
therefore has at most

    D(T) = max_i floor(log10 P_i + T (log10 C_i + log10 O_i)) + 1

decimal digits (:func:`exact_digits`; the noise terms ln q_minus etc. are smaller).
This bounds digits, not time: sympy's factoring time depends on the second
largest prime factor, which digits only bound.  The limit MAX_DIGITS = 40 is set
from ``mabsense bench --fast faults``: sympy factors a product of two 20-digit
primes in about a second, and a product of two 22-digit primes is not done in
30 s; the issue's 7-decimal example has D = 34 at T = 2 (answered in seconds) and
D = 47 at T = 3 (38 s, by the issue, before this limit).  Re-measure once
reference/exact.py stops factoring.  tests/test_faults_limits.py::test_digits_bound_holds checks the
bound against every integer the reference factors on several instances (it is
attained on some).

Work and memory of the exact reference.  It builds the joint kernels p(y' | y, a)
of every action, K_a = prod_i (s_i0 + s_i1) entries for action a, where s_iv is
the number of next values of cell i's chain (w_i for i = a, else r_i) from value v
(2^(M+1) in Case 1, 4^M in Case 2 for binary cells), each a product of M Fractions;
then at each belief node it propagates the joint belief through one kernel per action.  So

    work = FRACTION_OPS * M * sum_a K_a + N * (max_a K_a + NODE_OPS)

integer operations (:func:`exact_work`, N the belief nodes), and the memory is
KERNEL_BYTES per kernel entry plus, per belief node, NODE_BYTES and prod_i n_i (2^M for
binary cells) entries of ENTRY_BYTES + DIGIT_BYTES * D (:func:`exact_memory`).  The
constants were fitted on ``mabsense exact`` runs (peak memory is checked by
tests/test_faults_limits.py::test_exact_memory_estimate_covers_a_run) and carry a margin;
MAX_WORK = 1e8 lets every instance of ``mabsense bench --exact`` run (the largest, 2x2
Case 2 at T = 4, is 3.6e7) and refuses a 3x3 Case 2 grid at T = 1
(5.4e8; it took minutes and 1.5 GB before this limit).  Both are compared with stated
limits (--max-work; --max-memory, else the smaller of DEFAULT_MEMORY and the
machine's available memory, ``mabsense.core.memory_limit``).

The error type, the memory limit and the formatting of counts and sizes are shared
with the fast half and live in mabsense/core.py; this module imports the domain only
inside the functions that read one, so its constants load without sympy (the
``mabsense`` parser reads them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING

from mabsense.core import LimitError, format_bytes, format_count, memory_limit

if TYPE_CHECKING:  # imported where used: the constants above load without sympy
    from mabsense.reference.domains import Monitoring
    from mabsense.reference.model import MOMDP

__all__ = [
    "MAX_DIGITS",
    "MAX_DIGITS_FACTORED",
    "MAX_WORK",
    "DigitsBound",
    "belief_tree_size",
    "check_digits",
    "check_exact",
    "check_exact_tree",
    "exact_digits",
    "exact_memory",
    "exact_tree_size",
    "exact_work",
    "kernel_entries",
    "monitoring_tree_size",
    "tree_log10_lower",
]

#: Integers of more digits than this can take minutes each to factor (module docstring).
MAX_DIGITS = 40
#: The same limit for the factored mode, which factors nothing (reference/exact.py
#: refines a coprime basis by gcds): the paper's 6 x 6 files (16-digit decimals)
#: reach D = 124 at T = 6, solved in seconds (``mabsense bench --fast factored``).
MAX_DIGITS_FACTORED = 1000
#: Integer operations of the exact reference above which it refuses (module docstring).
MAX_WORK = 10**8
#: Integer operations per Fraction product of the kernel construction, and per belief
#: node besides its kernel (entropies, values, memo tables).
FRACTION_OPS = 25
NODE_OPS = 3000
#: Bytes per joint kernel entry (the Fraction kernel and its integer copy): 1.5 GB
#: were measured for the 2.4e6 entries of a 3x3 Case 2 grid; with a margin.
KERNEL_BYTES = 1000
#: Bytes per joint-belief entry kept (a Fraction and its integers, the memo tables'
#: share), per digit of its integers, and per belief node besides its belief.
ENTRY_BYTES = 400
DIGIT_BYTES = 2
NODE_BYTES = 4000


def _reachable(x0: Hashable, successors: Callable[[Hashable], Sequence[Hashable]]) -> list:
    """The internal states reachable from x0 (x0 first), by breadth-first search."""
    seen, order = {x0}, [x0]
    for x in order:
        for y in successors(x):
            if y not in seen:
                seen.add(y)
                order.append(y)
    return order


def belief_tree_size(
    x0: Hashable,
    successors: Callable[[Hashable], Sequence[Hashable]],
    z: int,
    horizon: int,
    cap: int | None = None,
) -> int:
    """Belief nodes N(x0, T) of a full belief tree to depth ``horizon`` (module docstring).

    Every action leads to internal state ``successors(x)[i]`` and branches on all z
    observations.  Computed layer by layer (no recursion) over the reachable
    states; with ``cap``, the count saturates: the result is min(N, cap + 1), and
    at most min(T, log2(cap) + 2) layers are computed when z >= 2.
    """
    if horizon < 0:
        raise ValueError(f"horizon: must be >= 0, got {horizon}")
    states = _reachable(x0, successors)
    index = {x: i for i, x in enumerate(states)}
    moves = [[index[y] for y in successors(x)] for x in states]
    ceiling = None if cap is None else cap + 1
    layer = [1] * len(states)
    for _ in range(horizon):
        layer = [1 + z * sum(layer[j] for j in row) for row in moves]
        if ceiling is not None:
            layer = [min(n, ceiling) for n in layer]
            if layer[0] >= ceiling:  # N(x0, h) grows with h: it stays above the cap
                return ceiling
    return layer[0]


def tree_log10_lower(
    x0: Hashable, successors: Callable[[Hashable], Sequence[Hashable]], z: int, horizon: int
) -> float:
    """A lower bound on log10 N(x0, T): T log10(z a_min), a_min = min |A(x)| reachable."""
    a_min = min(len(successors(x)) for x in _reachable(x0, successors))
    return horizon * math.log10(max(z * a_min, 1))


def describe_tree(
    x0: Hashable,
    successors: Callable[[Hashable], Sequence[Hashable]],
    z: int,
    horizon: int,
    size: int,
    cap: int,
) -> str:
    """'about N' or, above the cap, 'more than cap (at least 10^X)', for a message."""
    if size <= cap:
        return f"about {format_count(size)}"
    lower = tree_log10_lower(x0, successors, z, horizon)
    if lower > math.log10(cap) + 1:
        return f"more than {format_count(cap)} (at least 10^{math.floor(lower)})"
    return f"more than {format_count(cap)}"


def exact_tree_size(problem: MOMDP, horizon: int, cap: int | None = None) -> int:
    """Belief nodes of the three belief trees ``mabsense exact`` builds.

    An upper bound (memoisation and zero-probability observations make the
    real count smaller): the tree of P from x_0, plus twice the tree of the
    universal relaxation (P_u and P_k share beliefs but not values), whose
    size is sum_{d <= T} B^d = (B^(T+1) - 1) / (B - 1), B = |A-hat| |Z|.
    With ``cap`` the result saturates at cap + 1 (no huge power is formed).
    """
    z = len(problem.observations)
    successors = lambda x: [problem.successor[(x, a)] for a in problem.actions[x]]  # noqa: E731
    tree = belief_tree_size(problem.x0, successors, z, horizon, cap)
    return _with_relaxed(tree, len(problem.action_order) * z, horizon, cap)


def monitoring_tree_size(spec: Monitoring, horizon: int, cap: int | None = None) -> int:
    """:func:`exact_tree_size` of ``spec.to_momdp()``, from the spec alone (the joint
    MOMDP is not built: internal states are cells, f_a(x) = a, |Z| readings)."""
    z = spec.observations
    tree = belief_tree_size(spec.x0, spec.actions, z, horizon, cap)
    return _with_relaxed(tree, z * spec.cells, horizon, cap)


def _with_relaxed(tree: int, branching: int, horizon: int, cap: int | None) -> int:
    if cap is not None and branching > 1 and horizon * math.log10(branching) > math.log10(cap):
        return cap + 1
    relaxed = horizon + 1 if branching == 1 else (branching ** (horizon + 1) - 1) // (branching - 1)
    total = tree + 2 * relaxed
    return total if cap is None else min(total, cap + 1)


def kernel_entries(spec: Monitoring) -> list[int]:
    """K_a for every action a: the entries of the joint kernel p(y' | y, a) (module docstring)."""
    moves = []
    for i in range(spec.cells):
        cell = spec.cell(i)
        moves.append(
            tuple(sum(1 for row in kernel for p in row if p) for kernel in (cell.sensed, cell.rest))
        )
    out = []
    for a in range(spec.cells):
        k = 1
        for i, (sensed, rest) in enumerate(moves):
            k *= sensed if i == a else rest
        out.append(k)
    return out


def exact_work(spec: Monitoring, nodes: int) -> int:
    """Integer operations of ``mabsense exact`` over ``nodes`` belief nodes (module docstring)."""
    entries = kernel_entries(spec)
    return FRACTION_OPS * spec.cells * sum(entries) + nodes * (max(entries) + NODE_OPS)


@dataclass(frozen=True)
class DigitsBound:
    """The digits bound D(T) of the module docstring, with its parts for a message.

    Attributes:
        digits: D(T), at most this many decimal digits in every integer factored.
        cell: the cell i attaining the maximum.
        prior: log10 P_i, chain: log10 C_i, noise: log10 O_i (decimal digits, as floats).
    """

    digits: int
    cell: int
    prior: float
    chain: float
    noise: float


def _den_log10(*values: Fraction) -> float:
    return math.log10(math.lcm(*(v.denominator for v in values)))


def exact_digits(spec: Monitoring, horizon: int) -> DigitsBound:
    """D(T): an upper bound on the decimal digits of every integer the exact reference
    factors at ``horizon`` (module docstring), from the denominators of the inputs."""
    best = None
    for i in range(spec.cells):
        cell = spec.cell(i)
        prior = _den_log10(*cell.prior)
        chain = _den_log10(*(v for k in (cell.sensed, cell.rest) for row in k for v in row))
        noise = _den_log10(*(v for row in cell.likelihood for v in row))
        log10 = prior + horizon * (chain + noise)
        digits = math.floor(log10 + 1e-9) + 1
        if best is None or digits > best.digits:
            best = DigitsBound(digits, i, prior, chain, noise)
    return best


def exact_memory(spec: Monitoring, nodes: int, digits: int) -> int:
    """Estimated peak bytes of ``mabsense exact`` over ``nodes`` belief nodes whose
    integers have up to ``digits`` digits (module docstring; an estimate with a margin)."""
    per_node = NODE_BYTES + spec.joint_size * (ENTRY_BYTES + DIGIT_BYTES * digits)
    return KERNEL_BYTES * sum(kernel_entries(spec)) + nodes * per_node


def check_exact_tree(spec: Monitoring, horizon: int, max_nodes: int, mode: str = "joint") -> int:
    """Refuse an instance whose estimated trees exceed ``max_nodes``; returns the estimate.

    ``mode`` "joint": the three trees the joint reference builds (V*'s and twice the
    universal relaxation's, :func:`monitoring_tree_size`); "factored": the tree of V*
    alone (the factored mode skips a relaxation that does not fit instead,
    reference/factored/limits.py).  Counted without recursion, saturating above
    ``max_nodes``.  Raises :class:`LimitError` naming --max-nodes.
    """
    z = spec.observations
    if mode == "joint":
        size = monitoring_tree_size(spec, horizon, cap=max_nodes)
    else:
        size = belief_tree_size(spec.x0, spec.actions, z, horizon, cap=max_nodes)
    if size > max_nodes:
        estimate = describe_tree(spec.x0, spec.actions, z, horizon, size, max_nodes)
        which = "" if mode == "joint" else " for V* (factored mode, closed-form estimate)"
        raise LimitError(
            "horizon",
            f"instance too large for the exact reference: {estimate} belief nodes{which} at "
            f"T={horizon} (limit {format_count(max_nodes)}; raise it with --max-nodes)",
        )
    return size


def check_digits(spec: Monitoring, horizon: int, max_digits: int, mode: str) -> DigitsBound:
    """Refuse an instance whose exact integers may exceed ``max_digits`` digits (D(T)).

    ``mode`` "joint": the joint reference factors integers with sympy, whose time
    grows fast with their size (MAX_DIGITS); "factored": the factored mode splits
    them over a coprime basis by gcds only, and digits cost polynomial time
    (MAX_DIGITS_FACTORED).  Returns the bound; raises :class:`LimitError`.
    """
    bound = exact_digits(spec, horizon)
    if bound.digits > max_digits:
        why = (
            f"factoring integers of over {max_digits} digits can take minutes"
            if mode == "joint"
            else f"exact arithmetic on integers of over {max_digits} digits is slow"
        )
        raise LimitError(
            "horizon",
            f"the exact numbers reach up to {format_count(bound.digits)} digits at T={horizon} "
            f"(cell {bound.cell}: {bound.prior:.0f} + T x ({bound.chain:.0f} + {bound.noise:.0f})"
            f" digits of denominators); {why} (raise --max-digits, or use shorter fractions)",
        )
    return bound


def check_exact(
    spec: Monitoring,
    horizon: int,
    *,
    max_nodes: int,
    max_digits: int = MAX_DIGITS,
    max_work: int = MAX_WORK,
    max_memory: int | None = None,
) -> None:
    """Refuse, before any work, an instance too large for ``mabsense exact``.

    Checks, in order and in closed form (the joint MOMDP is not built): the joint
    space and kernels (the limits of ``Monitoring.to_momdp``), the belief nodes of
    the trees (``max_nodes``), the digits of the integers factored (``max_digits``),
    the work (``max_work``) and the memory (``max_memory``, default
    ``mabsense.core.memory_limit``).  Raises :class:`LimitError` (or ``ProblemError`` for the
    joint space, as ``to_momdp`` would) stating the estimate, the limit and the
    option that raises it.
    """
    from mabsense.reference.domains import MAX_KERNEL_ENTRIES
    from mabsense.reference.model import MAX_JOINT_STATES

    joint = spec.joint_size
    if joint > MAX_JOINT_STATES:
        spec.to_momdp()  # raises its own "graph" error before building anything
    if sum(kernel_entries(spec)) > MAX_KERNEL_ENTRIES:
        raise LimitError(
            "graph",
            f"the joint transition kernels would hold {format_count(sum(kernel_entries(spec)))} "
            f"entries; the exact reference handles at most {MAX_KERNEL_ENTRIES} (use mabsense "
            "plan instead)",
        )
    size = check_exact_tree(spec, horizon, max_nodes)
    bound = check_digits(spec, horizon, max_digits, "joint")
    work = exact_work(spec, size)
    if work > max_work:
        raise LimitError(
            "horizon",
            f"about {format_count(work)} exact operations for {format_count(size)} belief nodes "
            f"and {joint} joint values at T={horizon} (limit {format_count(max_work)}, about a "
            "minute; raise it with --max-work)",
        )
    memory = exact_memory(spec, size, bound.digits)
    limit, stated = memory_limit(max_memory)
    if memory > limit:
        raise LimitError(
            "horizon",
            f"the exact reference would need about {format_bytes(memory)} for "
            f"{format_count(size)} belief nodes of {joint} joint values at T={horizon}; {stated}",
        )
