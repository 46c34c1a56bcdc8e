"""``mabsense theory``: check the paper's claims on random instances, exactly.

Each check draws its instances from one seeded ``np.random.Generator`` (a
child of ``np.random.SeedSequence(seed)`` per check, so adding a check does
not change the instances of another), decides every (in)equality with the
certified comparisons of ``reference.exact``, and returns a
:class:`ClaimResult`: the claim, where the paper makes it, how it was
checked, how many cases were tried, the verdict and the smallest certified
counterexamples.  Counterexamples to the greedy-bound claims are stored as
problem files (``reference.counterexamples.store``).

The report (reports/theory.md) is written from these results only; no
number in it is typed by hand.
"""

from __future__ import annotations

import itertools
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np
from tabulate import tabulate
from tqdm import tqdm

from reference.counterexamples import CLAIMS, Counterexample, check_instance, store
from reference.exact import compare
from reference.random_problems import (
    VIOLATIONS,
    NumpySource,
    random_momdp,
    random_monitoring,
)
from reference.relaxations import Bounds, bounds

__all__ = ["ClaimResult", "git_revision", "run_checks", "write_report"]

#: The populations of Case 1 instances on which the greedy claims are tested.
#: Each satisfies Properties 1-3 with a factored prior (the claims' premise).
POPULATIONS: dict[str, tuple[str, dict]] = {
    "case1": ("Case 1, any parameters", {}),
    "paper": (
        "Case 1 with the paper's Section VI parameters (q = 1/20, gamma = 19/20, "
        "p01 in [0, 1/5], p11 in [4/5, 1])",
        {
            "chain_ranges": ((Fraction(0), Fraction(1, 5)), (Fraction(4, 5), Fraction(1))),
            "noise": Fraction(1, 20),
            "gamma": Fraction(19, 20),
        },
    ),
    "static": (
        "Case 1 with static targets (w_i = identity)",
        {"chain_ranges": ((Fraction(0), Fraction(0)), (Fraction(1), Fraction(1)))},
    ),
}


@dataclass
class ClaimResult:
    """The verdict on one claim of the paper."""

    key: str
    claim: str
    where: str
    how: str
    tried: int = 0
    failures: int = 0
    examples: list[str] = field(default_factory=list)
    counterexamples: list[tuple[Counterexample, Path | None]] = field(default_factory=list)

    def smallest(self, n: int = 3) -> list[str]:
        """The n smallest counterexamples (fewest cells, shortest horizon, largest gap)."""
        claim = self.key.split("/")[0]
        ranked = sorted(
            self.counterexamples,
            key=lambda item: (item[0].size, -float(item[0].violated[claim])),
        )
        return [_describe(claim, e, p) for e, p in ranked[:n]]

    @property
    def verdict(self) -> str:
        """'holds' when no case failed, 'FALSE' otherwise."""
        return "FALSE" if self.failures else "holds"


def _rngs(seed: int, n: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def _progress(iterable: Iterator, total: int, desc: str, show: bool) -> Iterator:
    return tqdm(iterable, total=total, desc=desc, disable=not show, leave=False)


def check_chain(rng: np.random.Generator, instances: int, show: bool) -> ClaimResult:
    """Eq. (6) on mixed random problems: monitoring (any case) and MOMDPs."""
    result = ClaimResult(
        "chain",
        "V^piG <= V* <= V_k* <= V_u*",
        "eq. (6)",
        "exact values at b_0 for T = 1..3 on random monitoring instances (1-3 cells, "
        "Case 1, Case 2, own r_i) and random MOMDPs (with and without each violation); "
        "certified comparisons",
    )
    source = NumpySource(rng)
    for i in _progress(range(instances), instances, "eq. (6) chain", show):
        if i % 2:
            violate = [v for v in VIOLATIONS if source.integer(0, 2) == 0]
            problem = random_momdp(source, violate=violate)
        else:
            problem = random_monitoring(source, cells=(1, 3)).to_momdp()
        for horizon in (1, 2, 3):
            v = bounds(problem, horizon=horizon)
            result.tried += 1
            chain = [v.V_greedy, v.V_star, v.V_k_star, v.V_u_star]
            if any(compare(a, b) > 0 for a, b in itertools.pairwise(chain)):
                result.failures += 1
                result.examples.append(f"instance {i}, T={horizon}: " + _values_line(v))
    return result


def _values_line(v: Bounds) -> str:
    return ", ".join(f"{k} = {float(x):.6f}" for k, x in v.values().items())


def check_greedy_claims(
    rng: np.random.Generator, instances: int, population: str, folder: Path | None, show: bool
) -> list[ClaimResult]:
    """The four greedy claims on one population of Case 1 instances (POPULATIONS)."""
    what, options = POPULATIONS[population]
    results = {
        claim: ClaimResult(
            f"{claim}/{population}",
            f"{statement} ({what})",
            "Section V, after Proposition 1; used in Section VI",
            f"exact values at b_0 for T = 2, 3 on random monitoring instances with 2-3 cells, "
            f"{what}: Properties 1-3 hold and the prior is factored",
        )
        for claim, (statement, _) in CLAIMS.items()
    }
    source = NumpySource(rng)
    for _ in _progress(range(instances), instances, f"greedy claims, {population}", show):
        problem = random_monitoring(source, cells=(2, 3), unsensed="stationary", **options)
        for horizon in (2, 3):
            values, violated = check_instance(problem, horizon)
            example = Counterexample(problem, horizon, values, violated)
            path = store(example, folder) if violated and folder is not None else None
            for claim, result in results.items():
                result.tried += 1
                if claim in violated:
                    result.failures += 1
                    result.counterexamples.append((example, path))
    return list(results.values())


def _describe(claim: str, example: Counterexample, path: Path | None) -> str:
    gap = example.violated[claim]
    v = example.values.values()
    where = f" (`{path.as_posix()}`)" if path is not None else ""
    p = example.problem
    return (
        f"{p.cells} cells, T={example.horizon}{where}: gap = {float(gap):.3e} = {gap}; "
        f"V* = {float(v['V_star']):.9f}, V_u* = {float(v['V_u_star']):.9f}, "
        f"V_u^piG = {float(v['V_u_greedy']):.9f}, V_k^piG = {float(v['V_k_greedy']):.9f}; "
        f"prior = {[str(q) for q in p.prior]}, w = {[(str(a), str(b)) for a, b in p.sensed]}, "
        f"q- = {p.q_minus}, q+ = {p.q_plus}, gamma = {p.gamma}, x0 = {p.x0}"
    )


def run_checks(
    seed: int, instances: int, folder: Path | None, show: bool = True
) -> list[ClaimResult]:
    """Run every check; counterexamples are stored in ``folder`` (None: not stored)."""
    rng_chain, *rng_greedy = _rngs(seed, 1 + len(POPULATIONS))
    results = [check_chain(rng_chain, instances, show)]
    for rng, population in zip(rng_greedy, POPULATIONS, strict=True):
        results += check_greedy_claims(rng, instances, population, folder, show)
    return results


def git_revision() -> str:
    """The short git revision of the working tree (with -dirty), or 'unknown'."""
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return rev + ("-dirty" if dirty else "")


def write_report(results: list[ClaimResult], path: Path, command: str, seed: int) -> None:
    """Write reports/theory.md from the check results."""
    lines = [
        "# The paper's theory, checked by the exact reference",
        "",
        f"Generated by `{command}` (seed {seed}) at git revision `{git_revision()}`.",
        "Every value is exact (an element of Q + span{ln p}); every comparison is certified.",
        "",
        "## Verdicts",
        "",
    ]
    rows = [(r.claim, r.where, r.verdict, r.tried, r.failures) for r in results]
    lines.append(
        tabulate(
            rows,
            headers=["claim", "paper", "verdict", "cases tried", "failures"],
            tablefmt="github",
        )
    )
    lines.append("")
    for r in results:
        lines += [
            f"## {r.claim} ({r.where})",
            "",
            f"Verdict: **{r.verdict}**.",
            "",
            f"How: {r.how}.",
        ]
        lines.append(f"Cases tried: {r.tried}; failures: {r.failures}.")
        if r.examples:
            lines += ["", "Failures:", ""]
            lines += [f"- {e}" for e in r.examples[:3]]
        if r.counterexamples:
            lines += ["", "Smallest certified counterexamples:", ""]
            lines += [f"- {e}" for e in r.smallest()]
        lines.append("")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines), encoding="utf-8")
