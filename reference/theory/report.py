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
from collections.abc import Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np
from tabulate import tabulate
from tqdm import tqdm

from mabsense.core import git_revision
from mabsense.reference.exact import compare
from mabsense.reference.relaxations import Bounds, bounds
from mabsense.reference.theory.counterexamples import CLAIMS, Counterexample, check_instance, store
from mabsense.reference.theory.occupancy import check_occupancy, occupancy_lines
from mabsense.reference.theory.random_problems import (
    VIOLATIONS,
    NumpySource,
    random_momdp,
    random_monitoring,
)

__all__ = ["ClaimResult", "run_checks", "write_report"]

#: The populations of Case 1 instances on which the greedy claims are tested.
#: Each satisfies Properties 1-3 with a factored prior (the claims' premise).
POPULATIONS: dict[str, tuple[str, str, dict]] = {
    "case1": ("Case 1, any parameters", "Case 1 with random parameters", {}),
    "paper": (
        "Case 1, the paper's parameters",
        "Case 1 with the paper's Section VI parameters (q = 1/20, gamma = 19/20, "
        "p01 in [0, 1/5], p11 in [4/5, 1])",
        {
            "chain_ranges": ((Fraction(0), Fraction(1, 5)), (Fraction(4, 5), Fraction(1))),
            "noise": Fraction(1, 20),
            "gamma": Fraction(19, 20),
        },
    ),
    "static": (
        "Case 1, static targets",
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
    claimed: bool = True
    population: str = ""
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

    def record(self, ok: bool, example: str) -> None:
        """Count one case; keep a description of the first few failures."""
        self.tried += 1
        if not ok:
            self.failures += 1
            if len(self.examples) < 3:
                self.examples.append(example)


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
    label, what, options = POPULATIONS[population]
    results = {
        claim: ClaimResult(
            f"{claim}/{population}",
            statement,
            "Section V, after Proposition 1; used in Section VI",
            f"exact values at b_0 for T = 2, 3 on random monitoring instances with 2-3 cells, "
            f"{what}: Properties 1-3 hold and the prior is factored",
            population=label,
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


def check_structure(rng: np.random.Generator, instances: int, show: bool) -> list[ClaimResult]:
    """Section V: Case 1 satisfies Properties 1-3; Case 2 breaks Property 2."""
    from mabsense.reference.theory.checks import check_property1, check_property2, check_property3

    case1 = ClaimResult(
        "structure/case1",
        "Monitoring with r_i stationary (Case 1) satisfies Properties 1-3",
        "Section V, after the example",
        "exact structural checks (reference.theory) of random Case 1 instances with 1-3 cells",
    )
    case2 = ClaimResult(
        "structure/case2",
        "Monitoring with r_i = w_i (Case 2) breaks Property 2 when some w_i is not the identity",
        "Section VI-B",
        "exact structural checks of random Case 2 instances with 2-3 cells",
    )
    source = NumpySource(rng)
    for i in _progress(range(instances), instances, "Properties 1-3", show):
        p = random_monitoring(source, cells=(1, 3), unsensed="stationary").to_momdp()
        checks = [check_property1(p), check_property2(p), check_property3(p)]
        case1.record(all(c.holds for c in checks), f"instance {i}: " + "; ".join(map(str, checks)))
        spec = random_monitoring(source, cells=(2, 3), unsensed="same")
        moving = any(chain != (0, 1) for chain in spec.sensed)
        holds2 = check_property2(spec.to_momdp()).holds
        case2.record(holds2 != moving, f"instance {i}: Property 2 holds={holds2}, moving={moving}")
    return [case1, case2]


def check_corollary(rng: np.random.Generator, instances: int, show: bool) -> list[ClaimResult]:
    """Corollary 1 (eqs. 9, 10) and Proposition 1's four MAB requirements."""
    from mabsense.reference.belief import initial_belief, successors
    from mabsense.reference.theory.checks import (
        check_mab_requirements,
        check_mi_separation,
        check_posterior_separation,
    )

    how = (
        "exact equalities at the prior and at every belief one step later, for every action, "
        "on random MOMDPs with blocks Y_a"
    )
    eq9 = ClaimResult(
        "eq9",
        "Posterior separation under Properties 2-3 and a factored prior",
        "Corollary 1, eq. (9)",
        how + " satisfying Properties 1-3 and a factored prior",
    )
    eq10 = ClaimResult(
        "eq10",
        "I(Y;Z|a) = I(Y_a;Z) under Properties 2-3 and a factored prior",
        "Corollary 1, eq. (10)",
        how + " satisfying Properties 1-3 and a factored prior",
    )
    eq10_alone = ClaimResult(
        "eq10/correlated",
        "I(Y;Z|a) = I(Y_a;Z) with a correlated prior (Property 3 alone)",
        "not claimed: eq. (10) needs only Property 3",
        how + " with a correlated prior (Properties 1-3 hold)",
        claimed=False,
    )
    mab = ClaimResult(
        "mab",
        "The four MAB requirements hold in the relaxation under Properties 1-3",
        "Proposition 1",
        "exact checks of the four requirements of Section V at every belief of P_u within 2 "
        "steps, on random MOMDPs satisfying Properties 1-3 with a factored prior",
    )
    source = NumpySource(rng)
    for i in _progress(range(instances), instances, "Corollary 1, Proposition 1", show):
        factored = random_momdp(source)
        correlated = random_momdp(source, violate=["factored_prior"])
        for problem, claims in ((factored, (eq9, eq10)), (correlated, (eq10_alone,))):
            b0 = initial_belief(problem)
            beliefs = [b0] + [
                c for a in problem.actions[b0.x] for _, _, c in successors(problem, b0, a)
            ]
            for b in beliefs:
                for a in problem.actions[b.x]:
                    if eq9 in claims:
                        c9 = check_posterior_separation(problem, b, a)
                        eq9.record(c9.holds, f"instance {i}: {c9}")
                    c10 = check_mi_separation(problem, b, a)
                    claims[-1].record(c10.holds, f"instance {i}: {c10}")
        reqs = check_mab_requirements(factored, horizon=2)
        mab.record(all(r.holds for r in reqs), f"instance {i}: " + "; ".join(map(str, reqs)))
    return [eq9, eq10, eq10_alone, mab]


def check_lagrangian(rng: np.random.Generator, instances: int, show: bool) -> list[ClaimResult]:
    """Our Lagrangian (Whittle) bound, both variants, is >= V* (issue 5)."""
    from mabsense.reference.belief import initial_belief
    from mabsense.reference.value_iteration import ValueIteration
    from mabsense.reference.whittle import lagrangian_minimum

    results = {
        variant: ClaimResult(
            f"whittle/{variant}",
            f"Lagrangian bound ({variant}) >= V*",
            "ours (reference/whittle.py), not in the paper",
            "exact minimum over the lambda grid (plus exact refinement) against exact V* at "
            "b_0 for T = 1..3, on random Case 1, Case 2 and factored MOMDP instances",
            claimed=False,
        )
        for variant in ("plain", "k")
    }
    source = NumpySource(rng)
    for i in _progress(range(instances), instances, "Lagrangian bound", show):
        kind = i % 3
        if kind == 2:
            problem = random_momdp(source)
        else:
            unsensed = "stationary" if kind == 0 else "same"
            problem = random_monitoring(source, cells=(2, 3), unsensed=unsensed).to_momdp()
        b0 = initial_belief(problem)
        vi = ValueIteration(problem)
        for horizon in (1, 2, 3):
            v_star = vi.value(b0, horizon)
            for variant, result in results.items():
                bound = lagrangian_minimum(problem, b0, horizon, variant=variant).value
                result.record(
                    compare(bound, v_star) >= 0,
                    f"instance {i}, T={horizon}: B = {float(bound):.9f} < V* = {float(v_star):.9f}",
                )
    return list(results.values())


def run_checks(
    seed: int, instances: int, folder: Path | None, show: bool = True
) -> list[ClaimResult]:
    """Run every check; counterexamples are stored in ``folder`` (None: not stored)."""
    rng_chain, rng_structure, rng_corollary, rng_lagrangian, *rng_greedy = _rngs(
        seed, 4 + len(POPULATIONS)
    )
    results = [check_chain(rng_chain, instances, show)]
    results += check_structure(rng_structure, instances, show)
    results += check_corollary(rng_corollary, instances, show)
    for rng, population in zip(rng_greedy, POPULATIONS, strict=True):
        results += check_greedy_claims(rng, instances, population, folder, show)
    results += check_lagrangian(rng_lagrangian, instances, show)
    results += check_occupancy(seed, instances, folder, show)
    return results


def _summary(results: list[ClaimResult]) -> list[str]:
    """Plain sentences for the claims found false, from the results."""
    false = [r for r in results if r.claimed and r.failures]
    if not false:
        return ["Every claim checked holds on every instance tried.", ""]
    lines = [
        "**The paper's claim that the greedy policy is optimal in the relaxations under "
        "Properties 1-3 is false, and so is the claim that the greedy values V_u^piG and "
        "V_k^piG are upper bounds on V*.** The exact reference finds certified "
        "counterexamples in Case 1 (where Properties 1-3 hold and the prior is factored):",
        "",
    ]
    for r in false:
        smallest = min((e.size for e, _ in r.counterexamples), default=None)
        where = f"; smallest: {smallest[0]} cells at T = {smallest[1]}" if smallest else ""
        lines.append(
            f"- {r.claim} fails on {r.failures} of {r.tried} cases ({r.population}){where}."
        )
    lines += [
        "",
        "Consequently RTBSS with the paper's greedy bounds can prune the optimal action even "
        "in Case 1 (see reports/case1.md). Gittins' theorem makes an *index* policy optimal "
        "for discounted infinite-horizon bandits; the myopic greedy policy is not that index "
        "policy and the horizon here is finite.",
        "",
    ]
    ours = [r for r in results if r.key.startswith("whittle/")]
    if ours:
        verdict = "valid on every" if not any(r.failures for r in ours) else "NOT valid on some"
        lines += [f"The Lagrangian bound of reference/whittle.py is {verdict} case tried.", ""]
    return lines


def write_report(results: list[ClaimResult], path: Path, command: str, seed: int) -> None:
    """Write reports/theory.md from the check results."""
    lines = [
        "# The paper's theory, checked by the exact reference",
        "",
        f"Generated by `{command}` (seed {seed}) at git revision `{git_revision()}`.",
        "Every value is exact (an element of Q + span{ln p}); every comparison is certified. "
        "Equation numbers are the typeset paper's.",
        "",
        "## Summary",
        "",
        *_summary(results),
        "## Verdicts",
        "",
    ]
    rows = [
        (
            r.claim,
            r.population or "-",
            r.where,
            "yes" if r.claimed else "no",
            r.verdict,
            r.tried,
            r.failures,
        )
        for r in results
    ]
    headers = [
        "claim",
        "instances",
        "paper",
        "claimed by the paper",
        "verdict",
        "cases",
        "failures",
    ]
    lines += [tabulate(rows, headers=headers, tablefmt="github"), ""]
    for r in results:
        title = f"{r.claim} ({r.population})" if r.population else r.claim
        lines += [f"## {title}", "", f"Where: {r.where}. Verdict: **{r.verdict}**.", ""]
        lines += [f"How: {r.how}. Cases tried: {r.tried}; failures: {r.failures}."]
        if r.examples:
            lines += ["", "Failures:", ""]
            lines += [f"- {e}" for e in r.examples]
        if r.counterexamples:
            lines += ["", "Smallest certified counterexamples:", ""]
            lines += [f"- {e}" for e in r.smallest()]
        lines.append("")
    lines += occupancy_lines(results)
    from mabsense.reference.theory.paper_size import report_lines  # issue 11: 6 x 6 search

    lines += report_lines()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines), encoding="utf-8")
