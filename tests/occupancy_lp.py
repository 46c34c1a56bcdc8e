"""The per-cell occupancy LP of issue 12 in floats, solved by HiGHS (tests only).

Built from the issue's statement, independently of fast/search/occupancy.py: every
cell c (all of them, reachable or not) has its own copy of the agent with state
(s, y, n): step s, position y and node n of cell c's belief tree, here the arm tree
of fast/search/whittle.py's kind (one node per history of rests and sensings, so a
node carries its depth in every case); its action is a in A(y); sensing c (a = c)
earns gamma^s R_c(n) and moves n to its child by z with probability p(z | n),
any other action moves n to its rest child (the same marginal in Case 1, r_c of
it otherwise).  Variables rho_c(s, y, n, a) >= 0 for the copies' reachable states
and pi(s, y, a) >= 0 for the agent's; per-copy flow equations; coupling
sum_n rho_c(s, y, n, a) = pi(s, y, a).  Maximise the copies' rewards.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sparse
from scipy.optimize import linprog

from mabsense.fast.model.belief import Belief
from mabsense.fast.model.information import binary_entropy, sensing_information
from mabsense.fast.model.problem import FactoredProblem

__all__ = ["occupancy_lp"]


def _tree(problem: FactoredProblem, c: int, p: float, horizon: int) -> tuple[list, list, list]:
    """Cell c's arm tree from P(Y_c = 1) = p: per node its reward, its sensing
    children [(p(z), node)] and its rest child (None at the last depth)."""
    qm, qp = problem.q_minus, problem.q_plus
    hm, hp = binary_entropy(qm), binary_entropy(qp)
    (w01, w11), (r01, r11) = problem.sensed[c], problem.rest[c]
    reward: list[float] = []
    sense: list[list[tuple[float, int]]] = []
    rest: list[int | None] = []

    def grow(q: float, depth: int) -> int:
        """q: the marginal before the step at this depth."""
        n = len(reward)
        s = (1 - q) * w01 + q * w11
        reward.append(float(sensing_information(s, qm, qp, hm, hp)))
        sense.append([])
        rest.append(None)
        if depth + 1 < horizon:
            e1 = s * (1 - qp) + (1 - s) * qm
            for eta, like in ((1 - e1, qp), (e1, 1 - qp)):
                if eta > 0:
                    sense[n].append((eta, grow(s * like / eta, depth + 1)))
            rest[n] = grow((1 - q) * r01 + q * r11, depth + 1)
        return n

    grow(p, 0)
    return reward, sense, rest


def occupancy_lp(problem: FactoredProblem, belief: Belief, horizon: int) -> float:
    """OPT of the occupancy LP at ``belief`` with ``horizon`` decisions (nats)."""
    gamma = problem.gamma
    reach = [{belief.x}]
    for _ in range(horizon - 1):
        reach.append({a for y in reach[-1] for a in problem.action_set(y)})
    pi = {}
    for s in range(horizon):
        for y in sorted(reach[s]):
            for a in problem.action_set(y):
                pi[s, y, a] = len(pi)
    objective = [0.0] * len(pi)
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    rhs: list[float] = []

    def row(entries: dict[int, float], value: float) -> None:
        r = len(rhs)
        for col, coef in entries.items():
            rows.append(r)
            cols.append(col)
            vals.append(coef)
        rhs.append(value)

    for c in range(problem.cells):
        reward, sense, rest = _tree(problem, c, float(belief.p[c]), horizon)
        root = (0, belief.x, 0)
        states, order, var = {root}, [root], {}
        for st in order:  # breadth first: order grows while it is read
            s, y, n = st
            for a in problem.action_set(y):
                var[st, a] = len(objective)
                objective.append(gamma**s * reward[n] if a == c else 0.0)
                if s + 1 < horizon:
                    succ = sense[n] if a == c else [(1.0, rest[n])]
                    for _, child in succ:
                        nxt = (s + 1, a, child)
                        if nxt not in states:
                            states.add(nxt)
                            order.append(nxt)
        inflow: dict[tuple, dict[int, float]] = {st: {} for st in order}
        for (st, a), v in var.items():
            s, _, n = st
            if s + 1 < horizon:
                succ = sense[n] if a == c else [(1.0, rest[n])]
                for prob, child in succ:
                    inflow[s + 1, a, child][v] = inflow[s + 1, a, child].get(v, 0.0) - prob
        for st in order:
            entries = dict(inflow[st])
            for a in problem.action_set(st[1]):
                entries[var[st, a]] = entries.get(var[st, a], 0.0) + 1.0
            row(entries, 1.0 if st == root else 0.0)
        coupling: dict[tuple, dict[int, float]] = {}
        for (st, a), v in var.items():
            coupling.setdefault((st[0], st[1], a), {})[v] = 1.0
        for key, entries in coupling.items():
            entries[pi[key]] = -1.0
            row(entries, 0.0)
    a_eq = sparse.csr_matrix((vals, (rows, cols)), shape=(len(rhs), len(objective)))
    result = linprog(
        -np.array(objective), A_eq=a_eq, b_eq=np.array(rhs), bounds=(0, None), method="highs"
    )
    if result.status != 0:
        raise RuntimeError(f"HiGHS: {result.message}")
    return float(-result.fun)


def main(argv: list[str] | None = None) -> int:
    """Print OPT / V* - 1 on the --full run's instances (``python -m tests.occupancy_lp``)."""
    import argparse
    import statistics
    import time

    from mabsense.fast.search.planners import Exhaustive, plan
    from mabsense.reference.paper import CONFIG_ID, instance_rng, paper_instance

    parser = argparse.ArgumentParser(prog="python -m tests.occupancy_lp", description=main.__doc__)
    parser.add_argument("--case", choices=list(CONFIG_ID), default="1")
    parser.add_argument("--horizon", "-T", type=int, default=6)
    parser.add_argument("--instances", type=int, default=10, help="instances 0..N-1")
    parser.add_argument("--only", help="comma-separated instance numbers instead of 0..N-1")
    parser.add_argument("--seed", type=int, default=2015, help="the run's seed (default 2015)")
    args = parser.parse_args(argv)
    gaps = []
    chosen = [int(v) for v in args.only.split(",")] if args.only else range(args.instances)
    for i in chosen:
        spec = paper_instance(instance_rng(args.seed, args.case, i), args.case)
        fp = FactoredProblem.from_monitoring(spec)
        b = fp.initial_belief()
        v = plan(Exhaustive(), fp, b, args.horizon).value
        start = time.perf_counter()
        lp = occupancy_lp(fp, b, args.horizon)
        gaps.append(lp / v - 1)
        print(f"instance {i}: OPT/V* - 1 = {gaps[-1]:.3e} ({time.perf_counter() - start:.1f} s)")
    print(
        f"case {args.case}, T = {args.horizon}, {len(gaps)} instances: "
        f"mean {statistics.fmean(gaps):.3e}, max {max(gaps):.3e}, "
        f"above V* by more than 1e-9: {sum(g > 1e-9 for g in gaps)}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
