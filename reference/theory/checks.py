"""Exact checks of Section V: Properties 1-3, the factored prior, Corollary 1, Proposition 1.

Every check returns a :class:`Check`: its name, and one :class:`Failure` per
(condition, action, variables) that fails, carrying the action, the variables,
the joint value where it fails and the two exact quantities that differ.  All
arithmetic is exact (Fractions; information numbers compared by coefficients).

Equation numbers are the paper's as typeset (its LaTeX numbers every
``equation``): Property 2 is eq. (7) ``eq:dyn``, Property 3 eq. (8)
``eq:obs``, the Corollary's posterior separation eq. (9)
``eq:posterior_separation`` and its MI separation eq. (10)
``eq:mi_separation``.  Issue 2 calls the last two "eq. (8)" and "eq. (9)".

The sets Y_a.  A check uses ``related`` when given, else ``problem.related``,
else the inferred sets (:func:`infer_related`): Y_a = the variables that can
move under a (some y -> y' of positive probability changes them) together
with the variables the observation under a depends on.  With the inferred
sets, Property 2's stationarity and Property 3 hold by construction and the
checks test the rest (product form, disjointness, non-emptiness).

"Depends on".  A function f of the joint value depends on variable i when two
joint values that differ only in Y_i have different f.  On a product domain,
f is then a function of exactly the variables it depends on, so "depends on y
only through y_S" is decided by looking at single-variable changes.

Blocks.  Eq. (9) and the factored prior are products over the blocks Y_a
"plus one block of the remaining variables".  When the Y_a overlap (Property 1
fails) such a product is not a distribution; :func:`blocks` then merges
overlapping sets (the connected components of the overlap graph), which is
the partition into Y_a whenever Property 1 holds.

Tests: tests/test_theory.py (hand-built instances), proofs_check/
test_properties.py, test_corollary.py, test_corollary_sympy.py and
test_mab_requirements.py.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction

from mabsense.core import check_horizon
from mabsense.reference.belief import Belief, initial_belief, predict, successors
from mabsense.reference.exact import InfoNumber
from mabsense.reference.information import entropy, mutual_information
from mabsense.reference.model import MOMDP
from mabsense.reference.relaxations import relaxed_belief, universal_relaxation

__all__ = [
    "REQUIREMENTS",
    "Check",
    "Failure",
    "arm_information",
    "blocks",
    "check_factored_prior",
    "check_mab_requirements",
    "check_mi_separation",
    "check_posterior_separation",
    "check_property1",
    "check_property2",
    "check_property3",
    "conditionally_independent",
    "infer_related",
    "marginal",
    "related_sets",
]

Value = Fraction | InfoNumber
Related = Mapping[Hashable, Iterable[int]]
#: One step of a history: (action, observation).
Step = tuple[Hashable, Hashable]


@dataclass(frozen=True)
class Failure:
    """One place where a condition fails.

    Attributes:
        condition: the condition that fails (e.g. "stationary outside Y_a").
        action: the action a concerned, or None.
        variables: the indices of the variables concerned; for "depends
            only on Y_a" conditions, the variable outside Y_a depended on.
        value: the joint value (per-variable positions, as
            ``MOMDP.joint_values``) of y or y' where it fails, or None.
        other: a second joint value, when the failure compares two of them.
        expected: what the condition requires there.
        found: what the problem gives there.
        message: the whole statement, with variables and values by name.
    """

    condition: str
    action: Hashable | None
    variables: tuple[int, ...]
    value: tuple[int, ...] | None
    other: tuple[int, ...] | None
    expected: Value | None
    found: Value | None
    message: str

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class Check:
    """The verdict of one check: ``holds`` when there is no failure.

    ``failures`` keeps the first witness of each (condition, action,
    variables); the checks visit joint values in index order and beliefs in
    breadth-first order, so the witness is the smallest one found.
    """

    name: str
    failures: tuple[Failure, ...] = ()

    @property
    def holds(self) -> bool:
        """True when the condition holds everywhere it was checked."""
        return not self.failures

    @property
    def messages(self) -> tuple[str, ...]:
        """The failure messages, in order."""
        return tuple(f.message for f in self.failures)

    def __str__(self) -> str:
        if self.holds:
            return f"{self.name}: holds"
        return "\n  - ".join([f"{self.name}: fails", *self.messages])


def _check(name: str, failures: Iterable[Failure]) -> Check:
    """A Check keeping the first failure of each (condition, action, variables)."""
    first: dict[tuple, Failure] = {}
    for f in failures:
        first.setdefault((f.condition, f.action, f.variables), f)
    return Check(name, tuple(first.values()))


# -- rendering -----------------------------------------------------------------
def _names(problem: MOMDP, variables: Iterable[int]) -> str:
    return "{" + ", ".join(problem.names[i] for i in sorted(variables)) + "}"


def _assignment(
    problem: MOMDP, variables: Sequence[int], key: Sequence[int], prime: str = ""
) -> str:
    """'(Y1=0, Y2=1)': the values at positions ``key`` of ``variables``."""
    parts = (
        f"{problem.names[i]}{prime}={problem.domains[i][v]!r}"
        for i, v in zip(variables, key, strict=True)
    )
    return "(" + ", ".join(parts) + ")"


def _joint(problem: MOMDP, j: int, prime: str = "") -> str:
    """The joint value of index j, every variable by name."""
    return _assignment(problem, range(len(problem.domains)), problem.joint_values[j], prime)


def _history(steps: Sequence[Step]) -> str:
    if not steps:
        return "at b"
    return "after " + ", ".join(f"(a={a!r}, z'={z!r})" for a, z in steps)


def _failure(
    problem: MOMDP,
    condition: str,
    text: str,
    *,
    action: Hashable | None = None,
    variables: Sequence[int] = (),
    value: int | None = None,
    other: int | None = None,
    expected: Value | None = None,
    found: Value | None = None,
) -> Failure:
    """A Failure with message '<condition>: a=<action>: <text>'."""
    head = condition if action is None else f"{condition}: a={action!r}"
    values = problem.joint_values
    return Failure(
        condition=condition,
        action=action,
        variables=tuple(variables),
        value=None if value is None else values[value],
        other=None if other is None else values[other],
        expected=expected,
        found=found,
        message=f"{head}: {text}",
    )


# -- joint-index helpers ---------------------------------------------------------
#: A sparse distribution: sorted (outcome, probability) pairs, zeros omitted.
Distribution = tuple[tuple[Hashable, Fraction], ...]


def _strides(problem: MOMDP) -> tuple[int, ...]:
    """stride_i with joint index = sum_i position_i * stride_i (last variable fastest)."""
    out, s = [], 1
    for d in reversed(problem.domains):
        out.append(s)
        s *= len(d)
    return tuple(reversed(out))


def _first_dependence(
    problem: MOMDP, f: Callable[[int], object], variable: int
) -> tuple[int, int] | None:
    """Two joint indices differing only in ``variable`` with different f, or None."""
    stride = _strides(problem)[variable]
    for j, values in enumerate(problem.joint_values):
        if values[variable] == 0:
            base = f(j)
            for v in range(1, len(problem.domains[variable])):
                if f(j + v * stride) != base:
                    return j, j + v * stride
    return None


def _key(values: Sequence[int], variables: Sequence[int]) -> tuple[int, ...]:
    return tuple(values[i] for i in variables)


def marginal(
    problem: MOMDP, p: Sequence[Fraction], variables: Iterable[int]
) -> dict[tuple[int, ...], Fraction]:
    """p(y_S) for S = ``variables``, keyed by the positions of y_S (S sorted); zeros omitted."""
    s = sorted(variables)
    out: dict[tuple[int, ...], Fraction] = {}
    for q, values in zip(p, problem.joint_values, strict=True):
        if q:
            k = _key(values, s)
            out[k] = out.get(k, Fraction(0)) + q
    return out


def _row_marginal(
    problem: MOMDP, row: Iterable[tuple[int, Fraction]], variables: Sequence[int]
) -> Distribution:
    """The marginal of a sparse kernel row over ``variables`` (sorted)."""
    out: dict[tuple[int, ...], Fraction] = {}
    for j, q in row:
        k = _key(problem.joint_values[j], variables)
        out[k] = out.get(k, Fraction(0)) + q
    return tuple(sorted(out.items()))


def _dependence_failures(
    problem: MOMDP,
    condition: str,
    action: Hashable,
    f: Callable[[int], Distribution],
    describe: Callable[[Hashable], str],
    allowed: frozenset[int],
    prime: str,
) -> Iterable[Failure]:
    """One Failure per variable outside ``allowed`` that the distribution f(y) depends on.

    The failure names the variable, the two joint values that differ only in
    it, an outcome and its two probabilities there.
    """
    zero = Fraction(0)
    for i in range(len(problem.domains)):
        witness = None if i in allowed else _first_dependence(problem, f, i)
        if witness is not None:
            j, k = witness
            a, b = dict(f(j)), dict(f(k))
            outcome = min(e for e in a.keys() | b.keys() if a.get(e, zero) != b.get(e, zero))
            pa, pb = a.get(outcome, zero), b.get(outcome, zero)
            text = (
                f"depends on {problem.names[i]}, outside Y_a: P({describe(outcome)}) is {pa} "
                f"at {_joint(problem, j, prime)} but {pb} at {_joint(problem, k, prime)}"
            )
            yield _failure(
                problem,
                condition,
                text,
                action=action,
                variables=(i,),
                value=j,
                other=k,
                expected=pa,
                found=pb,
            )


# -- the sets Y_a and the blocks -------------------------------------------------
def _moving(problem: MOMDP, action: Hashable) -> set[int]:
    """The variables some transition of positive probability under ``action`` changes."""
    values = problem.joint_values
    return {
        i
        for y, row in enumerate(problem.transition[action])
        for j, _ in row
        for i in range(len(problem.domains))
        if values[j][i] != values[y][i]
    }


def _observed(problem: MOMDP, action: Hashable) -> set[int]:
    """The variables that p(z' | y', a) depends on."""
    rows = problem.observation[action]
    n = len(problem.domains)
    return {i for i in range(n) if _first_dependence(problem, rows.__getitem__, i) is not None}


def infer_related(problem: MOMDP) -> dict[Hashable, frozenset[int]]:
    """Y_a inferred from the model: the variables that move under a or that z' | a depends on.

    Checked by tests/test_theory.py (``test_inference_*``) and
    proofs_check/test_properties.py (``test_inferred_sets_*``).
    """
    return {a: frozenset(_moving(problem, a) | _observed(problem, a)) for a in problem.action_order}


def related_sets(problem: MOMDP, related: Related | None = None) -> dict[Hashable, frozenset[int]]:
    """Y_a for every action: ``related``, else ``problem.related``, else :func:`infer_related`."""
    given = problem.related if related is None else related
    if given is None:
        return infer_related(problem)
    missing = [a for a in problem.action_order if a not in given]
    if missing:
        raise ValueError(f"related: no Y_a for the actions {missing!r}")
    out = {a: frozenset(given[a]) for a in problem.action_order}
    n = len(problem.domains)
    for a, ys in out.items():
        if not ys <= set(range(n)):
            raise ValueError(f"related[{a!r}] names a variable outside 0..{n - 1}")
    return out


def blocks(problem: MOMDP, related: Related | None = None) -> tuple[frozenset[int], ...]:
    """The partition of Y into the Y_a (overlapping ones merged) plus the remaining variables.

    Under Property 1 the blocks are exactly the distinct Y_a and, when some
    variable is in no Y_a, one block of those variables.  Ordered by their
    smallest variable.
    """
    merged: list[set[int]] = []
    for ys in related_sets(problem, related).values():
        group = set(ys)
        for other in [m for m in merged if m & group]:
            group |= other
            merged.remove(other)
        if group:
            merged.append(group)
    rest = set(range(len(problem.domains))).difference(*merged)
    parts = [*merged, rest] if rest else merged
    return tuple(sorted((frozenset(b) for b in parts), key=min))


def _product_of_marginals(
    problem: MOMDP, p: Sequence[Fraction], parts: Sequence[frozenset[int]]
) -> tuple[Fraction, ...]:
    """prod_B p(y_B) over the blocks B, for every joint value y."""
    ordered = [sorted(b) for b in parts]
    margins = [marginal(problem, p, b) for b in ordered]
    zero = Fraction(0)
    return tuple(
        math.prod(
            (m.get(_key(v, b), zero) for b, m in zip(ordered, margins, strict=True)),
            start=Fraction(1),
        )
        for v in problem.joint_values
    )


def _separation_failures(
    problem: MOMDP,
    p: Sequence[Fraction],
    parts: Sequence[frozenset[int]],
    condition: str,
    where: str,
    action: Hashable | None = None,
) -> list[Failure]:
    """A Failure at the first joint value where p is not the product of its block marginals."""
    product = _product_of_marginals(problem, p, parts)
    for j, (q, r) in enumerate(zip(p, product, strict=True)):
        if q != r:
            split = " x ".join(_names(problem, b) for b in parts)
            text = (
                f"{where}, p{_joint(problem, j)} = {q} but the product of the block "
                f"marginals over {split} is {r}"
            )
            return [_failure(problem, condition, text, action=action, value=j, expected=r, found=q)]
    return []


# -- Properties 1-3 and the factored prior ----------------------------------------
def check_property1(problem: MOMDP, related: Related | None = None) -> Check:
    """Property 1: Y_a != {} for every a in A-hat, and Y_a and Y_b are disjoint for a != b.

    Checked by tests/test_theory.py (``test_property1_*``) and
    proofs_check/test_properties.py (``test_one_violation``).
    """
    return _check("Property 1", _property1_failures(problem, related_sets(problem, related)))


def _property1_failures(problem: MOMDP, ys: Mapping[Hashable, frozenset[int]]) -> list[Failure]:
    failures = [
        _failure(problem, "Y_a is empty", "no variable is related to a", action=a)
        for a in problem.action_order
        if not ys[a]
    ]
    for a, b in itertools.combinations(problem.action_order, 2):
        shared = ys[a] & ys[b]
        if shared:
            text = f"Y_a and Y_b of b={b!r} share {_names(problem, shared)}"
            failures.append(
                _failure(problem, "Y_a overlap", text, action=a, variables=sorted(shared))
            )
    return failures


def check_property2(problem: MOMDP, related: Related | None = None) -> Check:
    """Property 2, eq. (7): p(y'|y,a) = prod_{i in Y_a} p(y'_i|u_i) prod_{i not in Y_a} delta.

    The delta is delta(y'_i - y_i): variables outside Y_a are stationary.

    Three conditions per action a, each decided exactly on every row y:

    * "stationary outside Y_a": P(y'_i = y_i | y, a) = 1 for i not in Y_a;
    * "factor depends only on Y_a": p(y'_i | y, a) depends on y only through
      y_{Y_a} for i in Y_a (so u_i is a subset of Y_a);
    * "product form within Y_a": p(y'_{Y_a} | y, a) = prod_{i in Y_a} p(y'_i | y, a).

    Together they give eq. (7).  Checked by tests/test_theory.py
    (``test_property2_*``) and proofs_check/test_properties.py
    (``test_one_violation``, ``test_monitoring_case2_breaks_property2``).
    """
    ys = related_sets(problem, related)
    failures: list[Failure] = []
    for a in problem.action_order:
        failures += _stationarity_failures(problem, a, ys[a])
        for i in sorted(ys[a]):
            failures += _factor_failures(problem, a, i, ys[a])
        failures += _product_failures(problem, a, sorted(ys[a]))
    return _check("Property 2", failures)


def _stationarity_failures(problem: MOMDP, action: Hashable, ya: frozenset[int]) -> list[Failure]:
    """delta(y'_i - y_i) for i outside Y_a: the first row y where Y_i may move."""
    values = problem.joint_values
    failures = []
    for i in sorted(set(range(len(problem.domains))) - ya):
        for y, row in enumerate(problem.transition[action]):
            stay = sum((q for j, q in row if values[j][i] == values[y][i]), Fraction(0))
            if stay != 1:
                name = problem.names[i]
                text = (
                    f"{name} is outside Y_a and moves: "
                    f"P({name}' = {name} | {_joint(problem, y)}) = {stay}, not 1"
                )
                failures.append(
                    _failure(
                        problem,
                        "stationary outside Y_a",
                        text,
                        action=action,
                        variables=(i,),
                        value=y,
                        expected=Fraction(1),
                        found=stay,
                    )
                )
                break
    return failures


def _factor_failures(
    problem: MOMDP, action: Hashable, i: int, ya: frozenset[int]
) -> Iterable[Failure]:
    """p(y'_i | y, a) for i in Y_a must depend on y only through y_{Y_a} (u_i in Y_a)."""
    rows = problem.transition[action]
    name = problem.names[i]
    return _dependence_failures(
        problem,
        f"factor of {name} depends only on Y_a",
        action,
        lambda y: _row_marginal(problem, rows[y], (i,)),
        lambda key: f"{name}' = {problem.domains[i][key[0]]!r}",
        ya,
        "",
    )


def _product_failures(problem: MOMDP, action: Hashable, ya: Sequence[int]) -> list[Failure]:
    """p(y'_{Y_a} | y, a) = prod_{i in Y_a} p(y'_i | y, a): the first y and y'_{Y_a} where not."""
    if len(ya) < 2:
        return []
    zero = Fraction(0)
    for y, row in enumerate(problem.transition[action]):
        block = dict(_row_marginal(problem, row, ya))
        factors = [dict(_row_marginal(problem, row, (i,))) for i in ya]
        for key in itertools.product(*(range(len(problem.domains[i])) for i in ya)):
            product = math.prod(
                (f.get((v,), zero) for f, v in zip(factors, key, strict=True)), start=Fraction(1)
            )
            joint = block.get(key, zero)
            if joint != product:
                block_value = _assignment(problem, ya, key, prime="'")
                text = (
                    f"P({block_value} | {_joint(problem, y)}) = {joint} but the product of "
                    f"its per-variable conditionals is {product}"
                )
                return [
                    _failure(
                        problem,
                        "product form within Y_a",
                        text,
                        action=action,
                        variables=ya,
                        value=y,
                        expected=product,
                        found=joint,
                    )
                ]
    return []


def check_property3(problem: MOMDP, related: Related | None = None) -> Check:
    """Property 3, eq. (8): p(z'|y',a) = p(z'|y'_a), i.e. it depends on y' only through y'_{Y_a}.

    Checked by tests/test_theory.py (``test_property3_*``) and
    proofs_check/test_properties.py (``test_one_violation``).
    """
    ys = related_sets(problem, related)
    failures: list[Failure] = []
    for a in problem.action_order:
        failures += _channel_failures(problem, a, ys[a], "observation depends only on Y_a")
    return _check("Property 3", failures)


def _channel_failures(
    problem: MOMDP, action: Hashable, ya: frozenset[int], condition: str
) -> Iterable[Failure]:
    """Variables outside Y_a that p(z' | y', a) depends on, with witnesses."""
    return _dependence_failures(
        problem,
        condition,
        action,
        problem.observation[action].__getitem__,
        lambda z: f"z' = {problem.observations[z]!r}",
        ya,
        "'",
    )


def check_factored_prior(
    problem: MOMDP, related: Related | None = None, belief: Belief | None = None
) -> Check:
    """The Corollary's premise p(y) = prod_B p(y_B) over the blocks B (:func:`blocks`).

    ``belief`` defaults to the prior of ``problem``.  Checked by
    tests/test_theory.py (``test_factored_prior_*``) and
    proofs_check/test_properties.py (``test_one_violation``).
    """
    p = problem.prior if belief is None else belief.p
    parts = blocks(problem, related)
    return _check(
        "factored prior", _separation_failures(problem, p, parts, "factored prior", "in p(y)")
    )


# -- Corollary 1 -------------------------------------------------------------------
def check_posterior_separation(
    problem: MOMDP, belief: Belief, action: Hashable, related: Related | None = None
) -> Check:
    """Eq. (9): p(y'|z',a,b) = prod_B p(y'_B|z',a,b) for every z' with p(z'|a,b) > 0.

    B ranges over :func:`blocks` (the Y_a plus the remaining variables); the
    posterior is the exact Bayes filter of eq. (1).  Checked by
    tests/test_theory.py (``test_posterior_separation_*``),
    proofs_check/test_corollary.py (``test_corollary_on_factored_instances``,
    ``test_correlated_prior_*``) and proofs_check/test_corollary_sympy.py.
    """
    parts = blocks(problem, related)
    children = successors(problem, belief, action)
    return _check(
        "posterior separation (eq. 9)", _posterior_failures(problem, parts, action, children, ())
    )


def _posterior_failures(
    problem: MOMDP,
    parts: Sequence[frozenset[int]],
    action: Hashable,
    children: Iterable[tuple[Hashable, Fraction, Belief]],
    history: Sequence[Step],
) -> list[Failure]:
    failures = []
    for z, _, child in children:
        where = f"{_history(history)}, then z'={z!r}"
        failures += _separation_failures(
            problem, child.p, parts, "posterior separation", where, action
        )
    return failures


def arm_information(
    problem: MOMDP, belief: Belief, action: Hashable, related: Related | None = None
) -> InfoNumber:
    """I(Y'_a; Z' | a) = H(Y'_a) + H(Z') - H(Y'_a, Z'), the right side of eq. (10).

    The joint p(y'_a, z') = sum_{y' with that y'_a} p(y'|a,b) p(z'|y',a) is the
    marginal predictive p(y'_a) through the induced channel p(z'|y'_a), which
    is the model's own channel under Property 3.  Exact (information numbers).
    """
    ya = sorted(related_sets(problem, related)[action])
    joint: dict[tuple[tuple[int, ...], int], Fraction] = {}
    arm: dict[tuple[int, ...], Fraction] = {}
    seen: dict[int, Fraction] = {}
    rows = problem.observation[action]
    for q, values, row in zip(
        predict(problem, belief, action), problem.joint_values, rows, strict=True
    ):
        if q:
            k = _key(values, ya)
            arm[k] = arm.get(k, Fraction(0)) + q
            for z, c in row:
                joint[(k, z)] = joint.get((k, z), Fraction(0)) + q * c
                seen[z] = seen.get(z, Fraction(0)) + q * c
    return entropy(arm.values()) + entropy(seen.values()) - entropy(joint.values())


def conditionally_independent(
    problem: MOMDP, belief: Belief, action: Hashable, related: Related | None = None
) -> bool:
    """Whether Z' and Y'_rest are independent given Y'_a under p(y' | a, b): eq. (10)'s condition.

    Decided on Fractions: p(z' | y', a) must be one and the same row for all y'
    of positive predictive probability that share y'_a.  By the chain rule
    (see :func:`check_mi_separation`) eq. (10) holds exactly when this does;
    proofs_check/test_corollary.py
    (``test_property3_broken_eq10_iff_conditional_independence``) checks the
    two exact computations against each other.
    """
    ya = sorted(related_sets(problem, related)[action])
    rows: dict[tuple[int, ...], tuple[tuple[int, Fraction], ...]] = {}
    predictive = predict(problem, belief, action)
    for q, values, row in zip(
        predictive, problem.joint_values, problem.observation[action], strict=True
    ):
        if q and rows.setdefault(_key(values, ya), row) != row:
            return False
    return True


def check_mi_separation(
    problem: MOMDP, belief: Belief, action: Hashable, related: Related | None = None
) -> Check:
    """Eq. (10): I(Y; Z | a) = I(Y_a; Z), as an exact equality of information numbers.

    The left side is the reward of eq. (2) (``information.mutual_information``),
    the right side :func:`arm_information`.  By the chain rule,
    I(Y'; Z') = I(Y'_a; Z') + I(Y'_rest; Z' | Y'_a), so eq. (10) holds exactly
    when Z' and Y'_rest are conditionally independent given Y'_a under the
    predictive: Property 3 suffices, whatever the prior.  Checked by
    tests/test_theory.py (``test_mi_separation_*``),
    proofs_check/test_corollary.py and proofs_check/test_corollary_sympy.py.
    """
    ys = related_sets(problem, related)
    return _check("MI separation (eq. 10)", _information_failures(problem, belief, action, ys, ()))


def _information_failures(
    problem: MOMDP,
    belief: Belief,
    action: Hashable,
    ys: Mapping[Hashable, frozenset[int]],
    history: Sequence[Step],
) -> list[Failure]:
    total = mutual_information(problem, belief, action)
    arm = arm_information(problem, belief, action, ys)
    if total == arm:
        return []
    text = (
        f"{_history(history)}, I(Y'; Z' | a) = {total} (~{float(total):.6g} nats) but "
        f"I(Y'_a; Z') = {arm} (~{float(arm):.6g} nats), with Y_a = {_names(problem, ys[action])}"
    )
    return [_failure(problem, "MI separation", text, action=action, expected=total, found=arm)]


# -- Proposition 1: the four MAB requirements --------------------------------------
#: The names of the four requirements of Section V, in the paper's order.
REQUIREMENTS = (
    "MAB requirement 1 (one arm per action, evolving by its own law)",
    "MAB requirement 2 (arms not played stay put)",
    "MAB requirement 3 (arms are independent)",
    "MAB requirement 4 (arms not played give no reward)",
)


def check_mab_requirements(
    problem: MOMDP, belief: Belief | None = None, horizon: int = 2, related: Related | None = None
) -> tuple[Check, Check, Check, Check]:
    """The four MAB requirements of Section V on the universal relaxation P_u.

    The arms are the Y_a (:func:`related_sets`); the state of arm a is the
    marginal p(y_a).  Every belief reachable from ``belief`` (default: the
    prior) in fewer than ``horizon`` steps of P_u (every action of A-hat,
    every observation of positive probability) is a decision point; at each
    one, every action a and every observation z' are checked:

    1. exactly one arm is played and it evolves by its own law: Property 1
       holds for Y_a; the arm's kernel p(y'_a | y, a) and channel
       p(z' | y', a) depend only on Y_a (structural); and the joint filter's
       p(z' | a, b) and p(y'_a | z', a, b) equal the arm's own filter run on
       p(y_a) alone;
    2. every other arm Y_c (c != a), and the variables in no Y_c, keep their
       marginal: p(y'_c | z', a, b) = p(y_c | b);
    3. the arms are independent: the root belief factorises over
       :func:`blocks` and so does every posterior (eq. 9);
    4. the arms not played give no reward: eq. (10).

    P_k has a subset of the actions of P_u, so its reachable beliefs are
    among these.  Returns one Check per requirement, in order.  Checked by
    tests/test_theory.py (``test_mab_*``) and
    proofs_check/test_mab_requirements.py.
    """
    check_horizon(horizon)
    ys = related_sets(problem, related)
    parts = blocks(problem, ys)
    relaxed = universal_relaxation(problem)
    root = relaxed_belief(initial_belief(problem) if belief is None else belief)
    law = _arm_law_failures(problem, ys)
    lawless = {f.action for f in law}
    found: tuple[list[Failure], ...] = (_property1_failures(problem, ys) + law, [], [], [])
    found[2].extend(
        _separation_failures(problem, root.p, parts, "independent arms", "at the root b")
    )
    for history, b in _decision_beliefs(relaxed, root, horizon):
        for a in relaxed.action_order:
            children = successors(relaxed, b, a)
            if a not in lawless:
                found[0].extend(_autonomy_failures(relaxed, b, a, ys[a], children, history))
            found[1].extend(_resting_failures(relaxed, b, a, ys, children, history))
            found[2].extend(_posterior_failures(relaxed, parts, a, children, history))
            found[3].extend(_information_failures(relaxed, b, a, ys, history))
    one, two, three, four = (_check(n, f) for n, f in zip(REQUIREMENTS, found, strict=True))
    return one, two, three, four


def _decision_beliefs(
    problem: MOMDP, root: Belief, horizon: int
) -> list[tuple[tuple[Step, ...], Belief]]:
    """Beliefs reachable in 0..horizon-1 steps, breadth first, each with its first history."""
    seen = {root: ()}
    layer = [((), root)]
    out = list(layer)
    for _ in range(horizon - 1):
        nxt = []
        for history, b in layer:
            for a in problem.action_order:
                for z, _, child in successors(problem, b, a):
                    if child not in seen:
                        seen[child] = (*history, (a, z))
                        nxt.append((seen[child], child))
        out += nxt
        layer = nxt
    return out


def _arm_law_failures(problem: MOMDP, ys: Mapping[Hashable, frozenset[int]]) -> list[Failure]:
    """Requirement 1, structurally: each arm has a kernel and a channel of its own."""
    failures: list[Failure] = []
    for a in problem.action_order:
        ya = sorted(ys[a])
        rows = problem.transition[a]
        failures += _dependence_failures(
            problem,
            "arm kernel depends only on Y_a",
            a,
            lambda y, rows=rows, ya=ya: _row_marginal(problem, rows[y], ya),
            lambda key, ya=ya: _assignment(problem, ya, key, prime="'"),
            ys[a],
            "",
        )
        failures += _channel_failures(problem, a, ys[a], "arm channel depends only on Y_a")
    return failures


def _arm_filter(
    problem: MOMDP, belief: Belief, action: Hashable, ya: Sequence[int]
) -> dict[Hashable, tuple[Fraction, dict[tuple[int, ...], Fraction]]]:
    """The arm's own Bayes filter on p(y_a): z' -> (p(z'|a), p(y'_a|z', a)), eta > 0 only.

    The arm's kernel and channel are read at any joint value with the given
    y_a (resp. y'_a); requirement 1's structural part makes that well defined.
    """
    kernel: dict[tuple[int, ...], Distribution] = {}
    channel: dict[tuple[int, ...], tuple[tuple[int, Fraction], ...]] = {}
    for j, values in enumerate(problem.joint_values):
        k = _key(values, ya)
        kernel.setdefault(k, _row_marginal(problem, problem.transition[action][j], ya))
        channel.setdefault(k, problem.observation[action][j])
    predictive: dict[tuple[int, ...], Fraction] = {}
    for k, q in marginal(problem, belief.p, ya).items():
        for k2, r in kernel[k]:
            predictive[k2] = predictive.get(k2, Fraction(0)) + q * r
    weights: dict[int, dict[tuple[int, ...], Fraction]] = {}
    for k2, q in predictive.items():
        for z, c in channel[k2]:
            weights.setdefault(z, {})[k2] = q * c
    out = {}
    for z, w in sorted(weights.items()):
        eta = sum(w.values(), Fraction(0))
        out[problem.observations[z]] = (eta, {k: v / eta for k, v in w.items()})
    return out


def _autonomy_failures(
    problem: MOMDP,
    belief: Belief,
    action: Hashable,
    ya: frozenset[int],
    children: Sequence[tuple[Hashable, Fraction, Belief]],
    history: Sequence[Step],
) -> list[Failure]:
    """Requirement 1 at one belief: the joint filter's arm marginal is the arm's own filter."""
    s = sorted(ya)
    own = _arm_filter(problem, belief, action, s)
    joint = {z: (eta, marginal(problem, child.p, s)) for z, eta, child in children}
    for z in sorted(set(own) | set(joint), key=repr):
        if own.get(z) != joint.get(z):
            text = (
                f"{_history(history)}, then z'={z!r}: the joint filter gives (p(z'), "
                f"p(y'_a | z')) = {joint.get(z)} but the arm's own filter on p(y_a) gives "
                f"{own.get(z)}"
            )
            condition = "arm evolves by its own law"
            return [_failure(problem, condition, text, action=action, variables=s)]
    return []


def _resting_failures(
    problem: MOMDP,
    belief: Belief,
    action: Hashable,
    ys: Mapping[Hashable, frozenset[int]],
    children: Sequence[tuple[Hashable, Fraction, Belief]],
    history: Sequence[Step],
) -> list[Failure]:
    """Requirement 2 at one belief: every arm Y_c != Y_a (and the rest) keeps its marginal."""
    rest = frozenset(range(len(problem.domains))).difference(*ys.values())
    resting = {c for c in ys.values() if c and c != ys[action]} | ({rest} if rest else set())
    failures = []
    for arm in sorted(resting, key=sorted):
        s = sorted(arm)
        before = marginal(problem, belief.p, s)
        for z, _, child in children:
            after = marginal(problem, child.p, s)
            if after != before:
                k = min(set(before) | set(after), key=lambda k: (before.get(k) == after.get(k), k))
                old, new = before.get(k, Fraction(0)), after.get(k, Fraction(0))
                text = (
                    f"{_history(history)}, then z'={z!r}, arm {_names(problem, s)} moved: "
                    f"P{_assignment(problem, s, k)} was {old} and is {new}"
                )
                failures.append(
                    _failure(
                        problem,
                        "arm not played stays put",
                        text,
                        action=action,
                        variables=s,
                        expected=old,
                        found=new,
                    )
                )
                break
    return failures
