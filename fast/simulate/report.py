"""The markdown report of a closed-loop comparison, written from stored records alone.

Sections: a summary table (means and 95% t intervals over the episodes), the
paired differences against greedy (fast/simulate/summary.py: the episodes share
their truth, so differences are taken episode by episode), a figure of the mean
belief entropy H(b_t) against the step with 95% bands, and a figure of the mean
cumulative reward sum_{k <= t} R(b_k, a_k).  All figures are in nats.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from tabulate import tabulate

from mabsense.fast.simulate.summary import band, by_planner, mean_interval, paired, verdict

__all__ = ["BASELINE", "comparison_sections", "write_report"]

#: The planner every other is paired against.
BASELINE = "greedy"


def _table(rows: list, headers: list[str]) -> str:
    return tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True)


def summary_table(records: Sequence[dict]) -> list[str]:
    """Per planner: episodes and the mean [95% interval] of each figure."""
    rows = []
    for name, rs in by_planner(records).items():
        per_step = [statistics.fmean(s["seconds"] for s in r["steps"]) for r in rs]
        nodes = [statistics.fmean(s["belief_nodes"] for s in r["steps"]) for r in rs]
        rows.append(
            [
                name,
                str(len(rs)),
                mean_interval(r["discounted_reward"] for r in rs).text(),
                mean_interval(r["total_reward"] for r in rs).text(),
                mean_interval(r["final_entropy"] for r in rs).text(),
                mean_interval(1e3 * s for s in per_step).text(3),
                f"{statistics.fmean(nodes):.4g}",
            ]
        )
    headers = [
        "planner",
        "episodes",
        "discounted reward",
        "total reward",
        "final entropy",
        "ms per step",
        "belief nodes per step",
    ]
    return [_table(rows, headers), ""]


def paired_table(records: Sequence[dict], baseline: str = BASELINE) -> list[str]:
    """Paired differences planner - baseline: discounted and total reward, final entropy."""
    reward = paired(records, baseline, "discounted_reward")
    total = paired(records, baseline, "total_reward")
    entropy = paired(records, baseline, "final_entropy")
    rows = []
    for name, d in reward.items():
        rows.append(
            [
                name,
                d.text(),
                total[name].text(),
                entropy[name].text(),
                verdict(d),
                verdict(entropy[name], "higher", "lower"),
            ]
        )
    headers = [
        "planner",
        "discounted reward - greedy's",
        "total reward - greedy's",
        "final entropy - greedy's",
        "discounted reward vs greedy",
        "final entropy vs greedy",
    ]
    return [_table(rows, headers), ""]


def _curves(rs: list[dict], key: str) -> np.ndarray:
    """Episodes x (steps + 1): the entropy H(b_t) from b_0, or the cumulative reward from 0."""
    if key == "entropy":
        return np.array([[r["initial_entropy"]] + [s["entropy"] for s in r["steps"]] for r in rs])
    return np.array(
        [np.concatenate([[0.0], np.cumsum([s["reward"] for s in r["steps"]])]) for r in rs]
    )


def figure(records: Sequence[dict], key: str, path: Path, title: str) -> None:
    """Mean entropy (``key`` "entropy") or cumulative reward ("reward") against the step,
    one line per planner with its 95% band; with greedy among the planners, a second
    panel of the paired difference planner - greedy (episode by episode) and its band,
    for every planner but greedy and random (whose gap would squash the scale)."""
    groups = {
        name: rs
        for name, rs in by_planner(records).items()
        if len({len(r["steps"]) for r in rs}) == 1
    }
    base = groups.get(BASELINE)
    pairs = base is not None and len(groups) > 1
    fig, axes = plt.subplots(1, 2 if pairs else 1, figsize=(11.0 if pairs else 6.4, 4.0))
    axes = np.atleast_1d(axes)
    unit = "belief entropy H(b_t)" if key == "entropy" else "sum of R(b_k, a_k) over k < t"
    for i, (name, rs) in enumerate(groups.items()):
        curves = _curves(rs, key)
        color = f"C{i}"
        _plot_band(axes[0], curves, name, color)
        if pairs and name not in (BASELINE, "random"):  # random would squash the scale
            by_episode = {r["instance"]: c for r, c in zip(base, _curves(base, key), strict=True)}
            mine = [
                c - by_episode[r["instance"]]
                for r, c in zip(rs, curves, strict=True)
                if r["instance"] in by_episode and len(c) == len(by_episode[r["instance"]])
            ]
            if mine:
                _plot_band(axes[1], np.array(mine), name, color)
    axes[0].set_ylabel(f"{unit} (nats)")
    axes[0].set_title(title, fontsize="medium")
    if pairs:
        axes[1].axhline(0.0, color="k", linewidth=0.8)
        axes[1].set_ylabel("paired difference to greedy (nats)")
        axes[1].set_title(
            "planner - greedy, episode by episode (random left out)", fontsize="medium"
        )
    for ax in axes:
        ax.set_xlabel("step t")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_band(ax: plt.Axes, curves: np.ndarray, name: str, color: str) -> None:
    mean, low, high = band(curves)
    steps = np.arange(mean.shape[0])
    ax.plot(steps, mean, label=name, color=color)
    ax.fill_between(steps, low, high, color=color, alpha=0.2, linewidth=0)


def comparison_sections(
    records: Sequence[dict], folder: Path, stem: str, heading: str = "##", label: str = ""
) -> list[str]:
    """The summary, paired differences and both figures of one comparison (figures
    go to ``folder/figures/{stem}_entropy.png`` and ``_reward.png``)."""
    entropy_png = folder / "figures" / f"{stem}_entropy.png"
    reward_png = folder / "figures" / f"{stem}_reward.png"
    suffix = f": {label}" if label else ""
    figure(records, "entropy", entropy_png, f"Mean belief entropy{suffix}")
    figure(records, "reward", reward_png, f"Mean cumulative reward{suffix}")
    lines = [
        f"{heading} Summary{suffix}",
        "",
        "Means over the episodes with 95% t intervals in brackets; rewards R(b, a) and "
        "entropies in nats; discounted reward = sum_t gamma^t R(b_t, a_t) from t = 0; "
        "ms per step is the planner's search time.",
        "",
        *summary_table(records),
    ]
    names = by_planner(records)
    if BASELINE in names and len(names) > 1:
        lines += [
            f"{heading} Paired differences against greedy{suffix}",
            "",
            "Episode by episode (the planners of an episode share its truth and sensor "
            "errors), mean [95% t interval] of planner - greedy. *Measurably more* means "
            "the whole interval lies above 0.",
            "",
            *paired_table(records),
        ]
    lines += [
        f"{heading} Belief entropy and cumulative reward{suffix}",
        "",
        f"![entropy](figures/{entropy_png.name})",
        "",
        f"![cumulative reward](figures/{reward_png.name})",
        "",
    ]
    return lines


def write_report(records: Sequence[dict], meta: dict, path: str | Path) -> Path:
    """Write the markdown report of one comparison to ``path`` (figures beside it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Closed-loop comparison",
        "",
        f"Generated by `{meta.get('command', '?')}` at git revision "
        f"`{meta.get('revision', '?')}`: problem {meta.get('problem', '?')}, "
        f"{meta.get('episodes', '?')} episodes of {meta.get('steps', '?')} steps, seed "
        f"{meta.get('seed', '?')}.",
        "",
    ]
    lines += comparison_sections(records, path.parent, path.stem)
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
