"""Certified greedy-bound counterexamples at the paper's size (6 x 6, Section VI).

The search reads the records of a stored run (``mabsense certify --results DIR
--counterexamples``, fast/experiments/certify/counterexamples.py, opens the store and
calls :func:`search`); the instances are the paper's (reference/paper.py), drawn from the
run's seed.

The paper claims V* <= V_u^{pi_G} and V* <= V_k^{pi_G} (Proposition 1 and eq. 6; the
claims ``valid_bound_u`` and ``valid_bound_k`` of module ``counterexamples``, with
k = T - 1, i.e. the action set F^T({x0})).  The exact reference refutes them on 2 and
3 cells; this module searches the paper's own domain: the 6 x 6 instances of the stored
``mabsense reproduce`` run (its parameters, Case 1 and Case 2), certifying

    D = V^{pi_G}_T(b) - V*_T(b)   (reference/certify/kernels.py ``greedy_minus_optimal``)

with interval enclosures; a certified counterexample has D's upper end below 0.

Candidates (:func:`candidates`):

* the float detections: every record of an RTBSS run with the greedy bounds whose root
  bound fell below V* in float (``bound_gap`` > 1e-9).  Its root bound is
  max_a R(b0, a) + gamma sum_z p(z) V^{pi_G}_{T-1}(tau(b0, a, z)) < V*, so at a child of
  an optimal action V^{pi_G}_{T-1} < V*_{T-1}: each child tau(b0, a, z) of every root
  action is tried at T - 1 (as its own problem: x0 = a, the child's exact marginals),
  and the root b0 itself at T;
* a sweep: the root belief of every stored instance at T = 2..:data:`SWEEP_UP_TO`, and
  in Case 1 (where the paper makes the claim: Properties 1-3 hold) also at
  T = :data:`CASE1_SWEEP_UP_TO`.

In Case 2 the paper itself calls the greedy bounds approximate (Property 2 fails), so
a Case 2 counterexample refutes no claim of the paper; it shows at the paper's size
why RTBSS with these bounds can lose optimality there.

Each certified counterexample is stored as a problem file (module ``problem_file``)
whose ``notes`` hold the claim, the horizon, its source and its certificate: the
enclosures of V*, of the greedy value and of the gap, from the interval kernels and,
independently, from arb balls at :data:`ARB_BITS` bits (module ``balls``).  The
smallest (shortest horizon, then largest gap) :data:`KEEP` per claim and case are kept
in proofs_check/counterexamples_6x6/, with ``search.json`` (what was tried);
proofs_check/test_certify_counterexamples.py re-verifies every stored file, and
:func:`report_lines` writes the section of reports/theory.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from mabsense.reference.domains import Monitoring
from mabsense.reference.problem_file import dumps, load_with_notes

__all__ = [
    "ARB_BITS",
    "CLAIMS",
    "DEFAULT_FOLDER",
    "KEEP",
    "SWEEP_UP_TO",
    "Candidate",
    "candidates",
    "check",
    "child_problem",
    "report_lines",
    "search",
    "verify",
]

#: Where the counterexamples at the paper's size are stored (relative to the checkout).
DEFAULT_FOLDER = Path("proofs_check/counterexamples_6x6")
#: claim -> (statement, relaxation radius: None = every cell, "T" = F^T({x0})).
CLAIMS = {"valid_bound_u": "V* <= V_u^piG", "valid_bound_k": "V* <= V_k^piG"}
#: The sweep tries the root of every stored instance at T = 2..SWEEP_UP_TO ...
SWEEP_UP_TO = 4
#: ... and, in Case 1, up to this horizon.
CASE1_SWEEP_UP_TO = 5
#: Counterexamples kept per claim and case.
KEEP = 3
#: Precision of the independent arb check of a stored counterexample.
ARB_BITS = 128
#: The float threshold of a detection (the reports' 1e-9).
DETECTION = 1e-9


@dataclass(frozen=True)
class Candidate:
    """A belief of the paper's domain to test, as a problem of its own at ``horizon``."""

    problem: Monitoring
    horizon: int
    case: str
    source: dict


def child_problem(spec: Monitoring, action: int, z: int) -> Monitoring | None:
    """The problem whose b0 is tau(b0, action, z) of ``spec``, exactly (None if p(z) = 0).

    The sensed cell's marginal is the posterior s p(z|1) / p(z) with s = w(p) (eqs. 1, 12);
    every other cell rests once, r(p); the agent stands on ``action``.  The chains are
    time-homogeneous, so T - 1 decisions from this problem's b0 are the last T - 1 from
    the child.
    """
    like = {
        (0, 0): 1 - spec.q_minus,
        (0, 1): spec.q_plus,
        (1, 0): spec.q_minus,
        (1, 1): 1 - spec.q_plus,
    }
    prior = []
    for c in range(spec.cells):
        p = spec.prior[c]
        if c == action:
            w01, w11 = spec.sensed[c]
            s = (1 - p) * w01 + p * w11
            eta = (1 - s) * like[(z, 0)] + s * like[(z, 1)]
            if eta == 0:
                return None
            prior.append(s * like[(z, 1)] / eta)
        else:
            r01, r11 = spec.rest_chain(c)
            prior.append((1 - p) * r01 + p * r11)
    return dataclasses.replace(spec, x0=action, prior=tuple(prior))


def _case(config: str) -> str:
    return "Case 1" if config == "1" else "Case 2"


def candidates(
    records: Sequence[dict], seed: int, configs: Sequence[str], beliefs: int
) -> Iterator[Candidate]:
    """The float detections' roots and children, then the sweep (module docstring)."""
    from mabsense.reference.paper import instance_rng, paper_instance

    def instance(config: str, i: int) -> Monitoring:
        return paper_instance(instance_rng(seed, config, i), config)

    detections = sorted(
        {
            (r["config"], r["instance"], r["horizon"])
            for r in records
            if r["planner"] in ("rtbss-pu", "rtbss-pk") and r.get("bound_gap", 0) > DETECTION
        }
    )
    for config, i, horizon in detections:
        spec = instance(config, i)
        source = {"config": config, "instance": i, "record_horizon": horizon}
        yield Candidate(spec, horizon, _case(config), {**source, "belief": "root"})
        if horizon < 2:
            continue
        for a in spec.actions(spec.x0):
            for z in (0, 1):
                child = child_problem(spec, a, z)
                if child is not None:
                    where = {"belief": f"child of action {a}, observation {z}"}
                    yield Candidate(child, horizon - 1, _case(config), {**source, **where})
    for config in configs:
        top = CASE1_SWEEP_UP_TO if config == "1" else SWEEP_UP_TO
        for i in range(beliefs):
            spec = instance(config, i)
            for horizon in range(2, top + 1):
                source = {"config": config, "instance": i, "belief": "root", "sweep": True}
                yield Candidate(spec, horizon, _case(config), source)


def check(candidate: Candidate, models: dict | None = None) -> dict[str, tuple[float, float]]:
    """{claim: enclosure of V^{pi_G}_T - V*_T} at the candidate's b0 (interval kernels).

    ``models`` caches interval models by problem (a sweep tries one problem at several T).
    """
    from mabsense.reference.certify.kernels import greedy_minus_optimal
    from mabsense.reference.certify.model import interval_model

    spec, horizon = candidate.problem, candidate.horizon
    models = {} if models is None else models
    model = models.get(id(spec))
    if model is None or model.spec is not spec or model.horizon < horizon:
        models.clear()
        model = models[id(spec)] = interval_model(spec, max(horizon, CASE1_SWEEP_UP_TO))
    km = model.with_horizon(horizon).kernel
    out = {}
    for claim, radius in (("valid_bound_u", -1), ("valid_bound_k", horizon)):
        diff, _ = greedy_minus_optimal(km, km.prior, spec.x0, radius, horizon)
        out[claim] = (float(diff[0]), float(diff[1]))
    return out


def _certificate(spec: Monitoring, horizon: int, claim: str) -> dict:
    """Independent enclosures of V*, the greedy value and the gap (kernels and arb)."""
    from mabsense.reference.certify.balls import BallSearch
    from mabsense.reference.certify.kernels import exhaustive_root, relaxed_greedy_root
    from mabsense.reference.certify.model import interval_model
    from mabsense.reference.certify.rounding import arb_bounds

    radius = -1 if claim == "valid_bound_u" else horizon
    km = interval_model(spec, horizon).kernel
    v, _, _ = exhaustive_root(km, km.prior, spec.x0)
    g, _ = relaxed_greedy_root(km, km.prior, spec.x0, radius, horizon)
    balls = BallSearch(spec, horizon, ARB_BITS)
    v_ball = balls.value()
    g_ball = balls.relaxed_greedy_value(None if radius < 0 else radius)
    gap_ball = v_ball - g_ball
    return {
        "V_star": {"lo": float(v[0]), "hi": float(v[1])},
        "V_greedy": {"lo": float(g[0]), "hi": float(g[1])},
        "arb_bits": ARB_BITS,
        "arb_V_star": dict(zip(("lo", "hi"), arb_bounds(v_ball), strict=True)),
        "arb_V_greedy": dict(zip(("lo", "hi"), arb_bounds(g_ball), strict=True)),
        "arb_gap": dict(zip(("lo", "hi"), arb_bounds(gap_ball), strict=True)),
        "arb_gap_positive": bool(gap_ball > 0),
    }


def verify(path: str | Path) -> tuple[Monitoring, dict]:
    """Re-check a stored counterexample: recompute its certificate and the gap's sign.

    Raises AssertionError if the gap is no longer certified positive (both by the
    interval kernels and by arb) or the stored enclosures do not contain the new ones'
    exact values (they must overlap, as both contain the same exact number).
    """
    spec, notes = load_with_notes(path)
    claim, horizon = notes["claim"], notes["horizon"]
    found = _certificate(spec, horizon, claim)
    stored = notes["certificate"]
    if not found["V_greedy"]["hi"] < found["V_star"]["lo"]:
        raise AssertionError(f"{path}: the interval gap is not certified positive")
    if not found["arb_gap_positive"]:
        raise AssertionError(f"{path}: the arb gap is not certified positive")
    for key in ("V_star", "V_greedy", "arb_V_star", "arb_V_greedy"):
        a, b = found[key], _enclosure(stored[key])
        if a["hi"] < b["lo"] or b["hi"] < a["lo"]:
            raise AssertionError(f"{path}: {key} {a} does not meet the stored {b}")
    return spec, notes


def _file_name(spec: Monitoring, horizon: int, claim: str) -> str:
    digest = hashlib.sha256(dumps(spec).encode()).hexdigest()[:10]
    return f"m{spec.cells}-T{horizon}-{claim.removeprefix('valid_bound_')}-{digest}.json"


def search(
    records: Sequence[dict],
    seed: int,
    configs: Sequence[str],
    beliefs: int,
    folder: Path,
    progress: bool = True,
) -> dict:
    """Try every candidate, store the smallest certified counterexamples; the summary."""
    from tqdm import tqdm

    tried: dict[str, dict[str, int]] = {}
    found: dict[tuple[str, str], list[tuple]] = {}
    models: dict = {}
    for cand in tqdm(
        candidates(records, seed, configs, beliefs),
        desc="candidates",
        unit="belief",
        disable=not progress,
    ):
        kind = "detections" if not cand.source.get("sweep") else "sweep"
        for claim, (lo, hi) in check(cand, models).items():
            key = f"{cand.case}/{kind}/{claim}"
            counts = tried.setdefault(key, {"tried": 0, "certified": 0, "undecided": 0})
            counts["tried"] += 1
            if hi < 0.0:
                counts["certified"] += 1
                found.setdefault((cand.case, claim), []).append((cand.horizon, lo, hi, cand))
            elif lo < 0.0:
                counts["undecided"] += 1
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("m*-T*.json"):
        old.unlink()
    stored = []
    for (case, claim), items in sorted(found.items()):
        items.sort(key=lambda e: (e[0], e[2]))  # shortest horizon, then largest gap (-hi)
        seen = set()
        for horizon, lo, hi, cand in items:
            name = _file_name(cand.problem, horizon, claim)
            if name in seen:
                continue
            seen.add(name)
            notes = {
                "claim": claim,
                "statement": CLAIMS[claim],
                "horizon": horizon,
                "case": case,
                "source": cand.source,
                "gap_enclosure": {"lo": -hi, "hi": -lo},
                "certificate": _certificate(cand.problem, horizon, claim),
            }
            path = folder / name
            path.write_text(dumps(cand.problem, notes), encoding="utf-8")
            stored.append(path.name)
            if len(seen) == KEEP:
                break
    summary = {"tried": tried, "stored": stored, "seed": seed, "configs": list(configs)}
    (folder / "search.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def _gap_text(notes: dict) -> str:
    g = _enclosure(notes["gap_enclosure"])
    return f"V* - V^piG in [{g['lo']:.6e}, {g['hi']:.6e}]"


def _enclosure(data: dict) -> dict[str, float]:
    """{"lo", "hi"} of the notes as floats (problem files read numbers as exact text;
    a float written by json is its repr, so float() gives back the same float)."""
    return {"lo": float(data["lo"]), "hi": float(data["hi"])}


def report_lines(folder: str | Path = DEFAULT_FOLDER) -> list[str]:
    """The section of reports/theory.md on the paper's size, from the stored files alone."""
    folder = Path(folder)
    lines = ["## Greedy-bound counterexamples at the paper's size (6 x 6)", ""]
    summary_path = folder / "search.json"
    if not summary_path.exists():
        return [
            *lines,
            "Not searched yet (`mabsense certify --results DIR --counterexamples`).",
            "",
        ]
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    lines += [
        f"Searched by `{summary.get('command', '?')}` on the records of "
        f"`{summary.get('records', {}).get('command', '?')}` (seed {summary.get('seed')}): "
        "the float detections (RTBSS greedy root bounds below V*) and their children, and the "
        f"root of every instance at T = 2..{SWEEP_UP_TO} ({CASE1_SWEEP_UP_TO} in Case 1) "
        "(reference/theory/paper_size.py). V_k^piG has k = T - 1 (the action set F^T({x0})), as "
        "in the rest of this report. A counterexample is certified when the interval enclosure "
        "of V^piG - V* lies below 0; each stored one is also checked with arb at "
        f"{ARB_BITS} bits (proofs_check/test_certify_counterexamples.py). The paper claims the "
        "bounds in Case 1 only (Properties 1-3); in Case 2 it calls them approximate, so Case 2 "
        "counterexamples show at the paper's size what the float runs detect, without "
        "refuting a claim.",
        "",
    ]
    rows = []
    for key, counts in sorted(summary["tried"].items()):
        case, kind, claim = key.split("/")
        rows.append(
            [case, kind, CLAIMS[claim], counts["tried"], counts["certified"], counts["undecided"]]
        )
    from tabulate import tabulate

    lines += [
        tabulate(
            rows,
            headers=["case", "candidates", "claim", "tried", "certified false", "undecided"],
            tablefmt="github",
        ),
        "",
    ]
    for case in ("Case 1", "Case 2"):
        for claim, statement in CLAIMS.items():
            n = sum(
                c["certified"]
                for k, c in summary["tried"].items()
                if k.startswith(f"{case}/") and k.endswith(claim)
            )
            tries = sum(
                c["tried"]
                for k, c in summary["tried"].items()
                if k.startswith(f"{case}/") and k.endswith(claim)
            )
            if n == 0:
                lines.append(f"- {case}, {statement}: none found in {tries} tries.")
            else:
                lines.append(f"- {case}, {statement}: certified false on {n} of {tries} tries.")
    lines.append("")
    files = sorted(folder.glob("m*-T*.json"))
    if files:
        lines += [
            "Stored counterexamples (per claim, the shortest horizon, then the largest gaps):",
            "",
        ]
        for path in files:
            _, notes = load_with_notes(path)
            src = notes["source"]
            lines.append(
                f"- `{path.as_posix()}`: {notes['case']}, {notes['statement']} fails at "
                f"T = {notes['horizon']}; {_gap_text(notes)}; from instance {src['instance']} "
                f"of configuration {src['config']} ({src['belief']})."
            )
        lines.append("")
    return lines
