"""reports/case1.md and reports/case2.md, written from stored records alone.

Every figure comes from the records of ``fast.experiments`` (``mabsense
report`` regenerates both reports from a results folder without computing
anything); the paper's own numbers come from ``fast.paper``.  Percentages
carry 95% Wilson intervals (``fast.stats``).

Conventions (also stated in the reports):

* nodes are *action nodes* (b, a) — the convention whose exhaustive counts
  match the paper's Table I — with belief nodes shown beside them;
* a planner agrees with the optimum when Q*(b, a) >= V*(b) - 1e-9;
* POMCP's loss is V*(b) - Q*(b, a_POMCP); as in the paper, the mean and max
  are taken over the decisions where POMCP's action differed from optimal;
* a bound is *invalid* at an instance when its root value is below V*(b) by
  more than 1e-9 (``bound_gap`` > 1e-9).
"""

from __future__ import annotations

import statistics
from collections import defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from tabulate import tabulate

from mabsense.fast.experiments import paper
from mabsense.fast.experiments.runner import AGREE_TOL
from mabsense.fast.experiments.stats import wilson_interval

__all__ = ["write_reports"]

BOUND_NAMES = {
    "pu": "P_u greedy (paper)",
    "pk": "P_k greedy (paper)",
    "whittle": "Lagrangian (valid)",
    "whittle-k": "Lagrangian k-step (valid)",
    "occupancy": "occupancy LP dual (valid)",
}
DYNAMICS = ("slow", "medium", "fast")


def _group(records: Iterable[dict], *keys: str) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        out[tuple(r[k] for k in keys)].append(r)
    return out


def _pct(rs: list[dict]) -> str:
    """'k/n = p% [lo, hi]' for the agreeing decisions."""
    k, n = sum(r["agree"] for r in rs), len(rs)
    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def _table(rows: list, headers: list[str]) -> str:
    return tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True)


def _horizons(records: list[dict], minimum: int = 1) -> list[int]:
    return sorted({r["horizon"] for r in records if r["horizon"] >= minimum})


def _mean(values: Iterable[float]) -> float:
    values = list(values)
    return statistics.fmean(values) if values else float("nan")


# -- sections ---------------------------------------------------------------------


def table_i(records: list[dict]) -> list[str]:
    """Table I: mean exhaustive nodes per T, ours beside the paper's."""
    by_t = _group([r for r in records if r["planner"] == "exhaustive"], "horizon")
    hs = sorted(t for (t,) in by_t)
    rows = [
        ["paper (nodes expanded)"] + [_num(paper.TABLE_I_NODES.get(t)) for t in hs],
        ["ours: action nodes (b, a)"]
        + [_num(_mean(r["action_nodes"] for r in by_t[(t,)])) for t in hs],
        ["ours: belief nodes"] + [_num(_mean(r["belief_nodes"] for r in by_t[(t,)])) for t in hs],
    ]
    return [
        "## Table I: average number of nodes of the exhaustive search",
        "",
        "Mean over the sampled initial beliefs (start cell uniform over the 36 cells). An "
        "*action node* is a pair (b, a) whose Q-value is evaluated; a *belief node* is the root "
        "or a child tau(b, a, z) with p(z | b, a) > 0, leaves included. The paper's counts "
        "match the action-node convention.",
        "",
        _table(rows, ["", *[f"T={t}" for t in hs]]),
        "",
    ]


def _num(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.2e}" if x >= 1000 else f"{x:.1f}"


def agreement(records: list[dict], planners: list[str], label: Callable[[str], str]) -> list[str]:
    """Rows: planner; columns: T; cells: % agreeing with the optimum [95% CI]."""
    by = _group(records, "planner", "horizon")
    hs = _horizons(records)
    rows = [
        [label(p)] + [_pct(by[(p, t)]) if by.get((p, t)) else "-" for t in hs] for p in planners
    ]
    return [_table(rows, ["", *[f"T={t}" for t in hs]]), ""]


def nodes_and_time(records: list[dict], planners: list[str]) -> list[str]:
    """Mean action nodes and mean/median milliseconds per decision, per planner and T."""
    by = _group(records, "planner", "horizon")
    hs = _horizons(records)
    rows = []
    for p in planners:
        cells = []
        for t in hs:
            rs = by.get((p, t), [])
            if not rs:
                cells.append("-")
                continue
            ms = [1000 * r["seconds"] for r in rs]
            cells.append(
                f"{_num(_mean(r['action_nodes'] for r in rs))} / "
                f"{_mean(ms):.2f} / {statistics.median(ms):.2f}"
            )
        rows.append([p, *cells])
    return [
        "Cells: mean action nodes / mean ms / median ms per decision.",
        "",
        _table(rows, ["planner", *[f"T={t}" for t in hs]]),
        "",
    ]


def tightness(records: list[dict], bounds: list[str]) -> list[str]:
    """Mean and worst root bound / V* per bound and T, and the same gaps U/V* - 1 in
    scientific notation (the occupancy bound's are below the 4 decimals of the first)."""
    by = _group([r for r in records if "root_bound" in r], "planner", "horizon")
    hs = _horizons(records)
    rows, gap_rows = [], []
    for b in bounds:
        cells, gaps = [], []
        for t in hs:
            ratios = [
                r["root_bound"] / r["v_star"]
                for r in by.get((f"rtbss-{b}", t), [])
                if r["v_star"] > 0
            ]
            cells.append(f"{_mean(ratios):.4f} / {max(ratios):.4f}" if ratios else "-")
            gaps.append(
                f"{_mean(q - 1 for q in ratios):.2e} / {max(ratios) - 1:.2e}" if ratios else "-"
            )
        rows.append([BOUND_NAMES[b], *cells])
        gap_rows.append([BOUND_NAMES[b], *gaps])
    return [
        "Cells: mean / worst (largest) root bound divided by V*; a ratio below 1 is an invalid "
        "bound.",
        "",
        _table(rows, ["bound", *[f"T={t}" for t in hs]]),
        "",
        "Cells: mean / worst of root bound / V* - 1 (a negative mean: the bound is below V* "
        "on average; the counts of the violations section say where).",
        "",
        _table(gap_rows, ["bound", *[f"T={t}" for t in hs]]),
        "",
    ]


def violations(
    records: list[dict], bounds: list[str], config_label: Callable[[str], str]
) -> list[str]:
    """Every (instance, T) where a bound fell below V* or RTBSS lost optimality."""
    bad = [
        r
        for r in records
        if r["planner"].startswith("rtbss-")
        and (r.get("bound_gap", 0) > AGREE_TOL or not r["agree"])
    ]
    counts = _group(bad, "config", "planner", "horizon")
    count_rows = []
    for (config, planner, t), rs in sorted(counts.items()):
        invalid = sum(r.get("bound_gap", 0) > AGREE_TOL for r in rs)
        lost = sum(not r["agree"] for r in rs)
        n = sum(
            1 for r in records if (r["config"], r["planner"], r["horizon"]) == (config, planner, t)
        )
        count_rows.append([config_label(config), planner, t, f"{invalid}/{n}", f"{lost}/{n}"])
    lines = [
        "### Counts",
        "",
        _table(count_rows, ["dynamics", "planner", "T", "bound below V*", "non-optimal action"])
        if count_rows
        else "No bound fell below V* and RTBSS always returned an optimal action.",
        "",
    ]
    if bad:
        detail = [
            [
                config_label(r["config"]),
                r["instance"],
                r["horizon"],
                r["planner"],
                f"{r.get('bound_gap', 0):.3e}",
                f"{r['loss']:.3e}",
            ]
            for r in sorted(
                bad, key=lambda r: (r["config"], r["planner"], r["horizon"], r["instance"])
            )
        ]
        lines += [
            "### Every violation",
            "",
            "bound gap = V*(b) - U(b) at the root (> 0: the bound is invalid); "
            "loss = V*(b) - Q*(b, a_RTBSS).",
            "",
            _table(detail, ["dynamics", "instance", "T", "planner", "bound gap", "loss"]),
            "",
        ]
    for b in bounds:
        n_bad = sum(1 for r in bad if r["planner"] == f"rtbss-{b}")
        lines.append(f"- {BOUND_NAMES[b]}: {n_bad} violating decisions.")
    lines.append("")
    return lines


def scatter_fig1(records: list[dict], path: Path) -> None:
    """Fig. 1: RTBSS nodes with the P_u bound (x) against the P_k bound (y), T >= 3."""
    by = _group(records, "instance", "horizon", "planner")
    fig, ax = plt.subplots(figsize=(5, 5))
    for t in _horizons(records, 3):
        xs, ys = [], []
        for (i, h, p), rs in by.items():
            if h == t and p == "rtbss-pu" and (i, h, "rtbss-pk") in by:
                xs.append(rs[0]["action_nodes"])
                ys.append(by[(i, h, "rtbss-pk")][0]["action_nodes"])
        if xs:
            ax.scatter(xs, ys, s=6, label=f"T={t}")
    lim = max(
        [r["action_nodes"] for r in records if r["planner"] in ("rtbss-pu", "rtbss-pk")] + [10]
    )
    ax.plot([1, lim], [1, lim], "k--", linewidth=0.8)
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="action nodes, P_u bound",
        ylabel="action nodes, P_k bound",
        title="RTBSS nodes (Case 1)",
    )
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def runtime_fig2(records: list[dict], path: Path, planners: list[str]) -> None:
    """Fig. 2: mean runtime per decision (ms) against T, medium dynamics."""
    by = _group(records, "planner", "horizon")
    fig, ax = plt.subplots(figsize=(5, 4))
    hs = _horizons(records)
    for p in planners:
        ax.plot(
            hs,
            [1000 * _mean(r["seconds"] for r in by.get((p, t), [])) for t in hs],
            marker="o",
            label=p,
        )
    ax.set(
        yscale="log",
        xlabel="horizon T",
        ylabel="mean ms per decision",
        title="Runtime per decision (Case 2, medium)",
    )
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_time(records: list[dict], label: Callable[[str], str]) -> list[str]:
    """Total planner seconds per configuration and planner (wall time of the searches)."""
    by = _group(records, "config", "planner")
    configs = sorted({c for c, _ in by})
    planners = sorted({p for _, p in by}, key=_planner_order)
    rows = [
        [label(c)]
        + [f"{sum(r['seconds'] for r in by.get((c, p), [])):.2f}" for p in planners]
        + [f"{sum(r['seconds'] for p in planners for r in by.get((c, p), [])):.2f}"]
        for c in configs
    ]
    return [
        "## Run time",
        "",
        "Seconds spent in the searches, summed over every decision of the configuration (the "
        "run's wall time adds instance set-up and storage; see README).",
        "",
        _table(rows, ["configuration", *planners, "total"]),
        "",
    ]


def _planner_order(name: str) -> tuple:
    kind, _, option = name.partition("-")
    rank = {"exhaustive": 0, "rtbss": 1, "pomcp": 2}[kind]
    if kind == "rtbss":
        return (rank, list(BOUND_NAMES).index(option), 0)
    return (rank, 0, int(option) if option else 0)


# -- the two reports --------------------------------------------------------------------


def _header(title: str, meta: dict) -> list[str]:
    return [
        f"# {title}",
        "",
        f"Generated by `{meta.get('command', '?')}` (seed {meta.get('seed', '?')}) at git "
        f"revision `{meta.get('revision', '?')}`; {meta.get('beliefs', '?')} initial beliefs per "
        f"configuration, horizons {meta.get('horizons', '?')}. Regenerate with "
        "`mabsense report`.",
        "",
    ]


def case1(records: list[dict], meta: dict, folder: Path) -> str:
    """The Case 1 report (Tables I-III, Fig. 1, agreement, violations, valid bounds)."""
    rs = [r for r in records if r["config"] == "1"]
    bounds = sorted(
        {r["planner"].removeprefix("rtbss-") for r in rs if r["planner"].startswith("rtbss-")},
        key=list(BOUND_NAMES).index,
    )
    pomcp = sorted(
        {r["planner"] for r in rs if r["planner"].startswith("pomcp-")},
        key=lambda p: int(p.split("-")[1]),
    )
    figure = folder / "figures" / "case1_fig1_nodes.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    scatter_fig1(rs, figure)
    lines = _header("Case 1: Properties 1-3 satisfied (r_i stationary)", meta)
    lines += table_i(rs)
    lines += [
        "## Fig. 1: RTBSS nodes with the P_u and the P_k bound",
        "",
        f"![Fig. 1]({figure.relative_to(folder).as_posix()})",
        "",
        "## RTBSS agreement with the optimal action",
        "",
        f"The paper says {paper.CASE1_RTBSS_AGREEMENT:.0f}% for both greedy bounds. "
        "95% Wilson intervals in brackets.",
        "",
    ]
    lines += agreement(
        rs, [f"rtbss-{b}" for b in bounds], lambda p: BOUND_NAMES[p.split("-", 1)[1]]
    )
    lines += ["## Nodes and time per decision", ""]
    lines += nodes_and_time(rs, ["exhaustive"] + [f"rtbss-{b}" for b in bounds] + pomcp)
    lines += ["## Tightness of the bounds at the root", ""]
    lines += tightness(rs, bounds)
    lines += pomcp_tables(rs, pomcp)
    lines += ["## Bound violations and non-optimal RTBSS actions", ""]
    lines += [
        "Case 1 satisfies Properties 1-3, yet the exact reference shows that the paper's greedy "
        "bounds are not guaranteed there either (reports/theory.md); every violation found in "
        "this run is listed.",
        "",
    ]
    lines += violations(rs, bounds, lambda c: "Case 1")
    lines += run_time(rs, lambda c: "Case 1")
    return "\n".join(lines)


def pomcp_tables(records: list[dict], pomcp: list[str]) -> list[str]:
    """Tables II and III: POMCP agreement and loss, ours beside the paper's."""
    by = _group(records, "planner", "horizon")
    hs = _horizons(records, 2)
    agree_rows, loss_rows = [], []
    for p in pomcp:
        n = int(p.split("-")[1])
        paper_agree = paper.TABLE_II_POMCP_AGREEMENT.get(n, {})
        agree_rows.append(
            [f"{n}"] + [f"{_pct(by[(p, t)])} (paper {paper_agree.get(t, '-')})" for t in hs]
        )
        cells = []
        for t in hs:
            lost = [r["loss"] for r in by[(p, t)] if not r["agree"]]
            ref = paper.TABLE_III_POMCP_LOSS.get(n, {}).get(t)
            ours = f"{_mean(lost):.4f} / {max(lost):.4f}" if lost else "0 / 0"
            cells.append(ours + (f" (paper {ref[0]:.4f} / {ref[1]:.4f})" if ref else ""))
        loss_rows.append([f"{n}", *cells])
    return [
        "## Table II: POMCP recommendations agreeing with optimal",
        "",
        _table(agree_rows, ["simulations", *[f"T={t}" for t in hs]]),
        "",
        "## Table III: POMCP performance loss (mean / max over the disagreeing decisions)",
        "",
        _table(loss_rows, ["simulations", *[f"T={t}" for t in hs]]),
        "",
    ]


def case2(records: list[dict], meta: dict, folder: Path) -> str:
    """The Case 2 report (Table IV, Fig. 2, violations, valid bounds)."""
    rs = [r for r in records if r["config"].startswith("2-")]
    bounds = sorted(
        {r["planner"].removeprefix("rtbss-") for r in rs if r["planner"].startswith("rtbss-")},
        key=list(BOUND_NAMES).index,
    )
    figure = folder / "figures" / "case2_fig2_runtime.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    medium = [r for r in rs if r["config"] == "2-medium"]
    runtime_fig2(medium, figure, ["exhaustive"] + [f"rtbss-{b}" for b in bounds])
    lines = _header("Case 2: Property 2 not satisfied (r_i = w_i)", meta)
    lines += ["## Table IV: RTBSS agreement with the optimal action", ""]
    hs = _horizons(rs, 2)
    by = _group(rs, "config", "planner", "horizon")
    rows = []
    for d in DYNAMICS:
        for b in bounds:
            ref = paper.TABLE_IV_RTBSS_AGREEMENT.get((d, b), {})
            rows.append(
                [d, BOUND_NAMES[b]]
                + [
                    f"{_pct(by[(f'2-{d}', f'rtbss-{b}', t)])}"
                    + (f" (paper {ref[t]:.1f}%)" if t in ref else "")
                    if by.get((f"2-{d}", f"rtbss-{b}", t))
                    else "-"
                    for t in hs
                ]
            )
    lines += [_table(rows, ["dynamics", "bound", *[f"T={t}" for t in hs]]), ""]
    lines += [
        "## Fig. 2: mean runtime per decision (medium dynamics)",
        "",
        f"![Fig. 2]({figure.relative_to(folder).as_posix()})",
        "",
    ]
    for d in DYNAMICS:
        sub = [r for r in rs if r["config"] == f"2-{d}"]
        if sub:
            lines += [f"## Nodes, time and tightness: {d} dynamics", ""]
            lines += nodes_and_time(sub, ["exhaustive"] + [f"rtbss-{b}" for b in bounds])
            lines += tightness(sub, bounds)
    lines += ["## Bound violations and non-optimal RTBSS actions", ""]
    lines += violations(rs, bounds, lambda c: c.removeprefix("2-"))
    lines += run_time(rs, lambda c: f"Case 2, {c.removeprefix('2-')}")
    return "\n".join(lines)


def write_reports(records: list[dict], meta: dict, folder: str | Path = "reports") -> list[Path]:
    """Write case1.md and/or case2.md (whichever configurations the records hold)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    if any(r["config"] == "1" for r in records):
        path = folder / "case1.md"
        path.write_text(case1(records, meta, folder), encoding="utf-8")
        written.append(path)
    if any(r["config"].startswith("2-") for r in records):
        path = folder / "case2.md"
        path.write_text(case2(records, meta, folder), encoding="utf-8")
        written.append(path)
    return written
