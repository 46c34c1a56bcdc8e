"""reports/certified.md: the experiments' verdicts, certified (issue 11 item 4).

Written from the stored records and certificates alone (fast/experiments/certify/run.py);
every figure is computed here from them, none is typed.  Sums and means of enclosure
ends are taken exactly (Fractions of the float ends) and rounded outward, so a
certified mean loss [lo, hi] contains the exact mean.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path

from tabulate import tabulate

from mabsense.fast.experiments.certify.run import (
    CERTIFIED_BOUNDS,
    DEFAULT_SAMPLE,
    FULL_UP_TO,
    NEAR,
    verdicts,
)
from mabsense.fast.experiments.runs.decisions import AGREE_TOL
from mabsense.fast.experiments.runs.plan import Plan
from mabsense.fast.search.registry import label_order
from mabsense.reference.certify.rounding import fraction_bounds

__all__ = ["write_certified_report"]

CONFIG_LABELS = {
    "1": "Case 1",
    "2-slow": "Case 2 slow",
    "2-medium": "Case 2 medium",
    "2-fast": "Case 2 fast",
}


def _table(rows: list, headers: list[str]) -> str:
    return tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True)


def _enc(e: dict) -> str:
    return f"[{e['lo']!r}, {e['hi']!r}]"


def _difference(a: dict, b: dict) -> tuple[float, float]:
    """Outward float enclosure of x - y for x in a, y in b (exact arithmetic, then rounded)."""
    lo = Fraction(a["lo"]) - Fraction(b["hi"])
    hi = Fraction(a["hi"]) - Fraction(b["lo"])
    return fraction_bounds(lo)[0], fraction_bounds(hi)[1]


def _pct(k: int, n: int) -> str:
    return f"{k}/{n} = {100 * k / n:.1f}%" if n else "-"


def _planners(records: Sequence[dict], config: str) -> list[str]:
    names = {
        r["planner"] for r in records if r["config"] == config and r["planner"] != "exhaustive"
    }
    return sorted(names, key=label_order)


def _coverage(plan: Plan, chosen: dict, certificates: dict) -> list[str]:
    rows = []
    for c in plan.configs:
        cells = []
        for t in plan.horizons:
            kinds = Counter(why for (cc, _, tt), why in chosen.items() if cc == c and tt == t)
            done = sum(1 for (cc, _, tt) in certificates if cc == c and tt == t)
            if t <= FULL_UP_TO:
                cells.append(f"all {done}/{plan.beliefs}")
            else:
                cells.append(f"sample {kinds['sample']} + flagged {kinds['flagged']} ({done} done)")
        rows.append([CONFIG_LABELS.get(c, c), *cells])
    return [_table(rows, ["configuration", *[f"T={t}" for t in plan.horizons]]), ""]


def _agreement(rows: list[dict], plan: Plan, records: Sequence[dict], chosen: dict) -> list[str]:
    """Certified agreement per configuration, planner and T, beside the float figure."""
    by = defaultdict(list)
    for r in rows:
        if chosen[(r["config"], r["instance"], r["horizon"])] in ("all", "sample"):
            by[(r["config"], r["planner"], r["horizon"])].append(r)
    lines = []
    for c in plan.configs:
        table = []
        for p in _planners(records, c):
            cells = []
            for t in plan.horizons:
                rs = by.get((c, p, t), [])
                decided = [r for r in rs if r["certified_agree"] is not None]
                k = sum(r["certified_agree"] for r in decided)
                f = sum(r["float_agree"] for r in rs)
                undecided = len(rs) - len(decided)
                cell = _pct(k, len(decided))
                if rs and f != k:
                    cell += f" (float {_pct(f, len(rs))})"
                if undecided:
                    cell += f", {undecided} undecided"
                cells.append(cell if rs else "-")
            table.append([p, *cells])
        lines += [
            f"### {CONFIG_LABELS.get(c, c)}",
            "",
            _table(table, ["planner", *[f"T={t}" for t in plan.horizons]]),
            "",
        ]
    return lines


def _violation_counts(rows: list[dict], plan: Plan, chosen: dict) -> list[str]:
    by = defaultdict(list)
    for r in rows:
        if "bound_verdict" in r and chosen[(r["config"], r["instance"], r["horizon"])] in (
            "all",
            "sample",
        ):
            by[(r["config"], r["planner"], r["horizon"])].append(r)
    table = []
    for c in plan.configs:
        for b in CERTIFIED_BOUNDS:
            cells = []
            for t in plan.horizons:
                rs = by.get((c, f"rtbss-{b}", t), [])
                if not rs:
                    cells.append("-")
                    continue
                below = sum(r["bound_verdict"] == "below" for r in rs)
                floats = sum(r["float_violation"] for r in rs)
                undecided = sum(r["bound_verdict"] == "undecided" for r in rs)
                cell = f"{below}/{len(rs)}"
                if floats != below:
                    cell += f" (float {floats})"
                if undecided:
                    cell += f", {undecided} undecided"
                cells.append(cell)
            table.append([CONFIG_LABELS.get(c, c), b, *cells])
    return [_table(table, ["configuration", "bound", *[f"T={t}" for t in plan.horizons]]), ""]


def _overturned(rows: list[dict], certificates: dict) -> list[str]:
    bad = [r for r in rows if r["overturned"]]
    if not bad:
        return [f"No float verdict was overturned: all {len(rows)} certified records agree.", ""]
    table = []
    for r in sorted(bad, key=lambda r: (r["config"], r["horizon"], r["instance"], r["planner"])):
        cert = certificates[(r["config"], r["instance"], r["horizon"])]
        q = cert["q_values"][str(r["action"])]
        for what in r["overturned"]:
            if what == "agree":
                text = f"agree: float {r['float_agree']}, certified {r['certified_agree']}"
                extra = f"Q*(b0, {r['action']}) in {_enc(q)}"
            else:
                bound = cert["bounds"][r["planner"].removeprefix("rtbss-")]
                text = (
                    f"violation: float {r['float_violation']} (gap {r['bound_gap']:.3e}), "
                    f"certified {bound['verdict']} ({bound['how']})"
                )
                extra = f"U in {_enc(bound)}"
            table.append(
                [
                    CONFIG_LABELS.get(r["config"], r["config"]),
                    r["instance"],
                    r["horizon"],
                    r["planner"],
                    text,
                    _enc(cert["V_star"]),
                    extra,
                ]
            )
    return [
        _table(table, ["configuration", "instance", "T", "planner", "verdict", "V*", "enclosure"]),
        "",
    ]


def _violations(rows: list[dict], certificates: dict) -> list[str]:
    """Every float or certified bound violation, with its certified enclosures."""
    bad = [
        r
        for r in rows
        if "bound_verdict" in r and (r["float_violation"] or r["bound_verdict"] == "below")
    ]
    if not bad:
        return ["No bound violation among the certified decisions.", ""]
    table = []
    for r in sorted(bad, key=lambda r: (r["config"], r["planner"], r["horizon"], r["instance"])):
        cert = certificates[(r["config"], r["instance"], r["horizon"])]
        bound = cert["bounds"][r["planner"].removeprefix("rtbss-")]
        gap = _difference(cert["V_star"], bound)
        table.append(
            [
                CONFIG_LABELS.get(r["config"], r["config"]),
                r["instance"],
                r["horizon"],
                r["planner"],
                _enc(cert["V_star"]),
                _enc(bound),
                f"[{gap[0]:.6e}, {gap[1]:.6e}]",
                bound["verdict"],
            ]
        )
    return [
        "V* - U enclosed as [V*.lo - U.hi, V*.hi - U.lo] (> 0: a certified violation).",
        "",
        _table(
            table, ["configuration", "instance", "T", "bound", "V*", "U(b0)", "V* - U", "verdict"]
        ),
        "",
    ]


def _pomcp_loss(rows: list[dict], certificates: dict, plan: Plan) -> list[str]:
    """Table III, certified: mean and max loss over the certified disagreeing decisions."""
    by = defaultdict(list)
    for r in rows:
        if r["planner"].startswith("pomcp-") and r["horizon"] <= FULL_UP_TO:
            by[(r["planner"], r["horizon"])].append(r)
    if not by:
        return []
    hs = sorted({t for _, t in by})
    budgets = sorted({p for p, _ in by}, key=lambda p: int(p.split("-")[1]))
    table = []
    for p in budgets:
        cells = []
        for t in hs:
            lost = [r for r in by[(p, t)] if r["certified_agree"] is False]
            if not lost:
                cells.append("0 / 0")
                continue
            encl = []
            for r in lost:
                cert = certificates[(r["config"], r["instance"], r["horizon"])]
                v, q = cert["V_star"], cert["q_values"][str(r["action"])]
                encl.append(
                    (Fraction(v["lo"]) - Fraction(q["hi"]), Fraction(v["hi"]) - Fraction(q["lo"]))
                )
            n = len(encl)
            mean = (
                fraction_bounds(sum((e[0] for e in encl), Fraction(0)) / n)[0],
                fraction_bounds(sum((e[1] for e in encl), Fraction(0)) / n)[1],
            )
            top = (
                fraction_bounds(max(e[0] for e in encl))[0],
                fraction_bounds(max(e[1] for e in encl))[1],
            )
            cells.append(
                f"[{mean[0]:.12f}, {mean[1]:.12f}] / [{top[0]:.12f}, {top[1]:.12f}] (n={n})"
            )
        table.append([p.split("-")[1], *cells])
    return [
        "## Table III certified: POMCP loss (Case 1, T <= 4)",
        "",
        "Cells: certified enclosure of the mean / of the max of V* - Q*(b0, a_POMCP) over the "
        "decisions certified not optimal, and their number (the paper's convention).",
        "",
        _table(table, ["simulations", *[f"T={t}" for t in hs]]),
        "",
    ]


def _methods(certificates: dict) -> list[str]:
    methods = Counter(c["method"] for c in certificates.values())
    bound_how = Counter(
        (b["verdict"], b["how"])
        for c in certificates.values()
        for b in c.get("bounds", {}).values()
    )
    width = max(
        max(
            c["V_star"]["hi"] - c["V_star"]["lo"],
            *(e["hi"] - e["lo"] for e in c["q_values"].values()),
        )
        for c in certificates.values()
    )
    ties = [k for k, c in certificates.items() if len(c["optimal_actions"]) > 1]
    resolved = [k for k, c in certificates.items() if c["ties_resolved_exactly"]]
    undecided = [k for k, c in certificates.items() if c["undecided"]]
    seconds = sum(c["seconds"] for c in certificates.values())
    lines = [
        f"- Decisions certified: {len(certificates)}; the widest enclosure of V* or of a root "
        f"Q*: {width:.2e} nats (the limit is 1e-12).",
        "- How the optimal sets were decided: "
        + ", ".join(f"{n} by {m}" for m, n in sorted(methods.items()))
        + f"; exact ties {len(ties)}, decided by the exact mode {len(resolved)}, "
        f"undecided {len(undecided)}.",
        "- Bound verdicts: "
        + ", ".join(f"{v} by {h}: {n}" for (v, h), n in sorted(bound_how.items()))
        + ".",
        f"- Certification time summed over decisions: {seconds:.1f} s.",
    ]
    if undecided:
        lines.append(f"- Undecided optimal sets: {sorted(undecided)}.")
    return [*lines, ""]


def _runs(meta: dict) -> list[str]:
    runs = meta.get("certification", {}).get("runs", [])
    if not runs:
        return []
    lines = ["Certification runs (a resumed run adds a line):", ""]
    for r in runs:
        lines.append(
            f"- `{r.get('command', '?')}` at revision `{r.get('revision', '?')}`: "
            f"{r['decisions']} decisions in {r['wall_seconds']:.0f} s wall time "
            f"(workers: {r['workers']})."
        )
    return [*lines, ""]


def _status(rows: list[dict], pick, field: str) -> tuple[str, str]:
    """(T <= FULL_UP_TO, T > FULL_UP_TO) status of the float verdicts ``field`` of the
    records ``pick`` selects: how many were certified and how many overturned."""
    cells = []
    for small in (True, False):
        rs = [r for r in rows if pick(r) and (r["horizon"] <= FULL_UP_TO) == small]
        if field == "violation":
            rs = [r for r in rs if "bound_verdict" in r]
        if not rs:
            cells.append("-")
            continue
        key = "certified_agree" if field == "agree" else "certified_violation"
        undecided = sum(r[key] is None for r in rs)
        overturned = sum(field in r["overturned"] for r in rs)
        text = f"{len(rs)} verdicts certified, {overturned} overturned"
        if undecided:
            text += f", {undecided} undecided"
        cells.append(text)
    return cells[0], cells[1]


def _figures(rows: list[dict]) -> list[str]:
    """Which figures of reports/case1.md and reports/case2.md the certificates cover."""
    case1 = lambda r: r["config"] == "1"  # noqa: E731
    case2 = lambda r: r["config"] != "1"  # noqa: E731
    rtbss = lambda r: r["planner"].startswith("rtbss-")  # noqa: E731
    pomcp = lambda r: r["planner"].startswith("pomcp-")  # noqa: E731
    figures = [
        ("case1.md: RTBSS agreement", lambda r: case1(r) and rtbss(r), "agree"),
        ("case1.md: Table II (POMCP agreement)", lambda r: case1(r) and pomcp(r), "agree"),
        ("case1.md: bound violations", lambda r: case1(r) and rtbss(r), "violation"),
        ("case2.md: Table IV (RTBSS agreement)", lambda r: case2(r) and rtbss(r), "agree"),
        ("case2.md: bound violations", lambda r: case2(r) and rtbss(r), "violation"),
    ]
    table = [[name, *_status(rows, pick, field)] for name, pick, field in figures]
    return [
        _table(table, ["figure", f"T <= {FULL_UP_TO}", f"T > {FULL_UP_TO}"]),
        "",
        f"At T <= {FULL_UP_TO} every decision of the run is certified, so a figure with no "
        "overturned verdict is certified as printed in reports/case1.md and reports/case2.md. "
        f"At T > {FULL_UP_TO} only the random sample and the flagged decisions are: those "
        "figures stay float figures, with the certified sample estimates above and every float "
        "violation certified one by one in the list below. Table III (POMCP loss) is certified "
        f"at T <= {FULL_UP_TO} by the enclosures at the end of this report. Not certified (float "
        "measurements, not verdicts): Table I and the node counts, run times, the tightness "
        "ratios U/V*, Figs. 1 and 2.",
        "",
    ]


def write_certified_report(
    records: Sequence[dict],
    certificates: dict,
    chosen: dict,
    meta: dict,
    plan: Plan,
    folder: str | Path,
) -> Path:
    """Write ``folder``/certified.md from records and certificates; returns its path."""
    rows = verdicts(records, certificates)
    cmeta = meta.get("certification", {})
    sample = cmeta.get("sample", DEFAULT_SAMPLE)
    lines = [
        "# Certified verdicts of the paper's experiments",
        "",
        f"Certifies the records of `{meta.get('command', '?')}` (seed {meta.get('seed', '?')}, "
        f"git revision `{meta.get('revision', '?')}`); the certification runs are listed "
        "below. Regenerate with `mabsense certify --results RESULTS` (or "
        "`mabsense reproduce --full --certify`).",
        "",
        "Every decision (instance, T) below was solved again by `mabsense certify`: "
        "outward-rounded float64 interval arithmetic (reference/certify/rounding.py, with the "
        "proof of every rounding, ln and entropy bound) encloses V*(b0), every root Q*(b0, a) and "
        "the four RTBSS root bounds; overlapping enclosures are refined with arb balls "
        "(python-flint) and then decided by the exact reference. An action *agrees* when it is "
        "in the certified optimal set; a bound is *violated* when its enclosure lies below V*'s. "
        f"The float verdicts are those of the records (agree: Q* >= V* - {AGREE_TOL:g}; "
        f"violation: V* - U > {AGREE_TOL:g}).",
        "",
        "## Coverage",
        "",
        f"Every decision at T <= {FULL_UP_TO}; at larger T a random sample of {sample} "
        "instances per configuration (the same instances at every such T; "
        "fast/experiments/certify/run.py) and every *flagged* decision (a float violation, or a "
        f"bound or an action within {NEAR:g} of V*). Figures below use the first two only; "
        "flagged decisions appear in the lists.",
        "",
        *_coverage(plan, chosen, certificates),
        *_runs(meta),
        *_methods(certificates),
        "## Which figures are certified",
        "",
        *_figures(rows),
        "## Certified agreement with the optimal action",
        "",
        "Cells: certified agreeing / certified decisions; the float figure on the same "
        "decisions is shown only where it differs. At T <= "
        f"{FULL_UP_TO} these are every decision of the run, so they certify the figures of "
        "reports/case1.md (RTBSS agreement, Table II) and reports/case2.md (Table IV); at "
        "larger T they certify the figures on the random sample only.",
        "",
        *_agreement(rows, plan, records, chosen),
        "## Certified bound violations",
        "",
        "Cells: decisions whose root bound is certified below V* / certified decisions; the "
        "float count on the same decisions where it differs.",
        "",
        *_violation_counts(rows, plan, chosen),
        "## Float verdicts overturned by certification",
        "",
        *_overturned(rows, certificates),
        "## Every bound violation, with its certified enclosures",
        "",
        "Every decision of the certified set (flagged ones included) where the float run "
        "found V* - U > 1e-9 or certification found U below V*.",
        "",
        *_violations(rows, certificates),
        *_pomcp_loss(rows, certificates, plan),
    ]
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "certified.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
