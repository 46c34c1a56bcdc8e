"""The Lagrangian (Whittle) relaxation: an upper bound on V* that is always valid.

At t remaining decisions and a belief b = (x, p_1 x ... x p_M), factored over
blocks Y_a (one per action a of A-hat; the cells of the monitoring domain),
for every real lambda

    B(lambda)   = lambda * sum_{k<t} gamma^k + sum_a W_a(lambda),              (L1)
    W_a(lambda) = max over policies of arm a alone of
                  E[ sum_{k<t} gamma^k u_a(k) (rho_a(k) - lambda) ],           (L2)

where at every step the arm alone is either sensed (u_a(k) = 1, reward
rho_a(k) = I(Y_a'; Z'), eq. 2 at its predictive belief w_a p_a; the belief
then moves by w_a and the Bayes update of eq. 1) or rests (u_a(k) = 0,
reward 0, the belief moves by r_a).  W_a is computed exactly by single-arm
value iteration over the arm's own finite belief tree (:func:`arm_value`).

Claim: V*_t(b) <= V_u*_t(b) <= B(lambda) for every lambda, and
V*_t(b) <= B_k(lambda) <= B(lambda) for the ``k`` variant below.

(i) Why the cells separate (Corollary 1, with general rest kernels).  Assume
    that under every action c the joint kernel is the product over blocks of
    K_{a,c}, with K_{a,c} = w_a when a = c and K_{a,c} = r_a (one kernel per
    block, whichever other action is taken) otherwise; that p(z'|y', c)
    depends on y'_c only; and that b is factored.  Then the predictive
    belief under c is w_c p_c x prod_{a != c} r_a p_a, and the likelihood of
    eq. (1) multiplies the factor of block c only, so every belief of the
    tree stays factored and the factor of block a is a function of a's own
    history (the steps at which a was played and the observations then).
    R(b, c) = I(Y'; Z' | c) = I(Y_c'; Z') + I(Y_rest'; Z' | Y_c') = I(Y_c'; Z')
    and p(z' | c, b) depends on p_c alone.  Variables in no block are allowed
    when the kernels factor them out: they never touch a reward or an
    observation.  :func:`arms_from_momdp` verifies exactly that a MOMDP has
    this structure.  Checked by tests/test_whittle.py
    (``test_arms_of_the_joint_model_match_the_monitoring_arms``,
    ``test_not_decomposable_*``).
(ii) The Lagrangian.  Let pi be any policy of the universal relaxation P_u
    (any action at any step; it contains every policy of P) and
    u_a(k) = 1{pi plays a at step k}.  Exactly one action is taken per step,
    so adding lambda * sum_k gamma^k (1 - sum_a u_a(k)) = 0 to its value
    changes nothing:
        V^pi = lambda sum_k gamma^k + sum_a E[sum_k gamma^k u_a(k) (rho_a(k) - lambda)].
(iii) Decoupling.  Fix a.  The a-th term is the value, in arm a's problem
    (L2), of a randomised history-dependent policy: simulate the other
    blocks (keep their factors, draw their observations from their own
    predictive laws when pi plays them, apply r_a to arm a meanwhile) and
    play a when pi does.  By (i) the law of the whole history is that under
    pi in the joint problem (the next observation's law depends only on the
    played block's factor, which the simulation keeps exactly).  In a finite
    horizon problem no randomised history-dependent policy beats the
    optimal deterministic belief-state policy of value iteration, so the
    a-th term is <= W_a(lambda).  Summing, V^pi <= B(lambda) for every pi of
    P_u, hence V* <= V_u* <= B(lambda).  No sign of lambda is used.
    Checked by proofs_check/test_whittle.py (``test_bound_holds_*``) on
    Case 1, Case 2 and random factored MOMDPs, against V* and V_u*.
(iv) The k variant.  In P the action at step s is in A(x_s) with
    x_s in F^s({x}) (eq. 5), hence in A-hat_s(x) (``relaxed_actions``).  With
    earliest(a) = min{s >= 0 : a in A-hat_s(x)} (graph distance d - 1 in the
    monitoring domain), u_a(s) = 0 for s < earliest(a) under every policy
    of P, so the simulating policy of (iii) rests at those steps and the
    a-th term is <= W_a^k(lambda), the optimum over arm policies forced to
    rest before earliest(a); an arm with earliest(a) >= t never plays and
    contributes 0.  Fewer arm policies: W_a^k <= W_a, so
    V* <= B_k(lambda) <= B(lambda) (B_k need not bound V_u*).  Only the first
    availability is used; in a MOMDP whose F^s is not monotone some later
    steps could be forbidden too.  Checked by ``test_bound_holds_*``
    (V* <= B_k <= B at every lambda tried and at the minimum).
(v) Convexity.  For a fixed arm policy the objective of (L2) is affine in
    lambda, R - lambda N with N = E[sum_k gamma^k u_a(k)] the expected
    discounted number of plays.  The belief tree is finite, so W_a is a max
    of finitely many affine functions: convex, piecewise linear and
    non-increasing, and so is B up to the affine term.  The policy found at
    lambda gives the supporting line B(lambda') >= B(lambda) + s (lambda' - lambda),
    s = sum_k gamma^k - sum_a N_a(lambda) (:meth:`LagrangianRelaxation.evaluate`);
    exact ties between sensing and resting go to the policy with more plays,
    which makes s the left derivative.  Checked by ``test_convexity`` and
    ``test_supporting_line``.
(vi) Where the minimum lies.  I(Y_a'; Z') <= H(Z') <= ln|Z| <= lambda_max
    (:func:`lambda_max`).  For lambda >= the largest one-step reward every
    sensing earns <= 0 now and later, so W_a = 0 and B(lambda) = lambda
    sum_k gamma^k increases: every minimiser is below lambda_max.  When
    r_a = identity (Case 1; the random factored MOMDPs) and lambda <= 0,
    every term rho - lambda is >= 0 and sensing at every allowed step is
    optimal for each arm, by induction on the steps left: resting first and
    then following the optimal sigma is worth gamma V_sigma, while sigma
    followed by one more sensing is worth >= V_sigma >= gamma V_sigma.  So
    an arm available at step 0 plays sum_k gamma^k, the left derivative of B
    on (-inf, 0] is <= 0, and the infimum lies in [0, lambda_max], within one
    grid step of the grid minimum (``test_case1_minimum_is_not_negative``).
    With other rest kernels a rest can be worth more than a sensing and the
    infimum can lie at lambda < 0: it happens with own r_i
    (tests/test_whittle.py ``test_negative_lambda_when_resting_pays``, where
    the grid gives ln 2 and the infimum is V* = 0.056); in Case 2 (r_a = w_a)
    we have no proof either way, and a search over 1500 random single cells
    at t = 2, 3 found no case.  The exact refinement of
    :func:`lagrangian_minimum` searches lambda < 0 when B still decreases
    at 0.

The lambda grid (:func:`lambda_grid`), shared with fast/, is

    lambda_max(|Z|) = ceil(16 ln|Z|) / 16       (3/4 for |Z| = 2, 9/8 for |Z| = 3),
    lambda_j        = j * lambda_max / 1024,     j = 0, ..., 1024.

Subgradients of the convex B do not decrease, so the exact grid minimum is
found by bisection on the sign of the subgradient (about 12 evaluations of B,
fewer value iterations since arms reuse their pieces); evaluating every grid
point gives the same minimum.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property

import mpmath

from mabsense.core import check_horizon
from mabsense.reference.belief import Belief, initial_belief
from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import ZERO, ExactValueError, InfoNumber, compare, ln
from mabsense.reference.information import entropy
from mabsense.reference.model import MOMDP, read_row
from mabsense.reference.relaxations import relaxed_actions

__all__ = [
    "GRID_POINTS",
    "LAMBDA_RESOLUTION",
    "REFINE_STEPS",
    "REFINE_TOLERANCE",
    "VARIANTS",
    "Arm",
    "ArmSolution",
    "BoundPoint",
    "LagrangianMinimum",
    "LagrangianRelaxation",
    "NotDecomposable",
    "arm_solution",
    "arm_value",
    "arms_from_momdp",
    "arms_from_monitoring",
    "earliest_steps",
    "lagrangian_bound",
    "lagrangian_minimum",
    "lambda_grid",
    "lambda_max",
    "relaxation",
    "whittle_bound",
]

#: The two variants: "plain" (every arm may play at every step) and "k"
#: (arm a rests before earliest(a), note (iv)).
VARIANTS = ("plain", "k")
#: lambda_max is ln|Z| rounded up to a multiple of 1 / LAMBDA_RESOLUTION.
LAMBDA_RESOLUTION = 16
#: The grid has GRID_POINTS + 1 points j * lambda_max / GRID_POINTS.
GRID_POINTS = 1024
#: At most this many exact cutting-plane steps after the grid search.
REFINE_STEPS = 12
#: The refinement stops once B(best) - (certified lower bound) <= this.
REFINE_TOLERANCE = Fraction(1, 10**12)
#: Leftward doublings tried when the grid minimum sits at lambda = 0.
LEFT_DOUBLINGS = 40

Dense = tuple[tuple[Fraction, ...], ...]


class NotDecomposable(ValueError):
    """The problem or belief does not split into independent arms (note (i))."""


# -- arms ----------------------------------------------------------------------


def _dense_row(raw: object, width: int, name: str) -> tuple[Fraction, ...]:
    probs = dict(read_row(raw, width, name))
    return tuple(probs.get(j, Fraction(0)) for j in range(width))


def _dense_kernel(raw: object, rows: int, width: int, name: str) -> Dense:
    if not isinstance(raw, Sequence) or isinstance(raw, str | bytes) or len(raw) != rows:
        raise ValueError(f"{name}: expected {rows} rows")
    return tuple(_dense_row(r, width, f"{name}[{i}]") for i, r in enumerate(raw))


@dataclass(frozen=True)
class _ArmTree:
    """Lambda-independent memo of one arm: rewards and successor beliefs."""

    reward: dict[tuple[Fraction, ...], InfoNumber] = field(default_factory=dict)
    sensed: dict[tuple[Fraction, ...], tuple[tuple[Fraction, tuple[Fraction, ...]], ...]] = field(
        default_factory=dict
    )
    rested: dict[tuple[Fraction, ...], tuple[Fraction, ...]] = field(default_factory=dict)


@dataclass(frozen=True)
class Arm:
    """One arm of the relaxation: a block Y_a alone, with its belief and kernels.

    Every kernel is dense (rows indexed by the block's values, numbered as in
    the joint model: mixed radix, last variable fastest) and exact; rows may
    be given as any row ``model.read_row`` reads and are validated.

    Attributes:
        name: the action a that senses this block (the cell, in monitoring).
        belief: p(y_a), a distribution over the block's n values.
        sense: w_a(y_a' | y_a), the kernel when the arm is played (n x n).
        rest: r_a(y_a' | y_a), the kernel when another arm is played (n x n).
        observation: p(z' | y_a'), rows over the block's values, columns
            over Z (n x |Z|).
    """

    name: Hashable
    belief: tuple[Fraction, ...]
    sense: Dense
    rest: Dense
    observation: Dense

    def __post_init__(self) -> None:
        n = len(self.belief)
        if n == 0:
            raise ValueError(f"arm {self.name!r}: the block has no values")
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        set_("belief", _dense_row(tuple(self.belief), n, f"arm {self.name!r}: belief"))
        set_("sense", _dense_kernel(self.sense, n, n, f"arm {self.name!r}: sense"))
        set_("rest", _dense_kernel(self.rest, n, n, f"arm {self.name!r}: rest"))
        obs = self.observation
        if not isinstance(obs, Sequence) or not obs or not isinstance(obs[0], Sequence):
            raise ValueError(f"arm {self.name!r}: observation must be dense rows over Z")
        width = len(obs[0])
        set_("observation", _dense_kernel(obs, n, width, f"arm {self.name!r}: observation"))

    @property
    def size(self) -> int:
        """n, the number of values of the block."""
        return len(self.belief)

    @property
    def n_observations(self) -> int:
        """|Z|."""
        return len(self.observation[0])

    @cached_property
    def _noise(self) -> tuple[InfoNumber, ...]:
        """H(Z' | y_a') for every block value (constants of the model)."""
        return tuple(entropy(row) for row in self.observation)

    @cached_property
    def _tree(self) -> _ArmTree:
        return _ArmTree()

    def _move(self, p: tuple[Fraction, ...], kernel: Dense) -> tuple[Fraction, ...]:
        return tuple(
            sum((p[i] * kernel[i][j] for i in range(len(p)) if p[i]), Fraction(0))
            for j in range(len(p))
        )

    def reward(self, p: tuple[Fraction, ...]) -> InfoNumber:
        """rho_a(p) = I(Y_a'; Z') at the predictive p' = w_a p: H(Z') - sum p' H(Z'|y') (eq. 2).

        ``p`` is a block belief (dense, exact); the value is cached in the arm.
        """
        tree = self._tree
        if p not in tree.reward:
            q = self._move(p, self.sense)
            etas = [
                sum((q[j] * row[z] for j, row in enumerate(self.observation)), Fraction(0))
                for z in range(self.n_observations)
            ]
            noise = ZERO
            for qj, h in zip(q, self._noise, strict=True):
                if qj:
                    noise = noise + h * qj
            tree.reward[p] = entropy(etas) - noise
        return tree.reward[p]

    def sensed(self, p: tuple[Fraction, ...]) -> tuple[tuple[Fraction, tuple[Fraction, ...]], ...]:
        """(p(z' | p), posterior) for every observation of positive probability (eq. 1)."""
        tree = self._tree
        if p not in tree.sensed:
            q = self._move(p, self.sense)
            out = []
            for z in range(self.n_observations):
                joint = [qj * row[z] for qj, row in zip(q, self.observation, strict=True)]
                eta = sum(joint, Fraction(0))
                if eta:
                    out.append((eta, tuple(v / eta for v in joint)))
            tree.sensed[p] = tuple(out)
        return tree.sensed[p]

    def rested(self, p: tuple[Fraction, ...]) -> tuple[Fraction, ...]:
        """r_a p, the belief after a step of rest."""
        tree = self._tree
        if p not in tree.rested:
            tree.rested[p] = self._move(p, self.rest)
        return tree.rested[p]


def arms_from_monitoring(
    spec: Monitoring, belief_marginals: Sequence[object] | None = None
) -> tuple[Arm, ...]:
    """The cells of a monitoring instance as arms (Section V): Y_i, w_i, r_i of eq. (11).

    The sensor is the cell's likelihood (eq. 12 for binary cells); any n_i and |Z|.

    ``belief_marginals`` gives the belief per cell (default ``spec.prior``): a
    distribution over the cell's values, or P(Y_i = 1) for a binary cell; the cells
    are independent, so these marginals are the whole belief.
    """
    cells = [spec.cell(i) for i in range(spec.cells)]
    if belief_marginals is None:
        marginals: Sequence[object] = [c.prior for c in cells]
    else:
        marginals = tuple(belief_marginals)
    if len(marginals) != spec.cells:
        raise ValueError(f"belief_marginals: expected {spec.cells} entries, got {len(marginals)}")
    return tuple(
        Arm(
            name=i,
            belief=_marginal_of(p, c.size, f"belief_marginals[{i}]"),
            sense=c.sensed,
            rest=c.rest,
            observation=c.likelihood,
        )
        for i, (p, c) in enumerate(zip(marginals, cells, strict=True))
    )


def _marginal_of(value: object, n: int, name: str) -> tuple[Fraction, ...]:
    """A cell's marginal: a distribution of n exact probabilities, or P(Y = 1) when n = 2."""
    if isinstance(value, Sequence) and not isinstance(value, str):
        if len(value) != n:
            raise ValueError(f"{name}: expected {n} probabilities, got {len(value)}")
        return tuple(_probability(q, f"{name}[{j}]") for j, q in enumerate(value))
    if n != 2:
        raise ValueError(f"{name}: expected a distribution over the cell's {n} values")
    p = _probability(value, name)
    return (1 - p, p)


def _probability(value: object, name: str) -> Fraction:
    if isinstance(value, bool) or not isinstance(value, Fraction | int):
        raise ExactValueError(name, f"expected an exact probability, got {value!r}")
    if not 0 <= value <= 1:
        raise ValueError(f"{name}: {value} is outside [0, 1]")
    return Fraction(value)


# -- the decomposition of a factored MOMDP (note (i)) -------------------------


@dataclass(frozen=True)
class _Group:
    """A set of variables: local index of every joint y, and the group's size."""

    label: str
    local: tuple[int, ...]
    size: int


def _groups(problem: MOMDP) -> tuple[list[_Group], _Group | None]:
    """The blocks Y_a in action order, and the variables in no block (or None)."""
    if problem.related is None:
        raise NotDecomposable(
            "related: the MOMDP declares no blocks Y_a; the arms of the relaxation are the "
            "declared blocks"
        )
    owner: dict[int, Hashable] = {}
    blocks = []
    for a in problem.action_order:
        ys = sorted(problem.related.get(a, ()))
        if not ys:
            raise NotDecomposable(f"related[{a!r}]: action {a!r} has no block Y_a")
        for v in ys:
            if v in owner:
                raise NotDecomposable(
                    f"related: blocks of actions {owner[v]!r} and {a!r} share "
                    f"{problem.names[v]} (Property 1)"
                )
            owner[v] = a
        blocks.append((f"block Y_{a!r} = {{{', '.join(problem.names[v] for v in ys)}}}", ys))
    leftover = [v for v in range(len(problem.domains)) if v not in owner]

    def group(label: str, variables: list[int]) -> _Group:
        local = []
        for y in problem.joint_values:
            k = 0
            for v in variables:
                k = k * len(problem.domains[v]) + y[v]
            local.append(k)
        size = math.prod(len(problem.domains[v]) for v in variables)
        return _Group(label, tuple(local), size)

    rest = group("the variables in no block", leftover) if leftover else None
    return [group(label, ys) for label, ys in blocks], rest


def _marginal(row: Sequence[tuple[int, Fraction]], g: _Group) -> tuple[Fraction, ...]:
    m = [Fraction(0)] * g.size
    for y, p in row:
        m[g.local[y]] += p
    return tuple(m)


def _factor_kernels(
    problem: MOMDP, action: Hashable, groups: list[_Group]
) -> list[list[tuple[Fraction, ...]]]:
    """K_{g, action}(y_g' | y_g) for every group, verifying the product form."""
    kernels: list[list[tuple[Fraction, ...] | None]] = [[None] * g.size for g in groups]
    joint_of = {tuple(g.local[y] for g in groups): y for y in range(problem.size)}
    for y, row in enumerate(problem.transition[action]):
        margins = []
        for g, kernel in zip(groups, kernels, strict=True):
            m = _marginal(row, g)
            known = kernel[g.local[y]]
            if known is None:
                kernel[g.local[y]] = m
            elif known != m:
                raise NotDecomposable(
                    f"transition[{action!r}]: {g.label} moves by a kernel that depends on "
                    f"variables outside it (joint row {y})"
                )
            margins.append(m)
        product = {}
        supports = [[(j, p) for j, p in enumerate(m) if p] for m in margins]
        for combo in itertools.product(*supports):
            product[joint_of[tuple(j for j, _ in combo)]] = math.prod(p for _, p in combo)
        if product != dict(row):
            raise NotDecomposable(
                f"transition[{action!r}]: joint row {y} is not the product of the blocks' "
                "kernels (the blocks are coupled)"
            )
    return kernels  # type: ignore[return-value]


def _block_observation(problem: MOMDP, action: Hashable, g: _Group) -> Dense:
    """p(z' | y_a') as rows over block values, verifying that nothing else matters."""
    width = len(problem.observations)
    rows: list[tuple[Fraction, ...] | None] = [None] * g.size
    for y2, raw in enumerate(problem.observation[action]):
        probs = dict(raw)
        row = tuple(probs.get(z, Fraction(0)) for z in range(width))
        known = rows[g.local[y2]]
        if known is None:
            rows[g.local[y2]] = row
        elif known != row:
            raise NotDecomposable(
                f"observation[{action!r}]: p(z'|y', a) depends on variables outside "
                f"{g.label} (Property 3)"
            )
    return tuple(rows)  # type: ignore[arg-type]


def _belief_factors(problem: MOMDP, belief: Belief, groups: list[_Group]) -> list[tuple]:
    """The marginals p(y_g), verifying that p(y) is their product."""
    row = list(enumerate(belief.p))
    margins = [_marginal(row, g) for g in groups]
    for y, p in row:
        if p != math.prod(m[g.local[y]] for g, m in zip(groups, margins, strict=True)):
            raise NotDecomposable(
                f"belief: p(y) is not the product of its block marginals (at joint y = {y}); "
                "the relaxation needs a belief factored over the blocks"
            )
    return margins


def arms_from_momdp(problem: MOMDP, belief: Belief | None = None) -> tuple[Arm, ...]:
    """The arms (one per action of A-hat) of a factored MOMDP at ``belief`` (default b_0).

    Verifies exactly the structure of note (i): declared, disjoint, non-empty
    blocks Y_a; under every action each block (and the set of variables in no
    block) moves by a kernel of its own values, and the joint kernel is their
    product; block a's kernel is the same under every action other than a
    (its rest kernel r_a; the identity if a is the only action); p(z'|y', a)
    depends on y_a' only; the belief is the product of its block marginals.
    Raises :class:`NotDecomposable` naming the first condition that fails.
    """
    belief = initial_belief(problem) if belief is None else belief
    if len(belief.p) != problem.size:
        raise ValueError(f"belief: has {len(belief.p)} entries, the problem {problem.size}")
    blocks, leftover = _groups(problem)
    groups = blocks + ([leftover] if leftover else [])
    factors = _belief_factors(problem, belief, groups)
    moved = {a: _factor_kernels(problem, a, groups) for a in problem.action_order}
    arms = []
    for i, (a, g) in enumerate(zip(problem.action_order, blocks, strict=True)):
        rest = None
        for c in problem.action_order:
            if c != a:
                if rest is None:
                    rest, first = moved[c][i], c
                elif moved[c][i] != rest:
                    raise NotDecomposable(
                        f"transition: {g.label} moves differently under actions {first!r} "
                        f"and {c!r}; an arm's dynamics may depend only on whether it is played"
                    )
        identity = [tuple(Fraction(j == k) for k in range(g.size)) for j in range(g.size)]
        arms.append(
            Arm(
                name=a,
                belief=factors[i],
                sense=tuple(moved[a][i]),
                rest=tuple(identity if rest is None else rest),
                observation=_block_observation(problem, a, g),
            )
        )
    return tuple(arms)


def earliest_steps(
    problem_or_spec: MOMDP | Monitoring, x: Hashable, horizon: int
) -> tuple[int, ...]:
    """earliest(a) = min{s >= 0 : a in A-hat_s(x)} per arm, capped at ``horizon`` (never).

    For a MOMDP, A-hat_s(x) is ``relaxed_actions(problem, x, s)`` (eqs. 4-5),
    arms in ``action_order``.  For a monitoring instance it is max(d - 1, 0),
    d the graph distance from x to the cell (A(x) = {x} + N(x)).
    """
    check_horizon(horizon)
    if isinstance(problem_or_spec, Monitoring):
        return _monitoring_earliest(problem_or_spec, x, horizon)
    problem = problem_or_spec
    out = dict.fromkeys(problem.action_order, horizon)
    for s in range(horizon):
        for a in relaxed_actions(problem, x, s):
            out[a] = min(out[a], s)
    return tuple(out[a] for a in problem.action_order)


def _monitoring_earliest(spec: Monitoring, x: int, horizon: int) -> tuple[int, ...]:
    distance = {x: 0}
    frontier = [x]
    while frontier:
        nxt = []
        for i in frontier:
            for j in spec.neighbors[i]:
                if j not in distance:
                    distance[j] = distance[i] + 1
                    nxt.append(j)
        frontier = nxt
    return tuple(
        min(max(distance[i] - 1, 0), horizon) if i in distance else horizon
        for i in range(spec.cells)
    )


# -- one arm alone: W_a(lambda) by exact value iteration (L2) -----------------


def _rational(value: object, name: str) -> Fraction:
    """An exact rational (Fraction or int); floats and bools are refused."""
    if isinstance(value, bool) or not isinstance(value, Fraction | int):
        raise ExactValueError(
            name,
            f"expected an exact rational (Fraction or int), got {value!r}; "
            "write Fraction('0.5') for 0.5",
        )
    return Fraction(value)


def _discount(value: object) -> Fraction:
    gamma = _rational(value, "discount")
    if not 0 <= gamma <= 1:
        raise ValueError(f"discount: gamma = {gamma} is outside [0, 1]")
    return gamma


@dataclass(frozen=True)
class ArmSolution:
    """W_a(lambda) and N_a, the expected discounted plays of the optimal policy found.

    The policy's value is affine in lambda: W_a(lambda') >= value - (lambda' - lambda) plays
    (note (v)); exact ties between sensing and resting go to more plays.
    """

    value: InfoNumber
    plays: Fraction


def arm_solution(
    arm: Arm, horizon: int, lam: Fraction, discount: Fraction, earliest: int = 0
) -> ArmSolution:
    """W_a(lambda) of eq. (L2) and its plays, by memoised single-arm value iteration.

        W_s(p) = max( gamma W_{s-1}(r_a p),                          (rest)
                      rho_a(p) - lambda + gamma sum_z eta_z W_{s-1}(p_z) )   (sense)

    with W_0 = 0, s the remaining steps; sensing is refused at the steps
    k = horizon - s < ``earliest`` (forced rest, note (iv)).  Memoised over
    (block belief, remaining steps); rewards and successor beliefs are cached
    in the arm across calls (they do not depend on lambda).
    """
    horizon = check_horizon(horizon, minimum=0)
    lam = _rational(lam, "lam")
    gamma = _discount(discount)
    if isinstance(earliest, bool) or not isinstance(earliest, int) or earliest < 0:
        raise ValueError(f"earliest: expected an integer >= 0, got {earliest!r}")
    memo: dict[tuple[tuple[Fraction, ...], int], tuple[InfoNumber, Fraction]] = {}

    def solve(p: tuple[Fraction, ...], remaining: int) -> tuple[InfoNumber, Fraction]:
        if remaining == 0 or earliest >= horizon:
            return ZERO, Fraction(0)
        key = (p, remaining)
        if key in memo:
            return memo[key]
        value, plays = solve(arm.rested(p), remaining - 1)
        best = (value * gamma, plays * gamma)
        if horizon - remaining >= earliest:
            total, count = ZERO, Fraction(0)
            for eta, child in arm.sensed(p):
                value, plays = solve(child, remaining - 1)
                total, count = total + value * eta, count + plays * eta
            sense = (arm.reward(p) - lam + total * gamma, 1 + count * gamma)
            c = compare(sense[0], best[0])
            if c > 0 or (c == 0 and sense[1] >= best[1]):
                best = sense
        memo[key] = best
        return best

    return ArmSolution(*solve(arm.belief, horizon))


def arm_value(
    arm: Arm, horizon: int, lam: Fraction, discount: Fraction, earliest: int = 0
) -> InfoNumber:
    """W_a(lambda) of eq. (L2): the optimal value of the arm alone over ``horizon`` steps."""
    return arm_solution(arm, horizon, lam, discount, earliest).value


# -- the bound B(lambda) (L1) --------------------------------------------------


@dataclass(frozen=True)
class BoundPoint:
    """B(lambda) and a subgradient there (the left derivative, note (v))."""

    lam: Fraction
    value: InfoNumber
    slope: Fraction

    def line(self, other: Fraction) -> InfoNumber:
        """The supporting line at ``other``: B(lam) + slope (other - lam) <= B(other)."""
        return self.value + self.slope * (other - self.lam)


@dataclass(frozen=True)
class _Piece:
    """The affine piece R - lambda N of one arm found at lambda (note (v))."""

    lam: Fraction
    solution: ArmSolution

    @property
    def intercept(self) -> InfoNumber:
        """R = W_a(lambda) + lambda N."""
        return self.solution.value + self.lam * self.solution.plays


@dataclass(frozen=True)
class LagrangianRelaxation:
    """The relaxation (L1)-(L2) at one belief and horizon, for every lambda.

    Each arm's W_a is convex and piecewise linear (note (v)), so once its
    piece is known at two lambdas, or it is known never to play, or to play
    at every allowed step, W_a is known exactly in between or beyond without
    another value iteration (:meth:`arm_solution`).  The pieces found are kept
    in the (private, mutable) ``_pieces`` memo.

    Attributes:
        arms: the arms at the belief.
        discount: gamma.
        horizon: t, the remaining decisions.
        earliest: earliest(a) per arm (all 0 for the plain variant).
        variant: "plain" or "k".
    """

    arms: tuple[Arm, ...]
    discount: Fraction
    horizon: int
    earliest: tuple[int, ...]
    variant: str
    _pieces: dict[int, list[_Piece]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    @property
    def total_discount(self) -> Fraction:
        """sum_{k<t} gamma^k, the coefficient of lambda in (L1)."""
        return sum((self.discount**k for k in range(self.horizon)), Fraction(0))

    @property
    def n_observations(self) -> int:
        """|Z|."""
        return self.arms[0].n_observations

    def arm_solution(self, index: int, lam: Fraction) -> ArmSolution:
        """W_a(lambda) and N_a of arm ``index``: from known pieces when they decide it.

        With pieces found at lambda_1 < lambda < lambda_2: if both are the same
        line, W_a is that line on [lambda_1, lambda_2] (a convex function above a
        line touching it twice); if the piece at lambda_1 never plays, W_a = 0
        for lambda >= lambda_1 (W_a is non-increasing and >= 0); if the piece at
        lambda_2 plays at every allowed step, it stays optimal for
        lambda <= lambda_2 (it has the largest N).  Otherwise value iteration.
        Checked by ``test_piece_reuse_matches_value_iteration``.
        """
        lam = _rational(lam, "lam")
        first = self.earliest[index]
        pieces = self._pieces.setdefault(index, [])
        position = bisect.bisect_left([p.lam for p in pieces], lam)
        if position < len(pieces) and pieces[position].lam == lam:
            return pieces[position].solution
        below = pieces[position - 1] if position > 0 else None
        above = pieces[position] if position < len(pieces) else None
        every = sum((self.discount**k for k in range(first, self.horizon)), Fraction(0))
        reuse = None
        if below is not None and below.solution.plays == 0:
            reuse = below
        elif above is not None and above.solution.plays == every:
            reuse = above
        elif (
            below is not None
            and above is not None
            and below.solution.plays == above.solution.plays
            and below.intercept == above.intercept
        ):
            reuse = below
        if reuse is not None:
            n = reuse.solution.plays
            return ArmSolution(reuse.intercept - lam * n, n)
        solution = arm_solution(self.arms[index], self.horizon, lam, self.discount, first)
        pieces.insert(position, _Piece(lam, solution))
        return solution

    def evaluate(self, lam: Fraction) -> BoundPoint:
        """B(lambda) of (L1) with the subgradient sum_k gamma^k - sum_a N_a (note (v))."""
        lam = _rational(lam, "lam")
        value = self.total_discount * lam + ZERO
        slope = self.total_discount
        for index, first in enumerate(self.earliest):
            if first < self.horizon:
                solution = self.arm_solution(index, lam)
                value, slope = value + solution.value, slope - solution.plays
        return BoundPoint(lam, value, slope)

    def bound(self, lam: Fraction) -> InfoNumber:
        """B(lambda) of (L1), an upper bound on V* for every rational lambda."""
        return self.evaluate(lam).value

    def minimum(self, refine: bool = True) -> LagrangianMinimum:
        """The certified minimum of B over the grid, refined (:func:`lagrangian_minimum`)."""
        return _minimise(self, refine)


def _check_variant(variant: object) -> str:
    if variant not in VARIANTS:
        raise ValueError(f"variant: expected one of {VARIANTS}, got {variant!r}")
    return variant  # type: ignore[return-value]


def relaxation(
    problem_or_spec: MOMDP | Monitoring,
    belief: Belief | None = None,
    horizon: int = 1,
    variant: str = "plain",
) -> LagrangianRelaxation:
    """Build (L1)-(L2) at ``belief`` (default b_0) for ``horizon`` remaining decisions.

    A monitoring instance with ``belief`` None is taken at (x0, prior) without
    building its joint model (any number of cells); to use other marginals,
    replace ``prior`` and ``x0`` (``dataclasses.replace``).  A ``Belief`` over
    the joint index of ``spec.to_momdp()`` is checked to be factored.
    """
    horizon = check_horizon(horizon)
    variant = _check_variant(variant)
    if isinstance(problem_or_spec, Monitoring) and belief is None:
        spec = problem_or_spec
        arms, x, gamma = arms_from_monitoring(spec), spec.x0, spec.gamma
    elif isinstance(problem_or_spec, MOMDP | Monitoring):
        problem = (
            problem_or_spec.to_momdp()
            if isinstance(problem_or_spec, Monitoring)
            else problem_or_spec
        )
        belief = initial_belief(problem) if belief is None else belief
        if not isinstance(belief, Belief) or belief.x not in problem.actions:
            raise ValueError(f"belief: expected a Belief of the problem, got {belief!r}")
        arms, x, gamma = arms_from_momdp(problem, belief), belief.x, problem.discount
    else:
        raise TypeError(f"expected a MOMDP or a Monitoring, got {type(problem_or_spec).__name__}")
    earliest = earliest_steps(problem_or_spec, x, horizon) if variant == "k" else (0,) * len(arms)
    return LagrangianRelaxation(arms, gamma, horizon, earliest, variant)


def lagrangian_bound(
    problem_or_spec: MOMDP | Monitoring,
    belief: Belief | None,
    horizon: int,
    lam: Fraction,
    variant: str = "plain",
) -> InfoNumber:
    """B(lambda) of (L1) at ``belief``: V*_t(b) <= B(lambda) for every rational lambda."""
    return relaxation(problem_or_spec, belief, horizon, variant).bound(lam)


# -- the lambda grid and the minimisation -------------------------------------


def lambda_max(n_observations: int) -> Fraction:
    """ceil(16 ln|Z|) / 16 (at least 1/16): a rational >= ln|Z| >= every one-step reward.

    Certified: the smallest n with n / 16 >= ln|Z| is found by exact comparisons.
    """
    if isinstance(n_observations, bool) or not isinstance(n_observations, int):
        raise ValueError(f"n_observations: expected an integer, got {n_observations!r}")
    if n_observations < 1:
        raise ValueError(f"n_observations: |Z| must be at least 1, got {n_observations}")
    target = ln(n_observations) * LAMBDA_RESOLUTION
    n = max(math.ceil(LAMBDA_RESOLUTION * math.log(n_observations)), 1)  # a first guess
    while n > 1 and compare(n - 1, target) >= 0:
        n -= 1
    while compare(n, target) < 0:
        n += 1
    return Fraction(n, LAMBDA_RESOLUTION)


def lambda_grid(n_observations: int, points: int = GRID_POINTS) -> tuple[Fraction, ...]:
    """The grid lambda_j = j * lambda_max(|Z|) / points, j = 0..points (shared with fast/)."""
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ValueError(f"points: expected an integer >= 1, got {points!r}")
    top = lambda_max(n_observations)
    return tuple(top * Fraction(j, points) for j in range(points + 1))


@dataclass(frozen=True)
class LagrangianMinimum:
    """The smallest B(lambda) found, where, and how well it is certified.

    Attributes:
        value: min B(lambda) over every lambda evaluated (a valid bound on V*).
        lam: the smallest lambda evaluated that attains it.
        grid_value: the exact minimum of B over :func:`lambda_grid` (what
            fast/ reproduces in float).
        grid_lam: a grid point attaining it.
        lower: a certified lower bound on inf_lambda B (from the supporting
            lines of the final bracket), or None when not refined.
        evaluations: the number of distinct lambda at which B was evaluated.
    """

    value: InfoNumber
    lam: Fraction
    grid_value: InfoNumber
    grid_lam: Fraction
    lower: InfoNumber | None
    evaluations: int


def _first_increasing(point: Callable[[Fraction], BoundPoint], grid: Sequence[Fraction]) -> int:
    """The smallest j whose subgradient at grid[j] is > 0, by bisection.

    Subgradients of a convex function do not decrease with lambda, and the
    last grid point has slope sum_k gamma^k > 0 (note (vi)).  Then the grid
    minimum is at j - 1 or j, and inf B lies in [grid[j-1], grid[j]].
    """
    lo, hi = 0, len(grid) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if point(grid[mid]).slope > 0:
            hi = mid
        else:
            lo = mid + 1
    if point(grid[lo]).slope <= 0:
        raise ArithmeticError("B does not increase at lambda_max; note (vi) is violated")
    return lo


def _rational_near(x: InfoNumber, lo: Fraction, hi: Fraction) -> Fraction:
    """A rational close to x in [lo, hi] (a choice of lambda; any rational is valid)."""
    if x.is_rational():
        q = x.rational
    else:
        with mpmath.mp.workprec(128):
            man, exp = mpmath.mp.mpf(x.enclosure(128).mid).man_exp
        q = (Fraction(int(man)) * Fraction(2) ** int(exp)).limit_denominator(10**15)
    return min(max(q, lo), hi)


def _left_bracket(
    point: Callable[[Fraction], BoundPoint], zero: BoundPoint, step: Fraction
) -> tuple[BoundPoint, BoundPoint] | None:
    """A bracket [lo, 0] of inf B when the subgradient at 0 is > 0 (note (vi)).

    Steps left by doubling, -step * 2^k, until a subgradient is <= 0; None
    after LEFT_DOUBLINGS tries.
    """
    hi = zero
    for k in range(LEFT_DOUBLINGS):
        lo = point(-step * 2**k)
        if lo.slope <= 0:
            return lo, hi
        hi = lo
    return None


def _refine(
    point: Callable[[Fraction], BoundPoint], lo: BoundPoint, hi: BoundPoint
) -> InfoNumber | None:
    """Exact cutting planes on [lo, hi]; returns a certified lower bound on inf B.

    B is the max of its supporting lines, so the two lines at the ends of the
    bracket meet at lambda_c with value L <= inf B.  B is evaluated at a
    rational next to lambda_c; the sign of its subgradient says which end
    it replaces.  Stops when B(best) - L <= REFINE_TOLERANCE (certified), a
    subgradient is 0 (an exact minimiser), or after REFINE_STEPS steps.
    """
    lower = None
    for _ in range(REFINE_STEPS):
        if lo.slope >= 0:
            return lo.value
        if hi.slope <= 0:
            return hi.value
        c_lo, c_hi = lo.line(Fraction(0)), hi.line(Fraction(0))
        lam_c = (c_lo - c_hi) / (hi.slope - lo.slope)
        lower = c_lo + lam_c * lo.slope
        best = lo.value if compare(lo.value, hi.value) <= 0 else hi.value
        if compare(best - lower, REFINE_TOLERANCE) <= 0:
            return lower
        lam = _rational_near(lam_c, lo.lam, hi.lam)
        if lam in (lo.lam, hi.lam):
            return lower
        middle = point(lam)
        if middle.slope == 0:
            return middle.value
        lo, hi = (lo, middle) if middle.slope > 0 else (middle, hi)
    return lower


def _minimise(rel: LagrangianRelaxation, refine: bool) -> LagrangianMinimum:
    cache: dict[Fraction, BoundPoint] = {}

    def point(lam: Fraction) -> BoundPoint:
        if lam not in cache:
            cache[lam] = rel.evaluate(lam)
        return cache[lam]

    grid = lambda_grid(rel.n_observations)
    j = _first_increasing(point, grid)
    if j == 0:
        grid_best = point(grid[0])
        bracket = _left_bracket(point, grid_best, grid[1]) if refine else None
    else:
        lo, hi = point(grid[j - 1]), point(grid[j])
        grid_best = lo if compare(lo.value, hi.value) <= 0 else hi
        bracket = (lo, hi)
    lower = _refine(point, *bracket) if refine and bracket is not None else None
    best = grid_best
    for p in cache.values():
        c = compare(p.value, best.value)
        if c < 0 or (c == 0 and p.lam < best.lam):
            best = p
    return LagrangianMinimum(
        value=best.value,
        lam=best.lam,
        grid_value=grid_best.value,
        grid_lam=grid_best.lam,
        lower=lower,
        evaluations=len(cache),
    )


def lagrangian_minimum(
    problem_or_spec: MOMDP | Monitoring,
    belief: Belief | None = None,
    horizon: int = 1,
    variant: str = "plain",
    refine: bool = True,
) -> LagrangianMinimum:
    """min over lambda of B(lambda), certified, with its lambda and a lower certificate.

    1. Grid: the exact minimum of B over :func:`lambda_grid`, by bisection on
       the sign of the subgradient (:func:`_first_increasing`).
    2. Refinement (``refine``): exact cutting planes (Kelley's method in one
       dimension) on the bracket around the grid minimum, reaching lambda < 0
       when the subgradient at 0 is positive (note (vi)); B is evaluated at rational
       lambda only, so every value found is a valid bound.  ``lower`` is a
       certified lower bound on inf_lambda B: value - lower is how far the
       answer can be from the best bound of this family.
    The answer is the certified smallest of all values computed (ties: the
    smallest lambda).  Values are exact information numbers in nats, each >= V*
    (``variant`` "k") or >= V_u* ("plain").  Raises :class:`NotDecomposable` (a
    ValueError) for a problem that does not split into independent arms, and
    ValueError for a bad horizon or variant.
    """
    return relaxation(problem_or_spec, belief, horizon, variant).minimum(refine)


def whittle_bound(
    problem_or_spec: MOMDP | Monitoring,
    belief: Belief | None = None,
    horizon: int = 1,
    variant: str = "plain",
    refine: bool = True,
) -> tuple[InfoNumber, Fraction]:
    """(min_lambda B(lambda), its lambda): the valid upper bound on V*_t(b) (variant "k": tighter).

    See :func:`lagrangian_minimum` for how the minimum is searched.
    """
    found = lagrangian_minimum(problem_or_spec, belief, horizon, variant, refine)
    return found.value, found.lam
