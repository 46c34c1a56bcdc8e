"""The occupancy LP's tightness, from the exact brackets a run stores.

A run computes, at the root belief of its first instances of every configuration and
at every horizon up to ``OCCUPANCY_UP_TO``, the certified bracket lower <= LP <= upper
of the occupancy LP and V* (fast/experiments/runs/occupancy.py; the exact reference,
reference/occupancy.py).  This section reports, per configuration and T, how far the
certified upper end lies above V* ((upper - V*) / V*: mean and worst), how wide the
bracket is ((upper - lower) / V*, widest), and on how many instances the LP is
certainly looser than V* (lower > V*, a certified comparison).  The ratios are float
views of exact differences.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from mabsense.fast.experiments.reports.sections import group, table

__all__ = ["occupancy_section"]


def occupancy_section(
    brackets: Sequence[dict], label: Callable[[str], str], heading: str = "##"
) -> list[str]:
    """The lines of the section (module docstring); none without brackets."""
    if not brackets:
        return []
    by = group(brackets, "config", "horizon")
    rows = []
    for (config, horizon), bs in sorted(by.items()):
        upper = [b["upper_gap"] / b["v_star"] for b in bs]
        width = [(b["upper_gap"] - b["lower_gap"]) / b["v_star"] for b in bs]
        rows.append(
            [
                label(config),
                f"T={horizon}",
                str(len(bs)),
                f"{sum(upper) / len(upper):.2e} / {max(upper):.2e}",
                f"{max(width):.1e}",
                f"{sum(b['exceeds'] for b in bs)}/{len(bs)}",
                f"{sum(b['valid'] for b in bs)}/{len(bs)}",
            ]
        )
    instances = sorted({b["instance"] for b in brackets})
    horizons = sorted({b["horizon"] for b in brackets})
    return [
        f"{heading} Tightness of the occupancy LP (exact reference)",
        "",
        "The occupancy LP bound (reference/occupancy.py) is certified exactly, not run in "
        f"the search: on the root beliefs of instances {instances[0]}..{instances[-1]} of "
        f"each configuration, at T = {', '.join(map(str, horizons))}, the exact reference "
        "brackets the LP's optimum, lower <= LP <= upper (`mabsense exact --occupancy`), "
        "and solves V* exactly (fast/experiments/runs/occupancy.py). Cells: (upper - V*) / "
        "V*, mean / worst; the widest bracket (upper - lower) / V*; the instances where the "
        "LP is certainly looser than V* (lower > V*, certified); the instances where upper "
        ">= V* is certified (the bound's validity, a theorem).",
        "",
        table(
            rows,
            [
                "configuration",
                "T",
                "instances",
                "(U - V*) / V*",
                "widest (U - L) / V*",
                "L > V*",
                "U >= V*",
            ],
        ),
        "",
    ]
