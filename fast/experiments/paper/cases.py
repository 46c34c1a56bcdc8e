"""reports/case1.md and reports/case2.md: the paper's tables beside ours, from stored records.

Every figure comes from the stored records of a run (fast/experiments/runs/; ``mabsense
report`` regenerates both reports from a results folder without computing anything);
the paper's own numbers come from module ``numbers``.  The sections that any problem
family has (agreement, nodes and time, tightness, violations, run time) are the
generic ones of fast/experiments/reports/sections.py; this module adds what only the
paper's four configurations have: Tables I-IV with the paper's figures, Fig. 1 and 2,
and the split into Case 1 and Case 2.  The exact occupancy LP's tightness comes from
the brackets the run stores (fast/experiments/reports/occupancy.py).

POMCP's loss is V*(b) - Q*(b, a_POMCP); as in the paper, the mean and max are taken
over the decisions where POMCP's action differed from optimal.  Coverage marks
("(n of N)" after a figure computed from fewer records than planned) are those of
fast/experiments/reports/coverage.py (issue 10; tests/test_faults_reports.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from mabsense.fast.experiments.paper import numbers as paper
from mabsense.fast.experiments.reports.coverage import Coverage, coverage, mark, partial
from mabsense.fast.experiments.reports.occupancy import occupancy_section
from mabsense.fast.experiments.reports.sections import (
    BOUND_NAMES,
    agreement,
    group,
    horizons,
    mean,
    nodes_and_time,
    num,
    pct,
    run_time,
    save_figure,
    table,
    tightness,
    violations,
    write_text,
)

if TYPE_CHECKING:
    from mabsense.fast.experiments.runs.plan import Plan

__all__ = ["case1", "case2", "write_reports"]

DYNAMICS = ("slow", "medium", "fast")


def table_i(records: list[dict], planned: int | None = None) -> list[str]:
    """Table I: mean exhaustive nodes per T, ours beside the paper's."""
    by_t = group([r for r in records if r["planner"] == "exhaustive"], "horizon")
    hs = sorted(t for (t,) in by_t)

    def ours(field: str, t: int) -> str:
        rs = by_t[(t,)]
        return mark(num(mean(r[field] for r in rs)), len(rs), planned)

    rows = [
        ["paper (nodes expanded)"] + [num(paper.TABLE_I_NODES.get(t)) for t in hs],
        ["ours: action nodes (b, a)"] + [ours("action_nodes", t) for t in hs],
        ["ours: belief nodes"] + [ours("belief_nodes", t) for t in hs],
    ]
    return [
        "## Table I: average number of nodes of the exhaustive search",
        "",
        "Mean over the sampled initial beliefs (start cell uniform over the 36 cells). An "
        "*action node* is a pair (b, a) whose Q-value is evaluated; a *belief node* is the root "
        "or a child tau(b, a, z) with p(z | b, a) > 0, leaves included. The paper's counts "
        "match the action-node convention.",
        "",
        table(rows, ["", *[f"T={t}" for t in hs]]),
        "",
    ]


def scatter_fig1(records: list[dict], path: Path, note: str = "") -> None:
    """Fig. 1: RTBSS nodes with the P_u bound (x) against the P_k bound (y), T >= 3."""
    by = group(records, "instance", "horizon", "planner")
    fig, ax = plt.subplots(figsize=(5, 5))
    for t in horizons(records, 3):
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
        title=f"RTBSS nodes (Case 1){note}",
    )
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def runtime_fig2(records: list[dict], path: Path, planners: list[str], note: str = "") -> None:
    """Fig. 2: mean runtime per decision (ms) against T, medium dynamics."""
    by = group(records, "planner", "horizon")
    fig, ax = plt.subplots(figsize=(5, 4))
    hs = horizons(records)
    for p in planners:
        ax.plot(
            hs,
            [1000 * mean(r["seconds"] for r in by.get((p, t), [])) for t in hs],
            marker="o",
            label=p,
        )
    ax.set(
        yscale="log",
        xlabel="horizon T",
        ylabel="mean ms per decision",
        title=f"Runtime per decision (Case 2, medium){note}",
    )
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def _header(
    title: str,
    meta: dict,
    stored: tuple[int, int] | None = None,
    cover: Coverage | None = None,
    partial_note: bool = True,
) -> list[str]:
    lines = [
        f"# {title}",
        "",
        f"Generated by `{meta.get('command', '?')}` (seed {meta.get('seed', '?')}) at git "
        f"revision `{meta.get('revision', '?')}`; {meta.get('beliefs', '?')} initial beliefs per "
        f"configuration, horizons {meta.get('horizons', '?')}. "
        "Regenerate with `mabsense report`.",
        "",
        "Which figures are certified: the agreement percentages and the bound-violation counts "
        "below are float64 verdicts of the records (tolerance 1e-9); every decision at "
        "T <= 4 and a sample of those at larger T is certified by interval arithmetic and the "
        "exact reference in [the certified verdicts](certified.md) (`mabsense certify "
        "--results`), which lists any decision whose float verdict the certificate changes. "
        "The occupancy LP table is certified as it stands; node counts and times are "
        "measurements.",
        "",
    ]
    if stored is not None:
        done, total = stored
        whole = "" if cover is None else f" ({cover.stored} of {cover.total} tasks of the plan)"
        lines += [f"Coverage: {done} of {total} tasks of this case stored{whole}.", ""]
        if done < total and partial_note:
            lines += [
                "**Partial results:** the run stopped before its plan was done. A figure "
                "followed by (n of N) is computed from n of the N records planned for it.",
                "",
            ]
    return lines


def _empty(title: str, meta: dict, stored: tuple[int, int], case: str, cover: Coverage) -> str:
    """The report of a case of the plan without any stored record."""
    lines = _header(title, meta, stored, cover, partial_note=False)
    lines += [
        f"No records of {case} are stored yet (0 of {stored[1]} tasks): there is nothing to "
        "report. Rerun the command above to compute them (it resumes where the run stopped).",
        "",
    ]
    return "\n".join(lines)


def _bounds(records: list[dict]) -> list[str]:
    return sorted(
        {r["planner"].removeprefix("rtbss-") for r in records if r["planner"].startswith("rtbss-")},
        key=list(BOUND_NAMES).index,
    )


def case1(
    records: list[dict],
    meta: dict,
    folder: Path,
    cover: Coverage | None = None,
    brackets: Sequence[dict] = (),
) -> str:
    """The Case 1 report (Tables I-III, Fig. 1, agreement, violations, valid bounds)."""
    rs = [r for r in records if r["config"] == "1"]
    title = "Case 1: Properties 1-3 satisfied (r_i stationary)"
    stored = None if cover is None else cover.tasks(["1"])
    if not rs and stored is not None:
        return _empty(title, meta, stored, "Case 1", cover)
    planned = None if cover is None else cover.beliefs
    hs = len(cover.horizons) if cover is not None else 1
    bounds = _bounds(rs)
    pomcp = sorted(
        {r["planner"] for r in rs if r["planner"].startswith("pomcp-")},
        key=lambda p: int(p.split("-")[1]),
    )
    figure = folder / "figures" / "case1_fig1_nodes.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    pairs = [r for r in rs if r["planner"] == "rtbss-pu" and r["horizon"] >= 3]
    wanted = len([t for t in (cover.horizons if cover else ()) if t >= 3])
    scatter_fig1(rs, figure, partial(pairs, None if planned is None else planned * wanted))
    lines = _header(title, meta, stored, cover)
    lines += table_i(rs, planned)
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
        rs, [f"rtbss-{b}" for b in bounds], lambda p: BOUND_NAMES[p.split("-", 1)[1]], planned
    )
    lines += ["## Nodes and time per decision", ""]
    lines += nodes_and_time(rs, ["exhaustive"] + [f"rtbss-{b}" for b in bounds] + pomcp, planned)
    lines += ["## Tightness of the bounds at the root", ""]
    lines += tightness(rs, bounds, planned)
    lines += occupancy_section([b for b in brackets if b["config"] == "1"], lambda c: "Case 1")
    lines += pomcp_tables(rs, pomcp, planned)
    lines += ["## Bound violations and non-optimal RTBSS actions", ""]
    lines += [
        "Case 1 satisfies Properties 1-3, yet the exact reference shows that the paper's greedy "
        "bounds are not guaranteed there either (reports/theory.md); every violation found in "
        "this run is listed.",
        "",
    ]
    lines += violations(rs, bounds, lambda c: "Case 1", planned, hs)
    lines += run_time(rs, lambda c: "Case 1", None if planned is None else planned * hs)
    return "\n".join(lines)


#: Tables II and III set our POMCP beside the paper's: not the same algorithm.
POMCP_NOTE = (
    "Not like for like: our POMCP is UCT over the belief MDP, each node holding the exact "
    "factored belief and each step scored by the exact reward R(b, a) "
    "(fast/search/pomcp.py); the paper's is Silver and Veness's particle POMCP, whose "
    "belief and reward are estimated from particles. The paper's figures are in brackets."
)


def pomcp_tables(records: list[dict], pomcp: list[str], planned: int | None = None) -> list[str]:
    """Tables II and III: POMCP agreement and loss, ours beside the paper's."""
    by = group(records, "planner", "horizon")
    hs = horizons(records, 2)
    agree_rows, loss_rows = [], []
    for p in pomcp:
        n = int(p.split("-")[1])
        paper_agree = paper.TABLE_II_POMCP_AGREEMENT.get(n, {})
        agree_rows.append(
            [f"{n}"]
            + [
                f"{mark(pct(by[(p, t)]), len(by[(p, t)]), planned)} "
                f"(paper {paper_agree.get(t, '-')})"
                if by.get((p, t))
                else "-"
                for t in hs
            ]
        )
        cells = []
        for t in hs:
            if not by.get((p, t)):
                cells.append("-")
                continue
            lost = [r["loss"] for r in by[(p, t)] if not r["agree"]]
            ref = paper.TABLE_III_POMCP_LOSS.get(n, {}).get(t)
            ours = f"{mean(lost):.4f} / {max(lost):.4f}" if lost else "0 / 0"
            ours = mark(ours, len(by[(p, t)]), planned)
            cells.append(ours + (f" (paper {ref[0]:.4f} / {ref[1]:.4f})" if ref else ""))
        loss_rows.append([f"{n}", *cells])
    return [
        "## Table II: POMCP recommendations agreeing with optimal",
        "",
        POMCP_NOTE,
        "",
        table(agree_rows, ["simulations", *[f"T={t}" for t in hs]]),
        "",
        "## Table III: POMCP performance loss (mean / max over the disagreeing decisions)",
        "",
        "The same caveat as Table II: UCT on the exact belief, not the paper's particle POMCP.",
        "",
        table(loss_rows, ["simulations", *[f"T={t}" for t in hs]]),
        "",
    ]


def case2(
    records: list[dict],
    meta: dict,
    folder: Path,
    cover: Coverage | None = None,
    brackets: Sequence[dict] = (),
) -> str:
    """The Case 2 report (Table IV, Fig. 2, violations, valid bounds)."""
    rs = [r for r in records if r["config"].startswith("2-")]
    title = "Case 2: Property 2 not satisfied (r_i = w_i)"
    configs = [c for c in (cover.configs if cover else ()) if c.startswith("2-")]
    stored = None if cover is None else cover.tasks(configs)
    if not rs and stored is not None:
        return _empty(title, meta, stored, "Case 2", cover)
    planned = None if cover is None else cover.beliefs
    n_h = len(cover.horizons) if cover is not None else 1
    bounds = _bounds(rs)
    figure = folder / "figures" / "case2_fig2_runtime.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    medium = [r for r in rs if r["config"] == "2-medium"]
    fig_planners = ["exhaustive"] + [f"rtbss-{b}" for b in bounds]
    want = None if planned is None else planned * n_h * len(fig_planners)
    runtime_fig2(medium, figure, fig_planners, partial(medium, want))
    lines = _header(title, meta, stored, cover)
    lines += ["## Table IV: RTBSS agreement with the optimal action", ""]
    hs = horizons(rs, 2)
    by = group(rs, "config", "planner", "horizon")
    rows = []
    for d in DYNAMICS:
        for b in bounds:
            ref = paper.TABLE_IV_RTBSS_AGREEMENT.get((d, b), {})
            rows.append(
                [d, BOUND_NAMES[b]]
                + [
                    mark(
                        pct(by[(f"2-{d}", f"rtbss-{b}", t)]),
                        len(by[(f"2-{d}", f"rtbss-{b}", t)]),
                        planned,
                    )
                    + (f" (paper {ref[t]:.1f}%)" if t in ref else "")
                    if by.get((f"2-{d}", f"rtbss-{b}", t))
                    else "-"
                    for t in hs
                ]
            )
    lines += [table(rows, ["dynamics", "bound", *[f"T={t}" for t in hs]]), ""]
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
            lines += nodes_and_time(sub, ["exhaustive"] + [f"rtbss-{b}" for b in bounds], planned)
            lines += tightness(sub, bounds, planned)
    lines += occupancy_section(
        [b for b in brackets if b["config"].startswith("2-")],
        lambda c: f"Case 2, {c.removeprefix('2-')}",
    )
    lines += ["## Bound violations and non-optimal RTBSS actions", ""]
    lines += violations(
        rs, bounds, lambda c: c.removeprefix("2-"), planned, n_h * max(len(configs), 1)
    )
    lines += run_time(
        rs, lambda c: f"Case 2, {c.removeprefix('2-')}", None if planned is None else planned * n_h
    )
    return "\n".join(lines)


def write_reports(
    records: list[dict],
    meta: dict,
    folder: str | Path = "reports",
    plan: Plan | None = None,
    brackets: Sequence[dict] = (),
) -> list[Path]:
    """Write case1.md and/or case2.md.

    Without ``plan``: the cases the records hold.  With ``plan``: every case of the
    plan, each with its coverage (module ``coverage``), a case without records
    included.  ``brackets``: the run's exact occupancy brackets (``ResultStore.occupancy``).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cover = None if plan is None else coverage(records, plan)
    if cover is None:
        cases = {
            "1": any(r["config"] == "1" for r in records),
            "2": any(r["config"].startswith("2-") for r in records),
        }
    else:
        cases = {"1": "1" in cover.configs, "2": any(c.startswith("2-") for c in cover.configs)}
    written = []
    for case, make in (("1", case1), ("2", case2)):
        if cases[case]:
            path = folder / f"case{case}.md"
            write_text(path, make(records, meta, folder, cover, brackets))
            written.append(path)
    return written
