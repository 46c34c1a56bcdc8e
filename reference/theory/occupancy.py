"""When is the occupancy relaxation exact?  Proofs, certified search, counterexamples.

Theorem 1 (one arm).  With a single arm the LP (O0)-(O3) of
reference/occupancy.py has one copy and no coupling, and the copy's states
(s, y, n) are the belief states of the problem itself; (O1)-(O2) is the
occupancy polytope of that finite-horizon MDP, whose LP optimum is its
optimal value (Manne 1960; Puterman 1994, Section 6.9).  Certificate:
L(0) = V* exactly (the DP (O4) with mu = 0 is value iteration).  Checked by
proofs_check/test_occupancy.py::test_one_arm_is_exact.

Theorem 2 (two decisions).  If the internal state reveals the last action
(a -> f_a(x) is injective on A(x); f_a(x) = a in the monitoring domain and in
the random MOMDPs of ``random_problems``), then LP = V* for t <= 2 decisions,
in Case 1, Case 2 and any factored MOMDP.  Proof, by an explicit dual point
(:func:`two_step_multipliers`): at step 1 the agent stands on y = f_{a_0}(x),
which names the arm i(y) of a_0.  Every other copy has one node there (its
factor after a rest); give it mu_c(1, y, a) = gamma R_c(n_c) 1[a = c], so
all its actions are worth 0, and let copy i(y) carry
mu_i(1, y, a) = - sum_{c != i} mu_c(1, y, a): its Q-values become
gamma times the real one-step rewards at the real belief after (a_0, z_0),
so V_i(1, y, n) = gamma V*_1(b_1).  At step 0 set
mu_c(0, x, a) = Q*_2(b, a) (1[a = c] - 1/M): every copy's actions are then
worth Q*_2(b, a) / M, and L(mu) = V*_2(b).  Weak duality gives LP <= V*,
(i) of reference/occupancy.py gives LP >= V*.  Checked exactly (L(mu) = V*
as information numbers) by ``test_two_decisions_are_exact``.

Theorem 3 (no re-sensing).  Let d_c(s) = r_c^s p_c be arm c's factor at
step s if it was never sensed.  If in every copy c every state (s, y, n) with
c in A(y) has n = d_c(s) (no arm can be sensed again after its belief was
moved by its own observation: in particular if no agent path senses an arm
twice), then LP = V* = the best open-loop value.  Proof: the copy rewards
are then g(s, a) = gamma^s R_a(d_a(s)), functions of (s, a) alone; with
mu_c(s, y, a) = g(s, a) (1[a = c] - 1/M) (:func:`no_resense_multipliers`)
every copy's DP is the best path of sum_s g(s, a_s) / M, so L(mu) is the
best open-loop value, which a real policy attains: V* <= LP <= L(mu) <= V*.
The monitoring domain always allows staying (a revisit), so Theorem 3 needs
another agent: a one-way ring (A(x) = {x + 1, x + 2} mod L, no revisit
before 2(t - 1) >= L; :func:`ring_lp`); checked exactly by
``test_no_resensing_is_exact``.  We have no proof of the converse (that a
gap needs the LP optimum to re-sense: a primal without re-sensing still has
pi mixing agent paths that re-sense some other arm, where R_c(d_c(s)) is not
the real reward); :func:`resense_mass` measures it on the LP optimum, as an
observation.

Not exact in general.  From two arms and three decisions on, a copy may
correlate the agent's moves with its own cell's observations, and several
copies may do so at once with only the marginals pi(s, y, a) shared: with
cells 0 and 1, sensing 0 then 1, copy 0 can send the agent back to 0 when
z_0 was informative and copy 1 to 1 when z_1 was, each with the right
marginal, which no real policy can do for both.  By Theorems 1 and 2 a
counterexample has at least two arms and three decisions;
:func:`smallest_counterexample` finds one with exactly that size, certified
(a primal point of exact value > V*), and stores it under
proofs_check/counterexamples/occupancy/.  :func:`characterise` measures,
on seeded random instances, where the LP is exact within a certified
tolerance and where a gap is certified, by graph, horizon and case; the
section of reports/theory.md is :func:`report_section`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Hashable, Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import networkx as nx
import numpy as np
from tabulate import tabulate

from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import ZERO, InfoNumber, compare, ln, sign
from mabsense.reference.occupancy import (
    OccupancyBound,
    OccupancyLP,
    max_q,
    occupancy_bound,
    occupancy_lp,
)
from mabsense.reference.problem_file import dumps, load_with_notes
from mabsense.reference.theory.random_problems import NumpySource, Source, fraction

__all__ = [
    "GRAPHS",
    "TOLERANCE",
    "Cell",
    "characterise",
    "exact_q_values",
    "first_sense_nodes",
    "no_resense_multipliers",
    "occupancy_instance",
    "report_section",
    "resense_mass",
    "ring_lp",
    "smallest_counterexample",
    "store",
    "two_step_multipliers",
    "verify",
]

#: "Exact within tolerance" means upper - V* <= TOLERANCE, certified.
TOLERANCE = Fraction(1, 10**12)
#: A primal "re-senses" when its mass on sensing at a node other than d_c(s) exceeds this.
RESENSE_THRESHOLD = 1e-9
#: Where the occupancy counterexamples are stored (apart from the greedy ones).
FOLDER = Path("proofs_check") / "counterexamples" / "occupancy"


# -- exact V* on the factored belief (Corollary 1) -------------------------------


def exact_q_values(lp: OccupancyLP) -> dict[Hashable, InfoNumber]:
    """Q*_t(b, a) for a in A(x) at the LP's belief, by exact value iteration on factors.

    The belief stays factored (reference/whittle.py note (i)), so a belief is
    (y, one node per arm): sensing a moves arm(a)'s node to tau(n, z) with
    probability p(z | n) and every other node by its rest kernel; the reward
    is R_{arm(a)}(n) (eq. 10).  Memoised over (remaining decisions, y,
    nodes); every max is certified.  Equal to value_iteration on the joint
    model (tests/test_occupancy_reference.py::test_factored_values_match).
    """
    arms, agent, gamma = lp.arms, lp.agent, lp.discount
    memo: dict[tuple, InfoNumber] = {}

    def q(h: int, y: Hashable, nodes: tuple, a: Hashable) -> InfoNumber:
        c = agent.arm[a]
        value = arms[c].reward(nodes[c])
        if h > 1:
            y2 = agent.successor[(y, a)]
            rested = tuple(arm.rested(n) for arm, n in zip(arms, nodes, strict=True))
            future = ZERO
            for p, child in arms[c].sensed(nodes[c]):
                nxt = (*rested[:c], child, *rested[c + 1 :])
                future = future + v(h - 1, y2, nxt) * p
            value = value + future * gamma
        return value

    def v(h: int, y: Hashable, nodes: tuple) -> InfoNumber:
        key = (h, y, nodes)
        if key not in memo:
            memo[key] = max_q([q(h, y, nodes, a) for a in agent.actions[y]])
        return memo[key]

    root = tuple(arm.belief for arm in arms)
    return {a: q(lp.horizon, lp.x, root, a) for a in agent.actions[lp.x]}


def exact_value(lp: OccupancyLP) -> InfoNumber:
    """V*_t(b) at the LP's belief (:func:`exact_q_values`)."""
    return max_q(list(exact_q_values(lp).values()))


# -- Theorem 2: the explicit dual point -------------------------------------------


def two_step_multipliers(lp: OccupancyLP) -> dict[tuple, InfoNumber]:
    """The sum-zero mu of Theorem 2 with L(mu) = V*, for t <= 2 decisions.

    Raises ValueError when t > 2 or when f_a(x) does not name a (two actions
    of A(x) lead to the same state).
    """
    if lp.horizon > 2:
        raise ValueError(f"horizon: Theorem 2 is about t <= 2 decisions, got {lp.horizon}")
    agent, m = lp.agent, len(lp.copies)
    landing = [agent.successor[(lp.x, a)] for a in agent.actions[lp.x]]
    if len(set(landing)) != len(landing):
        raise ValueError("successor: two actions of A(x) lead to the same state (Theorem 2)")
    q_star = exact_q_values(lp)
    mu: dict[tuple, InfoNumber] = {}
    for a, q in q_star.items():
        for c in range(m):
            mu[(c, 0, lp.x, a)] = q * (int(agent.arm[a] == c) - Fraction(1, m))
    if lp.horizon == 2:
        for a0 in agent.actions[lp.x]:
            y, informed = agent.successor[(lp.x, a0)], agent.arm[a0]
            for a in agent.actions[y]:
                total = ZERO
                for c, copy in enumerate(lp.copies):
                    if c == informed:
                        continue
                    (node,) = {st.node for st in copy.states if st.step == 1 and st.y == y}
                    value = copy.arm.reward(node) * lp.discount if agent.arm[a] == c else ZERO
                    mu[(c, 1, y, a)] = value
                    total = total + value
                mu[(informed, 1, y, a)] = -total
    return mu


# -- Theorem 3: no re-sensing ------------------------------------------------------


def first_sense_nodes(lp: OccupancyLP) -> list[list[tuple[Fraction, ...]]]:
    """d_c(s) = r_c^s p_c for every arm c and step s (the factor of a never-sensed arm)."""
    out = []
    for arm in lp.arms:
        nodes = [arm.belief]
        for _ in range(lp.horizon - 1):
            nodes.append(arm.rested(nodes[-1]))
        out.append(nodes)
    return out


def no_resense_multipliers(lp: OccupancyLP) -> dict[tuple, InfoNumber]:
    """The sum-zero mu of Theorem 3, mu_c(s, y, a) = g(s, a) (1[a = c] - 1/M).

    Raises ValueError when some copy can sense its arm at a node other than d_c(s).
    """
    first = first_sense_nodes(lp)
    for c, copy in enumerate(lp.copies):
        for st in copy.states:
            senses = any(lp.agent.arm[a] == c for a, _ in st.moves)
            if senses and st.node != first[c][st.step]:
                raise ValueError(f"copy {c} can sense its arm again at step {st.step} (Theorem 3)")
    m = len(lp.copies)
    mu: dict[tuple, InfoNumber] = {}
    for s, y, a in lp.coupling_keys():
        i = lp.agent.arm[a]
        g = lp.arms[i].reward(first[i][s]) * lp.discount**s
        for c in range(m):
            mu[(c, s, y, a)] = g * (int(i == c) - Fraction(1, m))
    return mu


def resense_mass(lp: OccupancyLP, rho: list[list[dict[Hashable, Fraction]]]) -> Fraction:
    """The exact mass of a primal on sensing an arm at a node other than d_c(s)."""
    first = first_sense_nodes(lp)
    total = Fraction(0)
    for c, copy in enumerate(lp.copies):
        for j, st in enumerate(copy.states):
            if st.node != first[c][st.step]:
                total += sum((v for a, v in rho[c][j].items() if lp.agent.arm[a] == c), Fraction(0))
    return total


def ring_lp(spec: Monitoring, horizon: int, steps: tuple[int, ...] = (1, 2)) -> OccupancyLP:
    """The occupancy LP of ``spec``'s cells on a one-way ring: A(x) = {x + k mod M : k in steps}.

    The graph of ``spec`` is ignored (its cells, chains, sensor and prior are used).
    """
    from mabsense.reference.occupancy import Agent, occupancy_lp_from
    from mabsense.reference.whittle import arms_from_monitoring

    m = spec.cells
    actions = {x: tuple(sorted({(x + k) % m for k in steps})) for x in range(m)}
    agent = Agent(
        actions, {(x, a): a for x in actions for a in actions[x]}, {a: a for a in range(m)}
    )
    return occupancy_lp_from(arms_from_monitoring(spec), agent, spec.x0, spec.gamma, horizon)


# -- instances -------------------------------------------------------------------

#: The graphs of the characterisation: name -> (graph, grid).
GRAPHS: dict[str, tuple[nx.Graph, tuple[int, int] | None]] = {
    "one cell": (grid_graph(1, 1), (1, 1)),
    "path 2": (grid_graph(2, 1), (2, 1)),
    "path 3": (grid_graph(3, 1), (3, 1)),
    "grid 2x2": (grid_graph(2, 2), (2, 2)),
    "path 4": (grid_graph(4, 1), (4, 1)),
    "grid 3x2": (grid_graph(3, 2), (3, 2)),
    "grid 3x3": (grid_graph(3, 3), (3, 3)),
}

#: Parameter families: name -> (unsensed, p01 range, p11 range, noise, gamma).
#: "any" draws everything; the others are the paper's Section VI parameters.
FAMILIES: dict[str, tuple[str, tuple, tuple, Fraction | None, Fraction | None]] = {
    "Case 1, any parameters": ("stationary", (0, 1), (0, 1), None, None),
    "Case 1, the paper's parameters": (
        "stationary",
        (0, Fraction(1, 5)),
        (Fraction(4, 5), 1),
        Fraction(1, 20),
        Fraction(19, 20),
    ),
    "Case 2 medium, the paper's parameters": (
        "same",
        (Fraction(1, 5), Fraction(2, 5)),
        (Fraction(3, 5), Fraction(4, 5)),
        Fraction(1, 20),
        Fraction(19, 20),
    ),
}


def occupancy_instance(source: Source, graph_name: str, family: str) -> Monitoring:
    """A random monitoring instance on GRAPHS[graph_name] with FAMILIES[family] parameters."""
    graph, grid = GRAPHS[graph_name]
    unsensed, r01, r11, noise, gamma = FAMILIES[family]
    m = graph.number_of_nodes()
    lo01, hi01 = (Fraction(v) for v in r01)
    lo11, hi11 = (Fraction(v) for v in r11)
    half = Fraction(1, 2)
    below = Fraction(49, 100)
    return Monitoring.from_graph(
        graph,
        x0=source.integer(0, m - 1),
        prior=[fraction(source) for _ in range(m)],
        sensed=[(fraction(source, lo01, hi01), fraction(source, lo11, hi11)) for _ in range(m)],
        unsensed=unsensed,
        q_minus=fraction(source, Fraction(0), below) if noise is None else noise,
        q_plus=fraction(source, Fraction(0), below) if noise is None else noise,
        gamma=fraction(source, half, Fraction(1)) if gamma is None else gamma,
        grid=grid,
    )


# -- one instance: the verdict ------------------------------------------------------


@dataclass(frozen=True)
class Verdict:
    """The occupancy LP against V* on one instance and horizon."""

    problem: Monitoring
    horizon: int
    v_star: InfoNumber
    bound: OccupancyBound

    @property
    def gap_certified(self) -> bool:
        """lower > V*: the LP optimum exceeds V* (certified)."""
        return compare(self.bound.lower, self.v_star) > 0

    @property
    def exact_within_tolerance(self) -> bool:
        """upper - V* <= TOLERANCE (certified): LP = V* to within TOLERANCE."""
        return compare(self.bound.upper - self.v_star, TOLERANCE) <= 0

    @property
    def relative_gap(self) -> float:
        """(LP - V*) / V* from the certified lower bound (a float view; 0 if V* = 0)."""
        v = float(self.v_star)
        return float(self.bound.lower - self.v_star) / v if v > 0 else 0.0


def judge(problem: Monitoring, horizon: int) -> Verdict:
    """V* (exact, factored) and the certified occupancy bracket at b_0."""
    bound = occupancy_bound(problem, None, horizon, lagrangian=False)
    v_star = exact_value(occupancy_lp(problem, None, horizon))
    if compare(bound.upper, v_star) < 0:
        raise AssertionError(f"occupancy bound below V* on {problem}, T={horizon}")
    return Verdict(problem, horizon, v_star, bound)


# -- the smallest counterexample ----------------------------------------------------


def _rounded_shares(verdict: Verdict, digits: int) -> list[list[dict[Hashable, Fraction]]]:
    """The primal's policy shares rounded to denominators <= 10^digits (a compact witness)."""
    out = []
    for copy_rho in verdict.bound.rho:
        rows = []
        for row in copy_rho:
            total = sum(row.values(), Fraction(0))
            rows.append(
                {a: (v / total).limit_denominator(10**digits) for a, v in row.items()}
                if total
                else {}
            )
        out.append(rows)
    return out


@dataclass(frozen=True)
class Counterexample:
    """A certified instance with LP optimum > V*: a compact primal witness and its value."""

    problem: Monitoring
    horizon: int
    v_star: InfoNumber
    lower: InfoNumber
    upper: InfoNumber
    witness: list[list[dict[Hashable, Fraction]]]

    def notes(self) -> dict:
        """The ``notes`` object of the stored file."""
        lp = _lp(self.problem, self.horizon)
        policy = []
        for c, copy in enumerate(lp.copies):
            for j, st in enumerate(copy.states):
                for a, share in sorted(self.witness[c][j].items()):
                    node = [str(p) for p in st.node]
                    policy.append([c, st.step, st.y, node, a, str(share)])
        gap = self.lower - self.v_star
        return {
            "horizon": self.horizon,
            "occupancy": {
                "claim": "occupancy LP optimum = V*",
                "gap_exact": str(gap),
                "gap_terms": encode(gap),
                "gap_float": float(gap),
                "V_star": {
                    "exact": str(self.v_star),
                    "terms": encode(self.v_star),
                    "float": float(self.v_star),
                },
                "LP_lower": {"exact": str(self.lower), "float": float(self.lower)},
                "LP_upper_float": float(self.upper),
                "witness": "copy, step, y, node, action, share: the policy of each copy; "
                "OccupancyLP.repair of these shares is an exactly feasible primal",
                "policy": policy,
            },
        }


def encode(x: InfoNumber) -> dict[str, str]:
    """An exact number as data: {"1": rational part, "k": coefficient of ln k, ...}."""
    return {"1": str(x.rational), **{str(k): str(c) for k, c in x.logs.items()}}


def decode(data: dict[str, str]) -> InfoNumber:
    """The inverse of :func:`encode` (compared by value, whatever basis the logs use)."""
    total = ZERO + Fraction(data["1"])
    for k, c in data.items():
        if k != "1":
            total = total + ln(int(k)) * Fraction(c)
    return total


def _lp(problem: Monitoring, horizon: int) -> OccupancyLP:
    return occupancy_lp(problem, None, horizon)


def _witness_value(lp: OccupancyLP, witness: list) -> InfoNumber:
    """The exact objective of the repaired witness (checked feasible exactly)."""
    return lp.check_primal(lp.repair(witness))


def certify(verdict: Verdict) -> Counterexample:
    """A compact witness of LP > V*: the fewest digits whose repaired primal keeps 9/10 of the gap.

    The gap kept is certified against the float primal's exact repair
    (``verdict.bound.lower``); with 12 digits any certified gap is accepted.
    """
    lp = _lp(verdict.problem, verdict.horizon)
    full = verdict.bound.lower - verdict.v_star
    for digits in (1, 2, 3, 4, 6, 9, 12):
        witness = _rounded_shares(verdict, digits)
        lower = _witness_value(lp, witness)
        kept = lower - verdict.v_star
        if compare(kept, full * Fraction(9, 10)) >= 0 or (digits == 12 and sign(kept) > 0):
            return Counterexample(
                verdict.problem,
                verdict.horizon,
                verdict.v_star,
                lower,
                verdict.bound.upper,
                witness,
            )
    raise ArithmeticError("no compact witness beats V*")


def smallest_counterexample(
    rng: np.random.Generator, tries: int = 200, family: str = "Case 1, any parameters"
) -> tuple[Counterexample | None, int, int]:
    """A certified gap on two cells at three decisions (the smallest size possible).

    Theorems 1 and 2 rule out one arm and t <= 2.  Among the gaps found in
    ``tries`` seeded instances the one with the largest certified gap is
    kept.  Returns (counterexample or None, instances tried, certified gaps).
    """
    source = NumpySource(rng)
    best: Counterexample | None = None
    gaps = 0
    for _ in range(tries):
        verdict = judge(occupancy_instance(source, "path 2", family), 3)
        if verdict.gap_certified:
            gaps += 1
            found = certify(verdict)
            if best is None or compare(found.lower - found.v_star, best.lower - best.v_star) > 0:
                best = found
    return best, tries, gaps


def file_name(example: Counterexample) -> str:
    """A stable name: cells, horizon and a digest of the problem file."""
    digest = hashlib.sha256(dumps(example.problem).encode()).hexdigest()[:10]
    return f"m{example.problem.cells}-T{example.horizon}-{digest}.json"


def store(example: Counterexample, folder: str | Path = FOLDER) -> Path:
    """Write the counterexample as a problem file with its notes; returns the path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / file_name(example)
    path.write_text(dumps(example.problem, example.notes()), encoding="utf-8")
    return path


def verify(path: str | Path) -> tuple[InfoNumber, InfoNumber]:
    """Re-check a stored occupancy counterexample exactly; returns (V*, LP lower bound).

    V* by exact value iteration on the joint model; the stored policy is
    repaired into an exactly feasible primal and its exact objective must
    exceed V* by exactly the recorded gap.  Raises AssertionError otherwise.
    """
    from mabsense.reference.value_iteration import solve

    problem, notes = load_with_notes(path)
    horizon, record = notes["horizon"], notes["occupancy"]
    lp = _lp(problem, horizon)
    keyed = {
        (c, s, y, tuple(Fraction(p) for p in node)): {} for c, s, y, node, _, _ in record["policy"]
    }
    for c, s, y, node, a, share in record["policy"]:
        keyed[(c, s, y, tuple(Fraction(p) for p in node))][a] = Fraction(share)
    witness = [
        [keyed.get((c, st.step, st.y, st.node), {}) for st in copy.states]
        for c, copy in enumerate(lp.copies)
    ]
    lower = _witness_value(lp, witness)
    v_star = solve(problem.to_momdp(), horizon=horizon).value
    if v_star != decode(record["V_star"]["terms"]):
        raise AssertionError(f"{path}: V* = {v_star}, recorded {record['V_star']['exact']}")
    if sign(lower - v_star) <= 0:
        raise AssertionError(f"{path}: the witness does not beat V*")
    if lower - v_star != decode(record["gap_terms"]):
        raise AssertionError(f"{path}: gap {lower - v_star} != {record['gap_exact']}")
    return v_star, lower


# -- the characterisation -----------------------------------------------------------


@dataclass
class Cell:
    """One (graph, family, horizon) cell of the characterisation table.

    ``theorem`` counts the instances where Theorem 1 or 2 applies and its
    exact dual point gave L(mu) = V* exactly; ``theorem_failures`` those
    where it did not (none, if the theorems are right).
    """

    graph: str
    family: str
    horizon: int
    tried: int = 0
    exact: int = 0
    gaps: int = 0
    theorem: int = 0
    theorem_failures: int = 0
    below: int = 0
    resensing: int = 0
    gap_without_resensing: int = 0
    relative: list[float] = field(default_factory=list)

    @property
    def undecided(self) -> int:
        """Instances neither within TOLERANCE nor with a certified gap."""
        return self.tried - self.exact - self.gaps


#: (graph, largest horizon) of the default characterisation.
PLAN: tuple[tuple[str, int], ...] = (
    ("one cell", 4),
    ("path 2", 5),
    ("path 3", 4),
    ("grid 2x2", 5),
    ("path 4", 4),
    ("grid 3x2", 4),
    ("grid 3x3", 3),
)


def characterise(
    rng: np.random.Generator,
    per_cell: int,
    plan: tuple[tuple[str, int], ...] = PLAN,
    families: tuple[str, ...] = tuple(FAMILIES),
) -> Iterator[Cell]:
    """Certified verdicts on ``per_cell`` instances per (graph, family, horizon).

    The same instances serve every horizon of a (graph, family); each is
    judged at T = 1..max (:func:`judge`).
    """
    source = NumpySource(rng)
    for graph, top in plan:
        for family in families:
            cells = [Cell(graph, family, t) for t in range(1, top + 1)]
            for _ in range(per_cell):
                problem = occupancy_instance(source, graph, family)
                for cell in cells:
                    verdict = judge(problem, cell.horizon)
                    _check_theorems(cell, problem)
                    cell.below += compare(verdict.bound.upper, verdict.v_star) < 0
                    mass = resense_mass(_lp(problem, cell.horizon), verdict.bound.rho)
                    cell.resensing += mass > RESENSE_THRESHOLD
                    cell.gap_without_resensing += verdict.gap_certified and mass == 0
                    cell.tried += 1
                    cell.exact += verdict.exact_within_tolerance
                    cell.gaps += verdict.gap_certified
                    cell.relative.append(max(verdict.relative_gap, 0.0))
            yield from cells


def _check_theorems(cell: Cell, problem: Monitoring) -> None:
    """Theorems 1 and 2 where they apply: the exact dual point must give L(mu) = V*."""
    if problem.cells > 1 and cell.horizon > 2:
        return
    lp = _lp(problem, cell.horizon)
    mu = {} if problem.cells == 1 else two_step_multipliers(lp)
    ok = lp.dual_bound(mu) == exact_value(lp)
    cell.theorem += ok
    cell.theorem_failures += not ok


def report_section(
    cells: list[Cell], examples: list[tuple[str, Counterexample | None, Path | None]], command: str
) -> list[str]:
    """The occupancy section of reports/theory.md, from the results only."""
    lines = [
        "## When is the occupancy relaxation exact?",
        "",
        f"Generated by {command}. The LP (O0)-(O3) and its certificates are in "
        "reference/occupancy.py; the theorems and the search in reference/theory/occupancy.py. "
        "Each instance is judged with the certified bracket lower <= LP <= upper against exact "
        f"V*: *exact* means upper - V* <= {float(TOLERANCE):.0e} (certified), *gap* means "
        "lower > V* (certified); *theorem* counts the instances where Theorem 1 or 2 applies "
        "and its explicit dual point gives L(mu) = V* exactly (as information numbers). "
        "Instances are drawn per graph and parameter family and judged at every T "
        "(seeded; the same instances at every T).",
        "",
        "- Theorem 1 (one arm): LP = V* (the copy is the belief MDP itself).",
        "- Theorem 2 (t <= 2 decisions, the state reveals the last action): LP = V*, by an "
        "explicit dual point with L(mu) = V* exactly (Case 1, Case 2, factored MOMDPs).",
        "- Theorem 3 (no re-sensing: no arm can be sensed again after its own observation "
        "moved its belief): LP = V* = the best open-loop value, by an explicit dual point. "
        "The monitoring domain always allows re-sensing (staying), so Theorem 3 is checked "
        "on one-way rings.",
        "- Not exact in general. By Theorems 1-2 a counterexample has at least two cells and "
        "three decisions; certified ones of exactly that size (the largest gap found per "
        "parameter family):",
        "",
    ]
    for family, example, path in examples:
        if example is None:
            lines.append(f"  - {family}: none found in this run")
            continue
        p = example.problem
        gap = example.lower - example.v_star
        where = f" (`{path.as_posix()}`)" if path is not None else ""
        lines.append(
            f"  - {family}, {p.cells} cells, T = {example.horizon}{where}: "
            f"V* = {float(example.v_star):.9f}, certified LP >= {float(example.lower):.9f} "
            f"(relative gap >= {float(gap) / float(example.v_star):.3%}); "
            f"prior = {[str(q) for q in p.prior]}, w = {[(str(a), str(b)) for a, b in p.sensed]}, "
            f"q- = {p.q_minus}, q+ = {p.q_plus}, gamma = {p.gamma}, x0 = {p.x0}."
        )
    lines.append("")
    covered = [c for c in cells if c.theorem + c.theorem_failures]
    proved = sum(c.theorem for c in covered)
    lines += [
        f"Theorems 1-2 on this run's instances: the explicit dual point gave L(mu) = V* exactly "
        f"on {proved} of {sum(c.theorem + c.theorem_failures for c in covered)} (graph, "
        "parameters, T) instances with one cell or T <= 2. The rest, T >= 3 with two or more "
        "cells. *LP optimum re-senses* counts the instances whose (repaired) LP optimum puts "
        f"mass > {RESENSE_THRESHOLD:.0e} on sensing a cell after its own observation moved "
        "its belief (an observation, not a theorem: certified gaps on this run whose LP "
        f"optimum does not re-sense: {sum(c.gap_without_resensing for c in cells)}).",
        "",
    ]
    rows = []
    for c in cells:
        if c.theorem + c.theorem_failures:
            continue
        rel = c.relative
        rows.append(
            (
                c.graph,
                c.family,
                c.horizon,
                c.tried,
                c.exact,
                c.gaps,
                c.undecided,
                c.resensing,
                f"{np.mean(rel):.2e}" if rel else "-",
                f"{max(rel):.2e}" if rel else "-",
            )
        )
    headers = [
        "graph",
        "parameters",
        "T",
        "instances",
        "exact",
        "gap",
        "undecided",
        "LP optimum re-senses",
        "mean (LP-V*)/V*",
        "max (LP-V*)/V*",
    ]
    lines += [tabulate(rows, headers=headers, tablefmt="github"), ""]
    lines += ["Per parameter family, over every row above (T >= 3, two or more cells):", ""]
    for family in dict.fromkeys(c.family for c in cells):
        rows_f = [c for c in cells if c.family == family and not c.theorem + c.theorem_failures]
        rel = [r for c in rows_f for r in c.relative]
        gaps = sum(c.gaps for c in rows_f)
        lines.append(
            f"- {family}: certified gap on {gaps} of {sum(c.tried for c in rows_f)} instances, "
            f"exact on {sum(c.exact for c in rows_f)}; mean relative gap "
            f"{np.mean(rel) if rel else 0:.2e}, largest {max(rel, default=0):.2e}."
        )
    lines.append("")
    return lines


# -- mabsense theory --------------------------------------------------------------


def check_occupancy(seed: int, instances: int, folder: Path | None, show: bool) -> list:
    """The occupancy claims for ``mabsense theory``: ClaimResults and the report section.

    Seeds are derived from (seed, 12, ...) so the other checks' instances do
    not move.  The smallest-counterexample search tries 2 * instances // 3
    two-cell instances per family and stores the largest certified gap of each
    family under ``folder``/occupancy; the characterisation draws
    max(2, instances // 12) instances per (graph, family).
    """
    from tqdm import tqdm

    from mabsense.reference.theory.report import ClaimResult

    examples = []
    for i, family in enumerate(tqdm(FAMILIES, desc="occupancy: smallest gap", disable=not show)):
        found, tried, gaps = smallest_counterexample(
            np.random.default_rng([seed, 12, i]), max(2 * instances // 3, 1), family
        )
        path = store(found, Path(folder) / "occupancy") if found and folder is not None else None
        examples.append((family, found, path, tried, gaps))
    per_cell = max(2, instances // 12)
    total = sum(len(FAMILIES) * top for _, top in PLAN)
    cells = list(
        tqdm(
            characterise(np.random.default_rng([seed, 12, 99]), per_cell),
            total=total,
            desc="occupancy: characterisation",
            disable=not show,
        )
    )
    valid = ClaimResult(
        "occupancy/valid",
        "Occupancy bound (certified upper end) >= V*",
        "ours (reference/occupancy.py), issue 12",
        "certified L(mu) at HiGHS' multipliers against exact V* at b_0 on the "
        "characterisation instances below",
        claimed=False,
    )
    valid.tried = sum(c.tried for c in cells)
    valid.failures = sum(c.below for c in cells)
    theorems = ClaimResult(
        "occupancy/theorems",
        "Occupancy LP = V* with one arm (Theorem 1), at T <= 2 (Theorem 2) and without "
        "re-sensing (Theorem 3)",
        "ours (reference/theory/occupancy.py), issue 12",
        "the explicit dual point of each theorem evaluated exactly, L(mu) = V* as information "
        "numbers: Theorems 1-2 on the characterisation instances with one cell or T <= 2, "
        "Theorem 3 on random one-way rings of 7 cells (A(x) = {x + 1, x + 2}) at T = 1..4",
        claimed=False,
    )
    ring_ok, ring_tried = check_rings(np.random.default_rng([seed, 12, 98]), per_cell)
    theorems.tried = sum(c.theorem + c.theorem_failures for c in cells) + ring_tried
    theorems.failures = sum(c.theorem_failures for c in cells) + ring_tried - ring_ok
    general = ClaimResult(
        "occupancy/general",
        "Occupancy LP = V* in general",
        "the issue's question (issue 12)",
        "certified gap (an exactly feasible primal of exact value > V*) on random two-cell "
        "instances at T = 3 (the smallest size Theorems 1-2 allow) and on the "
        "characterisation instances with T >= 3 and two or more cells",
        claimed=False,
    )
    wide = [c for c in cells if not c.theorem + c.theorem_failures]
    general.tried = sum(c.tried for c in wide)
    general.failures = sum(c.gaps for c in wide)
    for family, found, path, tried, gaps in examples:
        general.tried += tried
        general.failures += gaps
        if found is not None:
            where = f" (`{path.as_posix()}`)" if path is not None else ""
            gap = found.lower - found.v_star
            general.examples.append(
                f"{family}{where}: V* = {float(found.v_star):.9f}, LP >= {float(found.lower):.9f}, "
                f"relative gap {float(gap) / float(found.v_star):.3%}"
            )
    section = report_section(
        cells, [(f, e, p) for f, e, p, _, _ in examples], "the command at the top of this report"
    )
    general.section = section  # type: ignore[attr-defined]
    return [valid, theorems, general]


def check_rings(rng: np.random.Generator, instances: int) -> tuple[int, int]:
    """Theorem 3 on random one-way rings of 7 cells at T = 1..4: (exact, tried)."""
    source = NumpySource(rng)
    ok = tried = 0
    for i in range(instances):
        family = tuple(FAMILIES)[i % len(FAMILIES)]
        base = occupancy_instance(source, "path 2", family)
        spec = Monitoring.from_graph(
            nx.cycle_graph(7),
            x0=0,
            prior=[fraction(source) for _ in range(7)],
            sensed=[base.sensed[k % 2] for k in range(7)],
            unsensed=base.unsensed,
            q_minus=base.q_minus,
            q_plus=base.q_plus,
            gamma=base.gamma,
        )
        for horizon in range(1, 5):
            lp = ring_lp(spec, horizon)
            tried += 1
            ok += lp.dual_bound(no_resense_multipliers(lp)) == exact_value(lp)
    return ok, tried


def occupancy_lines(results: list) -> list[str]:
    """The occupancy section of reports/theory.md (empty when the check did not run)."""
    for r in results:
        if getattr(r, "section", None):
            return list(r.section)
    return []
