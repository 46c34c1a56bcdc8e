"""Certifying stored experiments (fast/experiments/certify/run.py): coverage, resumption,
workers, the verdicts and the certified report."""

from collections.abc import Callable
from pathlib import Path

import pytest

from mabsense.cli import main
from mabsense.fast.experiments.certify.run import (
    FULL_UP_TO,
    CertificateStore,
    certify_results,
    run_certification,
    sample_instances,
    selection,
    tasks_of,
    verdicts,
)
from mabsense.fast.experiments.runs.decisions import run_tasks
from mabsense.fast.experiments.runs.plan import Plan, describe, tasks
from mabsense.fast.experiments.runs.store import ResultStore

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

PLAN = Plan.make(case="2", beliefs=3, horizons=(1, 2, 3, 5), seed=7)


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("runs") / "results"
    store = ResultStore(folder / "results.sqlite")
    store.set_meta({"seed": PLAN.seed, "plan": describe(PLAN), "full": False, "command": "t"})
    run_tasks(tasks(PLAN), store, progress=False)
    store.close()
    return folder


def _certificates(folder: Path) -> dict:
    store = CertificateStore(folder / "certificates.sqlite")
    try:
        return store.certificates()
    finally:
        store.close()


def test_selection_covers_small_horizons_and_a_sample() -> None:
    chosen = selection(PLAN, [], 2)
    for c in PLAN.configs:
        sample = sample_instances(PLAN, c, 2)
        assert len(sample) == 2 and sample == sample_instances(PLAN, c, 2)
        for i in range(PLAN.beliefs):
            for t in PLAN.horizons:
                why = chosen.get((c, i, t))
                if t <= FULL_UP_TO:
                    assert why == "all"
                else:
                    assert (why == "sample") == (i in sample)
    flagged = {"config": "2-slow", "instance": 0, "horizon": 5, "loss": 0.0, "bound_gap": 1e-3}
    picked = selection(PLAN, [flagged], 1)
    assert picked[("2-slow", 0, 5)] in ("sample", "flagged")


def test_certify_results_resumes_and_reports(results: Path, tmp_path: Path) -> None:
    reports = tmp_path / "reports"
    (path,) = certify_results(results, sample=1, reports=reports, progress=False)
    first = _certificates(results)
    keys = set(first)
    assert {(c, i, t) for c, i, t in keys if t <= FULL_UP_TO} == {
        (c, i, t) for c in PLAN.configs for i in range(PLAN.beliefs) for t in PLAN.horizons[:3]
    }
    assert all(cert["complete"] for cert in first.values())
    text = path.read_text()
    for section in ("## Coverage", "## Certified agreement", "## Float verdicts overturned"):
        assert section in text
    certify_results(results, sample=1, reports=reports, progress=False)
    again = _certificates(results)
    assert again == first  # nothing recomputed: the same stored rows, seconds included
    store = CertificateStore(results / "certificates.sqlite")
    assert len(store.meta()["runs"]) == 1
    store.close()


def test_two_workers_give_the_same_certificates(results: Path, tmp_path: Path) -> None:
    other = tmp_path / "copy"
    other.mkdir()
    (other / "results.sqlite").write_bytes((results / "results.sqlite").read_bytes())
    certify_results(other, sample=1, workers=2, reports=tmp_path / "r2", progress=False)
    certify_results(results, sample=1, reports=tmp_path / "r1", progress=False)  # or resume
    one, two = _certificates(results), _certificates(other)
    strip = lambda certs: {k: {**v, "seconds": 0} for k, v in certs.items()}  # noqa: E731
    assert len(one) == len(two) > PLAN.beliefs * len(PLAN.configs)
    assert strip(one) == strip(two)


def _cert(optimal: list[int], verdict: str) -> dict:
    enclosure = {"lo": 1.0, "hi": 1.0 + 1e-14}
    return {
        "complete": True,
        "optimal_actions": optimal,
        "q_values": {"3": enclosure, "4": enclosure},
        "V_star": enclosure,
        "bounds": {"pk": {**enclosure, "verdict": verdict, "how": "test"}},
    }


def test_verdicts_find_overturned_float_verdicts() -> None:
    record = {
        "config": "2-fast",
        "instance": 0,
        "horizon": 3,
        "planner": "rtbss-pk",
        "action": 4,
        "agree": True,
        "loss": 5e-10,
        "bound_gap": 2e-9,
    }
    (row,) = verdicts([record], {("2-fast", 0, 3): _cert([3], "equal")})
    assert row["certified_agree"] is False and row["certified_violation"] is False
    assert row["overturned"] == ["agree", "violation"]
    (row,) = verdicts([record], {("2-fast", 0, 3): _cert([3, 4], "below")})
    assert row["overturned"] == []


def test_reproduce_certify(tmp_path: Path) -> None:
    argv = ["reproduce", "--case", "2", "--beliefs", "1", "--horizons", "1-2"]
    argv += ["--results", str(tmp_path / "res"), "--reports", str(tmp_path / "rep")]
    assert main([*argv, "--quiet", "--certify"]) == 0
    assert (tmp_path / "rep" / "certified.md").exists()
    assert len(_certificates(tmp_path / "res")) == 3 * 2


def _copy(results: Path, folder: Path) -> Path:
    folder.mkdir()
    (folder / "results.sqlite").write_bytes((results / "results.sqlite").read_bytes())
    return folder


def _timeless(certs: dict) -> dict:
    return {k: {**v, "seconds": 0} for k, v in certs.items()}


def test_an_interrupted_certification_resumes(results: Path, tmp_path: Path) -> None:
    folder = _copy(results, tmp_path / "cut")
    store = ResultStore(folder / "results.sqlite")
    records = store.records(PLAN)
    store.close()
    todo = tasks_of(selection(PLAN, records, 1), PLAN.seed)
    certs = CertificateStore(folder / "certificates.sqlite")
    run_certification(todo[:2], certs, progress=False)  # "interrupted" after two instances
    assert len(certs.keys()) == sum(len(t.horizons) for t in todo[:2])
    certs.close()
    certify_results(folder, sample=1, reports=tmp_path / "rep", progress=False)
    certify_results(results, sample=1, reports=tmp_path / "rep0", progress=False)  # or resume
    assert _timeless(_certificates(folder)) == _timeless(_certificates(results))


def test_same_certificates_on_a_dask_cluster(
    results: Path, tmp_path: Path, dask_cluster: Callable
) -> None:
    folder = _copy(results, tmp_path / "dask")
    with dask_cluster() as cluster:
        certify_results(
            folder,
            sample=1,
            scheduler=cluster.scheduler_address,
            reports=tmp_path / "r",
            progress=False,
        )
    certify_results(results, sample=1, reports=tmp_path / "r0", progress=False)  # or resume
    assert _timeless(_certificates(folder)) == _timeless(_certificates(results))
