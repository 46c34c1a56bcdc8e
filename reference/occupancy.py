"""The per-cell occupancy relaxation: an LP upper bound on V* that keeps the movement.

The LP (issue 12).  At a factored belief b = (x, p_1 x ... x p_M) with t
remaining decisions, steps s = 0..t-1, arms c (one per action of A-hat: the
cells of the monitoring domain; block Y_c, belief factor p_c, sense kernel
w_c, rest kernel r_c, observation p(z' | y_c'), as in reference/whittle.py
note (i)), give every arm c its own copy of the agent.  The copy's state at
step s is (s, y, n): y the agent's internal state (the cell it stands on),
n a node of arm c's own belief tree (a belief of block c alone; equal
beliefs are one node).  Its action is a in A(y); then y moves to f_a(y)
(= a in monitoring) and n moves by

    K_c(n' | n, a) = sum_{z: tau_c(n, z) = n'} p(z | n)   if a = c   (sense: eq. 1)
                   = 1[n' = r_c n]                          if a != c  (rest),

with r_c the identity in Case 1 (unsensed n stays) and r_c = w_c in Case 2
(unsensed cells drift).  Variables rho_c(s, y, n, a) >= 0 for every state
(s, y, n) the copy can reach from (0, x, p_c) and a in A(y), and
pi(s, y, a) (free; >= 0 is implied).

    maximise    sum_c sum_s gamma^s sum_{y, n} R_c(n) rho_c(s, y, n, c)               (O0)
    subject to  sum_a rho_c(0, y, n, a) = 1[(y, n) = (x, p_c)]                         (O1)
                sum_a rho_c(s, y', n', a)
                    = sum_{(y, a): f_a(y) = y'} sum_n K_c(n' | n, a) rho_c(s-1, y, n, a)
                                                                   (s = 1..t-1)  (O2)
                sum_n rho_c(s, y, n, a) = pi(s, y, a)     for every c, s, y, a in A(y)  (O3)

R_c(n) = I(Y_c'; Z') at the predictive belief w_c n (eq. 2; an information
number, exact), the reward of sensing c (eq. 10: R(b, c) depends on p_c
only).  The sum over y in (O0) runs over the y with c in A(y).  An (s, y)
pair that copy c reaches is reached by every copy (the agent's movement does
not depend on the arm), and (O1)-(O3) give each copy the same mass
sum_n sum_a rho_c(s, y, n, a) at (s, y); so (O3) for all but one action of
A(y) implies it for the last one, and :class:`OccupancyLP` drops that row
(the program is the same).

The k-step reach limit appears by itself: rho_c(s, y, ., .) is 0 unless
y in F^s({x}) (eqs. 4-5; by (O1)-(O2) mass only flows along f), so arm c
earns nothing before the first step at which c is in some A(y) with y
reachable: earliest(c) of reference/whittle.py note (iv).

The Lagrangian dual of (O3).  With multipliers mu_c(s, y, a) for (O3) the
pi-columns force sum_c mu_c(s, y, a) = 0, and for such mu

    L(mu)         = sum_c V_c(0, x, p_c),                                          (O4)
    V_c(s, y, n)  = max_{a in A(y)} [ gamma^s R_c(n) 1[a = c] - mu_c(s, y, a)
                                      + sum_{n'} K_c(n' | n, a) V_c(s+1, f_a(y), n') ],
    V_c(t, ., .)  = 0,

one backward pass per cell over its (s, y, n) states.  (V, mu) is a feasible
point of the LP dual (min sum_c V_c(0, x, p_c) s.t. every constraint of the
max above; the V of (O4) is its smallest choice for the given mu), so
L(mu) >= LP optimum for EVERY mu with sum_c mu_c = 0 (weak duality), and
min_mu L(mu) = LP optimum (strong duality).  A parametrisation
mu_c(s, y, a) = k(s, y, a) mu'_c(s, y, a) with fixed k > 0 (e.g. gamma^s) spans
the same bounds; only sum_c mu_c(s, y, a) = 0 is required.  The fast solver's
multipliers mu(s, y, a) per cell are these.

Claim: V*_t(b) <= LP optimum <= L(mu) for every sum-zero mu, and
LP optimum <= B_k(lambda) <= B(lambda) of reference/whittle.py for every
lambda.

(i) Any real policy gives a feasible point of the same value (Adelman and
    Mersereau 2008, "Relaxations of weakly coupled stochastic dynamic
    programs"; Whittle 1988; Hawkins 2003 for the Lagrangian of (O3)).  Let
    pi be any policy of P (history-dependent, randomised) and set
    rho_c(s, y, n, a) = P(x_s = y, p_{c,s} = n, a_s = a), pi(s, y, a) =
    P(x_s = y, a_s = a).  (O3) holds by marginalising n.  (O1) holds at
    s = 0.  For (O2): by whittle.py note (i) every belief of the tree is
    factored and the factor of block c moves, given the history h_s and
    a_s = a, by K_c(. | p_{c,s}, a): for a = c the next observation has law
    p(z' | p_{c,s}) (it depends on block c alone), for a != c the factor
    moves by r_c.  So P(p_{c,s+1} = n' | h_s, a_s) = K_c(n' | p_{c,s}, a_s),
    and summing over the histories with x_s = y, p_{c,s} = n, a_s = a gives
    (O2) (x_{s+1} = f_{a_s}(x_s) is deterministic).  The cells are
    independent given the actions in exactly this sense.  The value:
    R(b_s, a_s) = R_{a_s}(p_{a_s, s}) (eq. 10), so
    V^pi = sum_s gamma^s E[R(b_s, a_s)] = sum_c sum_s gamma^s
    sum_{y, n} R_c(n) rho_c(s, y, n, c), which is (O0).  Hence
    V* = max_pi V^pi <= LP optimum.  Checked exactly by
    proofs_check/test_occupancy.py (``test_bound_holds_*``): certified
    L(mu) >= V* on random Case 1, Case 2 and factored MOMDP instances and on
    every stored counterexample.
(ii) At least as tight as the Lagrangian bounds (Whittle 1988).  For lambda
    rational set mu^lambda_c(s, y, a) = gamma^s lambda (1[a = c] - 1/M)
    (sum-zero: every action senses exactly one arm).  Then copy c's
    problem in (O4) is arm c's problem (L2) of whittle.py with reward
    R_c - lambda when sensed, plus the constant lambda sum_s gamma^s / M,
    restricted to the sensing patterns the agent's movement allows; that
    restriction includes note (iv)'s (never before earliest(c)).  A copy
    policy is a randomised history-dependent arm policy (y is internal
    randomness), so V_c(0, x, p_c) <= W_c^k(lambda) + lambda sum gamma^s / M
    and L(mu^lambda) <= B_k(lambda) <= B(lambda).  Checked by
    ``test_whittle_multipliers`` (certified, random lambda) and
    ``test_at_least_as_tight_as_lagrangian``.
(iii) The certificate.  :func:`occupancy_bound` solves the LP in float
    (HiGHS via scipy.optimize.linprog), reads the multipliers of (O3),
    rounds them to rationals and restores sum_c mu_c = 0 exactly (the last
    arm takes minus the sum of the others), and evaluates L(mu) by (O4) in
    exact arithmetic: every max is a certified comparison of information
    numbers, so V is exactly dual feasible (:meth:`OccupancyLP.check_dual`
    re-checks every dual constraint) and ``upper`` = L(mu) is a certified
    upper bound on the LP optimum, hence on V*.  It also evaluates
    L(mu^lambda) at the Lagrangian minimiser of whittle.py (variant k) and
    keeps the certified smaller value, so ``upper`` <= B_k(lambda*) holds by
    (ii) even where the float solve is off.  A certified lower bound on the
    LP optimum comes from the float primal made exactly feasible
    (:meth:`OccupancyLP.repair`, exact rationals; checked by
    :meth:`OccupancyLP.check_primal`): ``lower`` <= LP optimum <= ``upper``,
    and ``lower`` > V* certifies that the relaxation is not exact.

References: D. Adelman and A. J. Mersereau, "Relaxations of weakly coupled
stochastic dynamic programs", Operations Research 56(3), 2008; P. Whittle,
"Restless bandits: activity allocation in a changing world", J. Appl. Prob.
25A, 1988; J. T. Hawkins, "A Lagrangian decomposition approach to weakly
coupled dynamic optimization problems and its applications", PhD thesis,
MIT, 2003.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction

from mabsense.core import check_horizon
from mabsense.reference.belief import Belief, initial_belief
from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import ZERO, InfoNumber, compare
from mabsense.reference.model import MOMDP
from mabsense.reference.whittle import (
    Arm,
    arms_from_momdp,
    arms_from_monitoring,
    lagrangian_minimum,
)

__all__ = [
    "MAX_COLUMNS",
    "Agent",
    "OccupancyBound",
    "OccupancyLP",
    "exact_command_values",
    "float_policy",
    "occupancy_bound",
    "occupancy_lp",
    "occupancy_lp_from",
    "whittle_multipliers",
]

#: The exact reference refuses occupancy LPs with more columns than this.
MAX_COLUMNS = 400_000
#: Float multipliers are rounded to multiples of 2^-MU_BITS before the exact pass.
MU_BITS = 60
#: Float policy shares are rounded to multiples of 2^-SHARE_BITS by the repair.
SHARE_BITS = 40

Number = InfoNumber | Fraction
#: mu_c(s, y, a), keyed (c, s, y, a); missing keys are 0.
Multipliers = Mapping[tuple[int, int, Hashable, Hashable], Number]


@dataclass(frozen=True)
class Agent:
    """The agent's part of the problem: A(y), f_a(y), and the arm each action senses.

    Attributes:
        actions: A(y) for every internal state y, in tie-break order.
        successor: f_a(y), keyed (y, a).
        arm: the index (into the arms) of the block Y_a that action a senses.
    """

    actions: Mapping[Hashable, tuple[Hashable, ...]]
    successor: Mapping[tuple[Hashable, Hashable], Hashable]
    arm: Mapping[Hashable, int]

    @classmethod
    def of(cls, problem: MOMDP | Monitoring) -> Agent:
        """The agent of a MOMDP (arms in ``action_order``) or of a monitoring instance."""
        if isinstance(problem, Monitoring):
            cells = range(problem.cells)
            actions = {x: problem.actions(x) for x in cells}
            successor = {(x, a): a for x in cells for a in actions[x]}
            return cls(actions, successor, {a: a for a in cells})
        return cls(
            dict(problem.actions),
            dict(problem.successor),
            {a: i for i, a in enumerate(problem.action_order)},
        )


@dataclass(frozen=True)
class _State:
    """One state (s, y, n) of a copy, with its moves: a -> ((K, next state index), ...)."""

    step: int
    y: Hashable
    node: tuple[Fraction, ...]
    moves: tuple[tuple[Hashable, tuple[tuple[Fraction, int], ...]], ...]


@dataclass(frozen=True)
class _Copy:
    """Copy c of the agent: its reachable states, in order of step (state 0 is the root)."""

    arm: Arm
    states: tuple[_State, ...]
    index: Mapping[tuple[int, Hashable, tuple[Fraction, ...]], int]


def _build_copy(c: int, arm: Arm, agent: Agent, x: Hashable, horizon: int) -> _Copy:
    """Enumerate copy c's states forward from (0, x, p_c) (O1-O2)."""
    index: dict[tuple[int, Hashable, tuple[Fraction, ...]], int] = {(0, x, arm.belief): 0}
    keys = [(0, x, arm.belief)]
    moves: list[tuple] = []
    columns = 0
    i = 0
    while i < len(keys):
        s, y, n = keys[i]
        out = []
        for a in agent.actions[y]:
            nxt = []
            if s + 1 < horizon:
                y2 = agent.successor[(y, a)]
                kids = arm.sensed(n) if agent.arm[a] == c else ((Fraction(1), arm.rested(n)),)
                merged: dict[int, Fraction] = {}
                for p, n2 in kids:
                    key = (s + 1, y2, n2)
                    if key not in index:
                        index[key] = len(keys)
                        keys.append(key)
                    merged[index[key]] = merged.get(index[key], Fraction(0)) + p
                nxt = sorted(merged.items())
            out.append((a, tuple((p, j) for j, p in nxt)))
        moves.append(tuple(out))
        i += 1
        columns += len(out)
        if columns > MAX_COLUMNS:
            raise ValueError(
                f"horizon: copy {c} of the occupancy LP at horizon {horizon} has more than "
                f"{MAX_COLUMNS} columns; the exact reference refuses it"
            )
    states = tuple(_State(s, y, n, mv) for (s, y, n), mv in zip(keys, moves, strict=True))
    return _Copy(arm, states, index)


def _sum_zero(mu: Multipliers) -> None:
    """Raise ValueError unless sum_c mu_c(s, y, a) = 0 exactly for every (s, y, a)."""
    totals: dict[tuple, Number] = {}
    for (_, s, y, a), value in mu.items():
        totals[(s, y, a)] = totals.get((s, y, a), ZERO) + value
    for key, total in totals.items():
        if total != 0:
            raise ValueError(f"mu: sum over the arms at (s, y, a) = {key} is {total}, not 0")


@dataclass(frozen=True)
class OccupancyLP:
    """The occupancy LP (O0)-(O3) at one belief and horizon, exactly.

    Attributes:
        copies: one copy of the agent per arm (its states (s, y, n) and moves).
        agent: A(y), f_a(y) and the arm of each action.
        discount: gamma.
        horizon: t, the remaining decisions.
        x: the agent's internal state at the belief.
    """

    copies: tuple[_Copy, ...]
    agent: Agent
    discount: Fraction
    horizon: int
    x: Hashable

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The arms, in order."""
        return tuple(copy.arm for copy in self.copies)

    @property
    def columns(self) -> int:
        """The number of rho variables."""
        return sum(len(st.moves) for copy in self.copies for st in copy.states)

    def gain(self, c: int, state: _State, a: Hashable) -> InfoNumber:
        """gamma^s R_c(n) 1[a = c], the objective coefficient (O0) of rho_c(s, y, n, a)."""
        if self.agent.arm[a] != c:
            return ZERO
        return self.copies[c].arm.reward(state.node) * self.discount**state.step

    def coupling_keys(self) -> list[tuple[int, Hashable, Hashable]]:
        """Every (s, y, a) of (O3), in order."""
        seen = dict.fromkeys(
            (st.step, st.y, a) for st in self.copies[0].states for a, _ in st.moves
        )
        return list(seen)

    # -- the dual (O4) ----------------------------------------------------------

    def dual_values(self, mu: Multipliers) -> list[list[InfoNumber]]:
        """V_c(s, y, n) of (O4) for every copy and state, exactly (certified maxima).

        Raises ValueError when mu is not sum-zero over the arms at some (s, y, a).
        """
        _sum_zero(mu)
        out = []
        for c, copy in enumerate(self.copies):
            values: list[InfoNumber] = [ZERO] * len(copy.states)
            for j in range(len(copy.states) - 1, -1, -1):
                values[j] = max_q(self._q_values(c, copy.states[j], values, mu))
            out.append(values)
        return out

    def _q_values(
        self, c: int, state: _State, values: Sequence[InfoNumber], mu: Multipliers
    ) -> list[InfoNumber]:
        qs = []
        for a, nxt in state.moves:
            q = self.gain(c, state, a) - mu.get((c, state.step, state.y, a), 0)
            for p, j in nxt:
                q = q + values[j] * p
            qs.append(q)
        return qs

    def dual_bound(self, mu: Multipliers) -> InfoNumber:
        """L(mu) of (O4): a certified upper bound on the LP optimum (and on V*)."""
        return sum((v[0] for v in self.dual_values(mu)), ZERO)

    def check_dual(self, mu: Multipliers, values: Sequence[Sequence[InfoNumber]]) -> None:
        """Check (V, mu) is dual feasible, every constraint by a certified comparison.

        Raises AssertionError naming the first violated constraint.
        """
        _sum_zero(mu)
        for c, copy in enumerate(self.copies):
            for j, st in enumerate(copy.states):
                for (a, _), q in zip(st.moves, self._q_values(c, st, values[c], mu), strict=True):
                    if compare(values[c][j], q) < 0:
                        raise AssertionError(f"dual constraint of copy {c} at {st.step, st.y, a}")

    # -- the primal -------------------------------------------------------------

    def check_primal(self, rho: Sequence[Sequence[Mapping[Hashable, Fraction]]]) -> InfoNumber:
        """The objective (O0) of rho, after checking (O1)-(O3) exactly.

        ``rho[c][j][a]`` is rho_c at copy c's state j and action a (Fractions
        >= 0).  Raises AssertionError naming the first violated constraint.
        """
        pi: dict[tuple, Fraction] = {}
        value = ZERO
        for c, copy in enumerate(self.copies):
            inflow = [Fraction(0)] * len(copy.states)
            inflow[0] = Fraction(1)
            columns: dict[tuple, Fraction] = {}
            for j, st in enumerate(copy.states):
                row = rho[c][j]
                if set(row) - {a for a, _ in st.moves}:
                    raise AssertionError(f"copy {c}, state {j}: an action outside A(y)")
                if any(not isinstance(v, Fraction) or v < 0 for v in row.values()):
                    raise AssertionError(f"copy {c}, state {j}: rho must be Fractions >= 0")
                if sum(row.values(), Fraction(0)) != inflow[j]:
                    raise AssertionError(f"flow (O1/O2) of copy {c} at {st.step, st.y}")
                for a, nxt in st.moves:
                    r = row.get(a, Fraction(0))
                    key = (st.step, st.y, a)
                    columns[key] = columns.get(key, Fraction(0)) + r
                    if r and self.agent.arm[a] == c:
                        value = value + self.gain(c, st, a) * r
                    for p, k in nxt:
                        inflow[k] += p * r
            if c and set(columns) != set(pi):
                raise AssertionError(f"copy {c} reaches other (s, y, a) than copy 0")
            for key, total in columns.items():
                if pi.setdefault(key, total) != total:
                    raise AssertionError(f"coupling (O3) of copy {c} at (s, y, a) = {key}")
        return value

    def repair(
        self, policy: Sequence[Sequence[Mapping[Hashable, Fraction]]]
    ) -> list[list[dict[Hashable, Fraction]]]:
        """An exactly feasible rho that follows a rational policy as closely as (O3) allows.

        ``policy[c][j]`` are weights >= 0 over the actions of copy c's state j
        (normalised here into sigma_c(a | j); uniform where they are all 0 or
        missing).  Forward, step by step: at each (s, y), with the exact masses
        m_c(j) that reach it (equal totals M for every copy),
        col_c(a) = sum_j m_c(j) sigma_c(a | j), mx(a) = max_c col_c(a),
        theta = M / sum_a mx(a) and

            rho_c(j, a) = theta m_c(j) (sigma_c(a | j) + (mx(a) - col_c(a)) / M):

        rows sum to m_c(j) and columns to pi(a) = theta mx(a) for every copy, all
        >= 0, so (O1)-(O3) hold exactly; where the copies' columns agree,
        theta = 1 and rho = m sigma.  Checked by ``test_repair_is_feasible``.
        """
        sigma = [
            [_normalised(policy[c][j], st) for j, st in enumerate(copy.states)]
            for c, copy in enumerate(self.copies)
        ]
        rho: list[list[dict[Hashable, Fraction]]] = [
            [{} for _ in copy.states] for copy in self.copies
        ]
        mass = [[Fraction(0)] * len(copy.states) for copy in self.copies]
        for m in mass:
            m[0] = Fraction(1)
        groups: dict[tuple[int, Hashable], list[list[int]]] = {}
        for c, copy in enumerate(self.copies):
            for j, st in enumerate(copy.states):
                groups.setdefault((st.step, st.y), [[] for _ in self.copies])[c].append(j)
        for (_, y), members in sorted(groups.items(), key=lambda item: item[0][0]):
            actions = self.agent.actions[y]
            cols = [
                {a: sum((mass[c][j] * sigma[c][j][a] for j in js), Fraction(0)) for a in actions}
                for c, js in enumerate(members)
            ]
            total = sum(cols[0].values(), Fraction(0))
            if total == 0:
                continue
            mx = {a: max(col[a] for col in cols) for a in actions}
            theta = total / sum(mx.values(), Fraction(0))
            for c, js in enumerate(members):
                extra = {a: (mx[a] - cols[c][a]) / total for a in actions}
                for j in js:
                    m = mass[c][j]
                    if not m:
                        continue
                    row = {a: theta * m * (sigma[c][j][a] + extra[a]) for a in actions}
                    rho[c][j] = {a: v for a, v in row.items() if v}
                    for a, nxt in self.copies[c].states[j].moves:
                        for p, k in nxt:
                            mass[c][k] += p * row[a]
        return rho


def float_policy(
    shares: Sequence[Sequence[Mapping[Hashable, float]]],
) -> list[list[dict[Hashable, Fraction]]]:
    """Float primal values as rational weights: rows scaled to max 1, steps of 2^-SHARE_BITS."""
    scale = 1 << SHARE_BITS
    out = []
    for rows in shares:
        copy_rows = []
        for row in rows:
            top = max((v for v in row.values() if math.isfinite(v)), default=0.0)
            copy_rows.append(
                {a: Fraction(round(max(v, 0.0) / top * scale)) for a, v in row.items()}
                if top > 0
                else {}
            )
        out.append(copy_rows)
    return out


def max_q(values: Sequence[InfoNumber]) -> InfoNumber:
    """The certified maximum of a non-empty list of exact numbers."""
    best = values[0]
    for v in values[1:]:
        if compare(v, best) > 0:
            best = v
    return best


def _normalised(weights: Mapping[Hashable, Fraction], state: _State) -> dict[Hashable, Fraction]:
    """sigma(a | state): the weights normalised over A(y) (uniform when they sum to 0)."""
    actions = [a for a, _ in state.moves]
    if set(weights) - set(actions):
        raise ValueError(f"policy: actions {set(weights) - set(actions)} are not in A({state.y!r})")
    if any(not isinstance(w, Fraction | int) or w < 0 for w in weights.values()):
        raise ValueError(f"policy: weights at {state.step, state.y} must be rationals >= 0")
    total = sum((Fraction(weights.get(a, 0)) for a in actions), Fraction(0))
    if not total:
        return {a: Fraction(1, len(actions)) for a in actions}
    return {a: Fraction(weights.get(a, 0)) / total for a in actions}


def occupancy_lp(
    problem_or_spec: MOMDP | Monitoring, belief: Belief | None = None, horizon: int = 1
) -> OccupancyLP:
    """Build the occupancy LP (O0)-(O3) at ``belief`` (default b_0) for ``horizon`` decisions.

    A monitoring instance with ``belief`` None is taken at (x0, prior) without
    building its joint model (any number of cells); a MOMDP (or a Belief of a
    monitoring instance's joint model) must decompose into arms
    (whittle.arms_from_momdp raises NotDecomposable naming the condition that
    fails).  Raises ValueError for a bad horizon or an LP above MAX_COLUMNS.
    """
    horizon = check_horizon(horizon)
    if isinstance(problem_or_spec, Monitoring) and belief is None:
        spec = problem_or_spec
        arms, x, gamma, agent = arms_from_monitoring(spec), spec.x0, spec.gamma, Agent.of(spec)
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
        agent = Agent.of(problem)
    else:
        raise TypeError(f"expected a MOMDP or a Monitoring, got {type(problem_or_spec).__name__}")
    return occupancy_lp_from(arms, agent, x, gamma, horizon)


def occupancy_lp_from(
    arms: Sequence[Arm], agent: Agent, x: Hashable, discount: Fraction, horizon: int
) -> OccupancyLP:
    """The occupancy LP of explicit arms and agent (every action must sense an arm).

    Raises ValueError when an action of ``agent`` names no arm or x has no actions.
    """
    horizon = check_horizon(horizon)
    if x not in agent.actions or not agent.actions[x]:
        raise ValueError(f"x: {x!r} is not an internal state with actions")
    for y, acts in agent.actions.items():
        for a in acts:
            if not 0 <= agent.arm.get(a, -1) < len(arms):
                raise ValueError(f"agent.arm: action {a!r} of A({y!r}) senses no arm")
    copies = tuple(_build_copy(c, arm, agent, x, horizon) for c, arm in enumerate(arms))
    return OccupancyLP(copies, agent, Fraction(discount), horizon, x)


def whittle_multipliers(lp: OccupancyLP, lam: Fraction) -> dict[tuple, Fraction]:
    """mu^lambda_c(s, y, a) = gamma^s lambda (1[a = c] - 1/M) of note (ii).

    L(mu^lambda) <= B_k(lambda) of reference/whittle.py (note (ii)).
    """
    m = len(lp.copies)
    mu = {}
    for s, y, a in lp.coupling_keys():
        w = lp.discount**s * Fraction(lam)
        for c in range(m):
            mu[(c, s, y, a)] = w * (int(lp.agent.arm[a] == c) - Fraction(1, m))
    return mu


# -- the float solve and the certificate (note (iii)) ----------------------------


@dataclass(frozen=True)
class FloatSolution:
    """The LP solved by HiGHS in float: the primal shares and the multipliers of (O3)."""

    value: float
    shares: list[list[dict[Hashable, float]]]
    mu: dict[tuple, float]
    rows: int
    columns: int


def solve_float(lp: OccupancyLP) -> FloatSolution:
    """Solve (O0)-(O3) with HiGHS (scipy.optimize.linprog, dual simplex), in float.

    (O3) is written against copy 0, sum_n rho_c - sum_n rho_0 = 0 for c >= 1
    (pi eliminated), without the implied row of the last action of each A(y).
    Raises RuntimeError when HiGHS does not report an optimum.
    """
    try:
        import numpy as np
        from scipy.optimize import linprog
        from scipy.sparse import coo_matrix
    except ImportError as error:  # pragma: no cover - scipy is in the test extra
        raise RuntimeError("the occupancy LP solver needs scipy: pip install scipy") from error
    cols: list[tuple[int, int, Hashable]] = []
    cost: list[float] = []
    rows_i: list[int] = []
    cols_j: list[int] = []
    vals: list[float] = []
    flow_row: list[list[int]] = []
    n_rows = 0
    for copy in lp.copies:
        flow_row.append(list(range(n_rows, n_rows + len(copy.states))))
        n_rows += len(copy.states)
    keys = lp.coupling_keys()
    last = {(s, y): lp.agent.actions[y][-1] for s, y, _ in keys}
    coupling = {k: i for i, k in enumerate(k for k in keys if k[2] != last[(k[0], k[1])])}
    m = len(lp.copies)
    coupling_row = {
        (c, k): n_rows + (c - 1) * len(coupling) + i
        for k, i in coupling.items()
        for c in range(1, m)
    }
    n_rows += (m - 1) * len(coupling)
    for c, copy in enumerate(lp.copies):
        for j, st in enumerate(copy.states):
            for a, nxt in st.moves:
                col = len(cols)
                cols.append((c, j, a))
                cost.append(-float(lp.gain(c, st, a)))
                rows_i.append(flow_row[c][j])
                vals.append(1.0)
                for p, k in nxt:
                    rows_i.append(flow_row[c][k])
                    vals.append(-float(p))
                key = (st.step, st.y, a)
                if key in coupling:
                    if c == 0:
                        for c2 in range(1, m):
                            rows_i.append(coupling_row[(c2, key)])
                            vals.append(-1.0)
                    else:
                        rows_i.append(coupling_row[(c, key)])
                        vals.append(1.0)
                cols_j.extend([col] * (len(rows_i) - len(cols_j)))
    b = np.zeros(n_rows)
    for c in range(m):
        b[flow_row[c][0]] = 1.0
    matrix = coo_matrix((vals, (rows_i, cols_j)), shape=(n_rows, len(cols))).tocsr()
    res = linprog(
        np.array(cost),
        A_eq=matrix,
        b_eq=b,
        bounds=(0, None),
        method="highs-ds",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )
    if res.status != 0:
        raise RuntimeError(f"HiGHS: {res.message}")
    shares: list[list[dict[Hashable, float]]] = [[{} for _ in copy.states] for copy in lp.copies]
    for (c, j, a), v in zip(cols, res.x, strict=True):
        shares[c][j][a] = float(v)
    dual = -np.asarray(res.eqlin.marginals)  # multipliers of the maximisation
    mu: dict[tuple, float] = {}
    for k in coupling:
        for c in range(1, m):
            mu[(c, *k)] = float(dual[coupling_row[(c, k)]])
    return FloatSolution(-float(res.fun), shares, mu, n_rows, len(cols))


def rational_multipliers(lp: OccupancyLP, mu: Mapping[tuple, float]) -> dict[tuple, Fraction]:
    """Float mu_c (c >= 1) rounded to multiples of 2^-MU_BITS; mu_0 = -sum_{c>=1} mu_c exactly."""
    scale = 1 << MU_BITS
    out: dict[tuple, Fraction] = {}
    for s, y, a in lp.coupling_keys():
        total = Fraction(0)
        for c in range(1, len(lp.copies)):
            value = mu.get((c, s, y, a), 0.0)
            if not math.isfinite(value):
                raise ArithmeticError(f"HiGHS returned a non-finite multiplier at {s, y, a}")
            q = Fraction(round(value * scale), scale)
            out[(c, s, y, a)] = q
            total += q
        out[(0, s, y, a)] = -total
    return out


@dataclass(frozen=True)
class OccupancyBound:
    """The certified occupancy bound at one belief: lower <= LP optimum <= upper.

    Attributes:
        upper: a certified upper bound on the LP optimum (hence on V*): the
            certified smaller of L(mu) at HiGHS' multipliers and at
            mu^lambda* (note (iii)).
        lower: a certified lower bound on the LP optimum: the exact objective
            of an exactly feasible primal (the repaired float primal).
        float_value: the LP optimum reported by HiGHS (a float view).
        lam: lambda* of the Lagrangian (variant k) used for the fallback
            multipliers, or None when not used.
        mu: the exact multipliers giving ``upper``.
        rho: the exactly feasible primal giving ``lower``.
        rows: the rows of the float LP.
        columns: the rho variables.
    """

    upper: InfoNumber
    lower: InfoNumber
    float_value: float
    lam: Fraction | None
    mu: dict[tuple, Fraction]
    rho: list[list[dict[Hashable, Fraction]]]
    rows: int
    columns: int


def occupancy_bound(
    problem_or_spec: MOMDP | Monitoring,
    belief: Belief | None = None,
    horizon: int = 1,
    *,
    lagrangian: bool = True,
) -> OccupancyBound:
    """The occupancy LP's certified bracket [lower, upper]; V* <= upper always (note (iii)).

    ``lagrangian`` also evaluates L(mu^lambda*) at the whittle-k minimiser, so
    that upper <= B_k(lambda*) whatever the float solve does.
    """
    lp = occupancy_lp(problem_or_spec, belief, horizon)
    found = solve_float(lp)
    mu = rational_multipliers(lp, found.mu)
    upper = lp.dual_bound(mu)
    lam = None
    if lagrangian:
        lam = lagrangian_minimum(problem_or_spec, belief, horizon, "k").lam
        fallback = whittle_multipliers(lp, lam)
        other = lp.dual_bound(fallback)
        if compare(other, upper) < 0:
            upper, mu = other, fallback
    rho = lp.repair(float_policy(found.shares))
    lower = lp.check_primal(rho)
    if compare(lower, upper) > 0:
        raise ArithmeticError("occupancy certificate: primal value above the dual bound")
    return OccupancyBound(upper, lower, found.value, lam, mu, rho, found.rows, found.columns)


def exact_command_values(spec: Monitoring, horizon: int) -> dict[str, InfoNumber]:
    """``mabsense exact --occupancy``: B_occupancy (certified upper) and B_occupancy_lower.

    Raises mabsense.options.UsageError when scipy (HiGHS) is not installed.
    """
    from mabsense.options import UsageError

    try:
        import scipy.optimize  # noqa: F401
    except ImportError:
        raise UsageError("--occupancy needs scipy (a dependency: pip install -e .)") from None
    try:
        found = occupancy_bound(spec, None, horizon)
    except (RuntimeError, ArithmeticError) as error:
        raise UsageError(f"--occupancy: the LP solve failed ({error})") from None
    return {"B_occupancy": found.upper, "B_occupancy_lower": found.lower}
