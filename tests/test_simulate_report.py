"""Closed-loop statistics, the comparison report and the study of ``mabsense reproduce``."""

from __future__ import annotations

import statistics
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.fast.simulate.summary import (
    by_planner,
    mean_interval,
    paired,
    summary,
    t_quantile,
    verdict,
)

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    ("df", "quantile"),  # two-sided 95% Student t quantiles, from printed tables
    [(1, 12.706), (2, 4.303), (5, 2.571), (9, 2.262), (19, 2.093), (99, 1.984), (10**6, 1.960)],
)
def test_t_quantiles(df: int, quantile: float) -> None:
    assert t_quantile(df) == pytest.approx(quantile, abs=6e-4)


def test_mean_interval() -> None:
    xs = [1.0, 2.0, 4.0, 7.0]
    i = mean_interval(xs)
    half = t_quantile(3) * statistics.stdev(xs) / 2
    assert (i.mean, i.low, i.high, i.n) == pytest.approx((3.5, 3.5 - half, 3.5 + half, 4))
    assert mean_interval([2.0]).low is None and mean_interval([2.0]).text() == "2.0000"
    with pytest.raises(ValueError, match="values"):
        mean_interval([])


def rec(planner: str, episode: int, reward: float, entropy: float = 1.0) -> dict:
    kind = {"greedy": "Greedy", "random": "Random"}.get(planner, "RTBSS")
    return {
        "planner": planner,
        "instance": episode,
        "horizon": 3,
        "settings": {"type": kind},
        "discounted_reward": reward,
        "total_reward": reward,
        "final_entropy": entropy,
        "steps": [{"seconds": 0.001, "belief_nodes": 1}],
    }


def test_paired_differences_use_the_shared_episodes() -> None:
    # greedy varies a lot between episodes, the planner is greedy + 0.1 in each one:
    # the paired interval is tight around 0.1 though the two means' intervals overlap
    greedy = [5.0, 9.0, 1.0, 7.0]
    records = [rec("greedy", e, g) for e, g in enumerate(greedy)]
    records += [rec("rtbss", e, g + 0.1 + 0.001 * e) for e, g in enumerate(greedy)]
    d = paired(records, "greedy")["rtbss T=3"]
    assert d.mean == pytest.approx(0.1015) and d.low > 0.09 and verdict(d) == "measurably more"
    m = summary(records)
    assert m["greedy"]["discounted_reward"]["high"] > m["rtbss T=3"]["discounted_reward"]["low"]
    worse = [rec("greedy", e, g) for e, g in enumerate(greedy)]
    worse += [rec("rtbss", e, g - 0.2 + 0.01 * e) for e, g in enumerate(greedy)]
    assert verdict(paired(worse, "greedy")["rtbss T=3"]) == "measurably less"
    mixed = [rec("greedy", e, 1.0) for e in range(3)]
    mixed += [rec("rtbss", e, 1.0 + d) for e, d in enumerate((0.1, -0.1, 0.05))]
    assert verdict(paired(mixed, "greedy")["rtbss T=3"]) == "no measurable difference"
    assert list(by_planner(records)) == ["greedy", "rtbss T=3"]
    with pytest.raises(ValueError, match="baseline"):
        paired(records, "random")


def test_reproduce_writes_the_closed_loop_study(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    results, reports = tmp_path / "results", tmp_path / "reports"
    argv = ["reproduce", "--beliefs", "1", "--horizons", "1", "--case", "1", "--episodes", "2"]
    argv += ["--seed", "4", "--quiet", "--results", str(results), "--reports", str(reports)]
    assert main(argv) == 0
    assert f"wrote {reports / 'closed_loop.md'}" in capsys.readouterr().out
    text = (reports / "closed_loop.md").read_text()
    assert "## Answer" in text and "2 episodes of 50 steps" in text and "--episodes 2" in text
    for planner in ("greedy", "random", "exhaustive T=3", "rtbss-whittle-k T=6", "pomcp-1000 T=6"):
        assert f"| {planner} " in text
    assert "Case 2" not in text.split("## Answer")[1].split("## Run time")[0]
    for name in ("closed_loop_1_entropy.png", "closed_loop_1_reward.png"):
        assert (reports / "figures" / name).stat().st_size > 0
    (reports / "closed_loop.md").unlink()
    assert main(["report", "--results", str(results), "--reports", str(reports)]) == 0
    assert (reports / "closed_loop.md").read_text() == text
    capsys.readouterr()
    assert main(argv) == 0  # everything stored: nothing recomputed
    assert "closed loop: 2 of 2 episodes already stored" in capsys.readouterr().err
