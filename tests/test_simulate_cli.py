"""``mabsense simulate``: the JSON shape, the store, workers, GIF and report, bad options."""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest
from PIL import Image

from mabsense.cli import main
from mabsense.fast.experiments.runs.store import ResultStore
from mabsense.fast.search.baselines import Greedy, Random
from mabsense.fast.search.planners import POMCP, RTBSS
from mabsense.fast.simulate import episodes as ep
from mabsense.fast.simulate.loop import STEP_KEYS
from tests.cases import CASES

ROOT = Path(__file__).resolve().parent.parent
PROBLEM = str(ROOT / "tests" / "problems" / "two_cells_case1.json")


def grid_file(tmp_path: Path) -> str:
    """A 3x2 Case 2 problem file (r_i = w_i), agent in cell 4."""
    path = tmp_path / "grid.json"
    data = {
        "domain": "monitoring",
        "grid": [3, 2],
        "x0": 4,
        "prior": ["1/10", "1/2", "9/10", "3/10", "7/10", "1/5"],
        "sensed": {"p01": "1/5", "p11": "4/5"},
        "unsensed": "same",
        "q_minus": "1/20",
        "q_plus": "1/20",
        "gamma": "19/20",
    }
    path.write_text(json.dumps(data))
    return str(path)


def timeless(records: list[dict]) -> list[dict]:
    """Records without their wall-clock fields (the only ones that may differ)."""
    out = []
    for r in records:
        r = {k: v for k, v in r.items() if k not in ep.CLOCK_KEYS}
        r["steps"] = [{k: v for k, v in s.items() if k != "seconds"} for s in r["steps"]]
        out.append(r)
    return out


def stored(results: Path) -> list[tuple]:
    db = sqlite3.connect(results / "simulate.sqlite")
    rows = db.execute("SELECT * FROM items WHERE kind = 'episodes' ORDER BY key").fetchall()
    db.close()
    return rows


def test_json_shape(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    argv = ["simulate", PROBLEM, "--compare", "rtbss,pomcp,greedy,random", "-T", "2"]
    argv += ["--steps", "4", "--episodes", "3", "--seed", "5", "--sims", "20", "--json"]
    argv += ["--quiet", "--results", str(tmp_path / "r")]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"episodes", "summary"}
    assert len(out["episodes"]) == 4 * 3
    for e in out["episodes"]:
        assert set(e) == {"planner", "seed", "steps", "total_reward", "discounted_reward"}
        assert [tuple(s) for s in e["steps"]] == [STEP_KEYS] * 4
        assert e["total_reward"] == pytest.approx(sum(s["reward"] for s in e["steps"]))
    assert set(out["summary"]) == {"rtbss-whittle-k", "pomcp-20", "greedy", "random"}
    for entry in out["summary"].values():
        assert set(entry) == {
            "horizon",
            "episodes",
            "discounted_reward",
            "final_entropy",
            "seconds_per_step",
        }
        for key in ("discounted_reward", "final_entropy", "seconds_per_step"):
            i = entry[key]
            assert i["low"] <= i["mean"] <= i["high"] and i["n"] == 3
    # an episode replays alone from its seed
    from mabsense import FactoredProblem, load, simulate

    first = out["episodes"][0]
    traj = simulate(
        RTBSS(),
        FactoredProblem.from_monitoring(load(PROBLEM)),
        steps=4,
        horizon=2,
        rng=first["seed"],
    )
    assert [s["belief"] for s in first["steps"]] == [list(b) for b in traj.belief]
    # the same seed pairs the planners: the same initial truth and sensor errors
    seeds = {
        e["planner"]: [x["seed"] for x in out["episodes"] if x["planner"] == e["planner"]]
        for e in out["episodes"]
    }
    assert len({tuple(v) for v in seeds.values()}) == 1


def jobs() -> list[ep.EpisodeJob]:
    planners = ((Greedy(), 1), (Random(), 1), (RTBSS(), 2), (POMCP(simulations=20), 2))
    source = ep.SpecSource(CASES["2x2-case2"])
    return [ep.EpisodeJob("test", e, ep.episode_seed(1, e), source, 5, planners) for e in range(4)]


def run(tmp_path: Path, name: str, **options: object) -> list[dict]:
    store = ResultStore(tmp_path / name / "simulate.sqlite")
    ep.run_jobs(jobs(), store, progress=False, **options)
    records = ep.select(store, jobs())
    store.close()
    return records


def test_same_records_with_workers_and_on_a_dask_cluster(
    tmp_path: Path, dask_cluster: Callable
) -> None:
    one = timeless(run(tmp_path, "one"))
    assert len(one) == 16
    assert one == timeless(run(tmp_path, "two", workers=2))
    with dask_cluster() as cluster:
        assert one == timeless(run(tmp_path, "dask", scheduler=cluster.scheduler_address))


def test_resumes_and_bad_options_lose_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    results = tmp_path / "r"
    base = ["simulate", PROBLEM, "--compare", "greedy,random", "-T", "1", "--steps", "3"]
    base += ["--quiet", "--results", str(results)]
    assert main([*base, "--episodes", "2"]) == 0
    first = stored(results)
    assert len(first) == 4
    capsys.readouterr()
    assert main([*base, "--episodes", "3"]) == 0
    assert "2 of 3 episodes already stored" in capsys.readouterr().err
    grown = stored(results)
    assert len(grown) == 6 and set(first) <= set(grown)  # nothing recomputed, nothing lost
    common = ["simulate", PROBLEM, "-T", "1", "--steps", "3", "--quiet", "--results", str(results)]
    pair = ["--compare", "greedy,random"]
    folder = tmp_path / "folder.gif"
    folder.mkdir()
    bad = {  # extra options -> the message expected on stderr
        ("--steps", "0", *pair): "--steps: must be at least 1",
        ("--planner", "nonsense"): "unknown planner 'nonsense'",
        ("--compare", "greedy,nonsense"): "unknown planner 'nonsense'",
        ("--compare", "greedy,greedy"): "named twice",
        ("--planner", "greedy", *pair): "exactly one of --planner and --compare",
        ("--gif", str(tmp_path / "no" / "such" / "folder.gif"), *pair): "--gif: cannot write",
        ("--gif", str(folder), *pair): "--gif: cannot write",
        ("--gif", str(tmp_path / "episode.png"), *pair): "episode.png must end in .gif",
        ("--report", str(tmp_path / "no" / "report.md"), *pair): "--report: cannot write",
        ("--bound", "pk", *pair): "--bound applies to rtbss",
        ("--sims", "5", *pair): "--sims and --rollout apply to pomcp",
        ("--seed", "-1", *pair): "--seed: must be >= 0",
        ("--horizon", "0", *pair): "--horizon/-T: must be at least 1",
        ("--episodes", "0", *pair): "--episodes: must be at least 1",
    }
    for extra, message in bad.items():
        try:
            code = main([*common, *extra])
        except SystemExit as exit_:  # argparse's own errors
            code = exit_.code
        err = capsys.readouterr().err
        assert code == 2, extra
        assert "Traceback" not in err
        assert message in err.strip().splitlines()[-1], (extra, err)  # one line says it
        assert stored(results) == grown
    missing = ["simulate", str(tmp_path / "missing.json"), "--planner", "greedy", "-T", "1"]
    assert main([*missing, "--results", str(results)]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert stored(results) == grown


def test_gif_and_report(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    problem = grid_file(tmp_path)
    gif, report = tmp_path / "episode.gif", tmp_path / "out" / "compare.md"
    report.parent.mkdir()
    argv = ["simulate", problem, "--compare", "greedy,rtbss", "-T", "2", "--steps", "4"]
    argv += ["--episodes", "3", "--gif", str(gif), "--report", str(report), "--quiet"]
    argv += ["--results", str(tmp_path / "r")]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "paired differences against greedy" in out
    with Image.open(gif) as image:
        assert image.n_frames == 5  # the prior and one frame per step
    text = report.read_text()
    assert "Paired differences against greedy" in text and "rtbss-whittle-k T=2" in text
    for name in ("compare_entropy.png", "compare_reward.png"):
        assert (report.parent / "figures" / name).stat().st_size > 0
    graph = tmp_path / "graph.json"
    graph.write_text(
        Path(PROBLEM)
        .read_text()
        .replace('"grid": [2, 1]', '"graph": {"nodes": 2, "edges": [[0, 1]]}')
    )
    argv = ["simulate", str(graph), "--planner", "greedy", "-T", "1", "--gif", str(gif)]
    assert main([*argv, "--results", str(tmp_path / "r")]) == 2
    assert "--gif: the problem is a graph" in capsys.readouterr().err


def test_ctrl_c_keeps_the_stored_episodes(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    results = tmp_path / "r"
    argv = ["simulate", PROBLEM, "--planner", "greedy", "-T", "1", "--steps", "2", "--quiet"]
    argv += ["--episodes", "5", "--results", str(results)]
    real = ep.run_episode

    def interrupted(job: ep.EpisodeJob) -> list[dict]:
        if job.episode == 3:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(ep, "run_episode", interrupted)
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 130
    assert "3 of 5 episodes are stored" in capsys.readouterr().err
    assert len(stored(results)) == 3
    monkeypatch.setattr(ep, "run_episode", real)
    assert main(argv) == 0
    assert "3 of 5 episodes already stored" in capsys.readouterr().err
    assert len(stored(results)) == 5
