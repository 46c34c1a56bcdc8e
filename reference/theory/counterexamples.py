"""Certified counterexamples to the paper's claims about the greedy bounds.

Section V claims that under Properties 1-3 the relaxations P_u and P_k are
multi-armed bandits whose optimal policies are greedy, V_u* = V_u^{pi_G} and
V_k* = V_k^{pi_G}, so that by eq. (6) the greedy values V_u^{pi_G} and
V_k^{pi_G} are upper bounds on V*.  Gittins' theorem says an *index* policy
is optimal for a discounted infinite-horizon bandit; the myopic greedy policy
is not that index policy, and the horizon here is finite.  The exact
reference decides each claim on each instance:

    claim                   violated when (gap > 0, exact)
    greedy_optimal_u        gap = V_u* - V_u^{pi_G}
    greedy_optimal_k        gap = V_k* - V_k^{pi_G}
    valid_bound_u           gap = V*   - V_u^{pi_G}
    valid_bound_k           gap = V*   - V_k^{pi_G}

A counterexample is stored as a monitoring problem file (module
``problem_file``) whose ``notes`` record the horizon, every violated claim
with its exact gap, and the six exact values; proofs_check/test_greedy_claim.py
re-verifies every stored file exactly.

The claims fail on n-state cells with a |Z|-ary sensor too (issue 18):
:func:`search_cells` draws that class in Case 1, and

    python -m mabsense.reference.theory.counterexamples --seed 2015 \
        --out proofs_check/counterexamples/cells

stores the first counterexample found for each number of cells and horizon
(three-state cells, a three-level sensor); proofs_check/test_cells.py re-verifies them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mabsense.reference.domains import Monitoring
from mabsense.reference.exact import InfoNumber, sign
from mabsense.reference.problem_file import dumps, load_with_notes
from mabsense.reference.relaxations import Bounds, bounds
from mabsense.reference.theory.random_problems import (
    NumpySource,
    random_cells,
    random_monitoring,
)

__all__ = [
    "CLAIMS",
    "Counterexample",
    "gaps",
    "search",
    "search_cells",
    "store",
    "verify",
]

#: claim -> (statement, (minuend, subtrahend) of its gap).
CLAIMS: dict[str, tuple[str, tuple[str, str]]] = {
    "greedy_optimal_u": ("V_u* = V_u^piG", ("V_u_star", "V_u_greedy")),
    "greedy_optimal_k": ("V_k* = V_k^piG", ("V_k_star", "V_k_greedy")),
    "valid_bound_u": ("V* <= V_u^piG", ("V_star", "V_u_greedy")),
    "valid_bound_k": ("V* <= V_k^piG", ("V_star", "V_k_greedy")),
}


def gaps(values: Bounds) -> dict[str, InfoNumber]:
    """The exact gap of every claim of CLAIMS at one belief (> 0: violated)."""
    v = values.values()
    return {claim: v[a] - v[b] for claim, (_, (a, b)) in CLAIMS.items()}


@dataclass(frozen=True)
class Counterexample:
    """An instance and horizon on which at least one claim is violated."""

    problem: Monitoring
    horizon: int
    values: Bounds
    violated: dict[str, InfoNumber]

    @property
    def size(self) -> tuple[int, int]:
        """(cells, horizon): the smaller, the simpler the counterexample."""
        return (self.problem.cells, self.horizon)

    def notes(self) -> dict:
        """The ``notes`` object of the stored file."""
        return {
            "horizon": self.horizon,
            "violated": {
                claim: {
                    "statement": CLAIMS[claim][0],
                    "gap_exact": str(gap),
                    "gap_float": float(gap),
                }
                for claim, gap in self.violated.items()
            },
            "values": {
                name: {"exact": str(x), "float": float(x)}
                for name, x in self.values.values().items()
            },
            "optimal_actions": list(self.values.optimal_actions),
            "greedy_action": self.values.greedy_action,
        }


def check_instance(problem: Monitoring, horizon: int) -> tuple[Bounds, dict[str, InfoNumber]]:
    """The six values at b_0 and the claims violated there (certified gap > 0)."""
    values = bounds(problem.to_momdp(), horizon=horizon)
    violated = {c: g for c, g in gaps(values).items() if sign(g) > 0}
    return values, violated


def search(
    rng: np.random.Generator,
    instances: int,
    horizons: tuple[int, ...] = (2, 3),
    *,
    cells: tuple[int, int] = (2, 3),
    unsensed: str = "stationary",
) -> Iterator[tuple[Monitoring, int, Bounds, dict[str, InfoNumber]]]:
    """Draw ``instances`` random monitoring problems and check every claim.

    Yields (problem, horizon, values, violated claims) for every instance and
    horizon, so a caller can count the trials as well as the failures.
    ``unsensed="stationary"`` (Case 1) satisfies Properties 1-3, the premise
    of the claims.
    """
    source = NumpySource(rng)
    for _ in range(instances):
        problem = random_monitoring(source, cells=cells, unsensed=unsensed)
        for horizon in horizons:
            values, violated = check_instance(problem, horizon)
            yield problem, horizon, values, violated


def search_cells(
    rng: np.random.Generator,
    instances: int,
    horizons: tuple[int, ...] = (2, 3),
    *,
    cells: tuple[int, int] = (2, 3),
    states: tuple[int, int] = (3, 3),
    observations: tuple[int, int] = (3, 3),
) -> Iterator[tuple[Monitoring, int, Bounds, dict[str, InfoNumber]]]:
    """:func:`search` over Case 1 problems with n-state cells and a |Z|-ary sensor
    (``random_problems.random_cells``; Properties 1-3 hold)."""
    source = NumpySource(rng)
    for _ in range(instances):
        problem = random_cells(
            source, cells=cells, states=states, observations=observations, unsensed="stationary"
        )
        for horizon in horizons:
            values, violated = check_instance(problem, horizon)
            yield problem, horizon, values, violated


def main(argv: list[str] | None = None) -> int:
    """Store counterexamples on n-state cells (:func:`search_cells`, module docstring);
    prints the paths."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m mabsense.reference.theory.counterexamples")
    parser.add_argument("--seed", type=int, default=2015)
    parser.add_argument("--instances", type=int, default=200)
    parser.add_argument("--out", default="proofs_check/counterexamples/cells")
    args = parser.parse_args(argv)
    first: dict[tuple[int, int], Counterexample] = {}
    for problem, horizon, values, violated in search_cells(
        np.random.default_rng(args.seed), args.instances
    ):
        if violated and (problem.cells, horizon) not in first:
            first[(problem.cells, horizon)] = Counterexample(problem, horizon, values, violated)
    for key in sorted(first):
        print(store(first[key], args.out))
    return 0


def file_name(example: Counterexample) -> str:
    """A stable name: cells, horizon and a digest of the problem file."""
    digest = hashlib.sha256(dumps(example.problem).encode()).hexdigest()[:10]
    return f"m{example.problem.cells}-T{example.horizon}-{digest}.json"


def store(example: Counterexample, folder: str | Path) -> Path:
    """Write the counterexample as a problem file with its notes; returns the path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / file_name(example)
    path.write_text(dumps(example.problem, example.notes()), encoding="utf-8")
    return path


def verify(path: str | Path) -> Counterexample:
    """Re-check a stored counterexample exactly.

    Raises AssertionError if any recorded claim is no longer violated or its
    recomputed exact gap differs from the recorded one.
    """
    problem, notes = load_with_notes(path)
    horizon = notes["horizon"]
    values, violated = check_instance(problem, horizon)
    recorded = notes["violated"]
    if not recorded:
        raise AssertionError(f"{path}: records no violated claim")
    for claim, entry in recorded.items():
        if claim not in violated:
            raise AssertionError(f"{path}: claim {claim} is not violated")
        # by value: the printed form depends on the coprime basis of the computation
        if violated[claim] != InfoNumber.parse(entry["gap_exact"]):
            raise AssertionError(f"{path}: {claim} gap {violated[claim]} != {entry['gap_exact']}")
    return Counterexample(problem, horizon, values, violated)


if __name__ == "__main__":
    raise SystemExit(main())
