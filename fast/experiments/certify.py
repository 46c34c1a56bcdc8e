"""Certifying the stored decisions of ``mabsense reproduce`` (issue 11 item 4).

Every stored decision (config, instance, T) is re-solved by the certification of
reference/certify (``certify``: enclosures of V*(b0), every root Q*(b0, a) and the four
RTBSS root bounds, the certified optimal set, each bound's verdict), and its records'
float verdicts are checked against it (:func:`verdicts`):

* ``agree`` (Q*(b, a) >= V*(b) - 1e-9 in float) against "a is in the certified optimal
  set";
* a bound violation (``bound_gap`` = V* - U(b) > 1e-9 in float) against the bound's
  certified verdict (``below`` V* is a certified violation).

Which decisions.  Every decision at T <= :data:`FULL_UP_TO` (= 4), and at larger T a
random sample of :data:`DEFAULT_SAMPLE` instances per configuration (the same instances
at every such T, drawn from ``np.random.default_rng([seed, SAMPLE_STREAM, CONFIG_ID[c]])``),
plus every *flagged* decision there: a float bound violation, a bound within
:data:`NEAR` of V*, or an action within :data:`NEAR` of optimal without being optimal
in float.  The report separates the random sample (unbiased figures) from the
flagged decisions (targeted checks).

Certificates go to their own SQLite file next to the results
(``certificates.sqlite``, :class:`CertificateStore`) as soon as each instance is done,
so an interrupted certification resumes where it stopped.  ``--workers`` and
``--scheduler`` work as in ``reproduce``; a certificate depends on (seed, config,
instance, T) only, so every worker count gives the same certificates (only the
``seconds`` differ).
"""

from __future__ import annotations

import json
import sqlite3
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mabsense.fast.experiments.plan import CONFIG_ID, Plan, instance_rng
from mabsense.fast.experiments.runner import AGREE_TOL
from mabsense.fast.search.bound_registry import BOUNDS

__all__ = [
    "CERTIFIED_BOUNDS",
    "DEFAULT_SAMPLE",
    "FULL_UP_TO",
    "CertTask",
    "CertificateStore",
    "bench_certify",
    "certify_results",
    "certify_task",
    "cmd_certify_results",
    "selection",
    "verdicts",
]

#: Every decision up to this horizon is certified.
FULL_UP_TO = 4
#: Random instances per configuration certified at each larger horizon.
DEFAULT_SAMPLE = 100
#: The sample's stream id in the generator key [seed, SAMPLE_STREAM, CONFIG_ID[c]].
SAMPLE_STREAM = 11
#: A float verdict this close to its threshold is flagged for certification.
NEAR = 1e-6
#: The RTBSS root bounds certified with every decision (the bounds reference/certify
#: encloses: ``Bound.certified`` of fast/search/bound_registry.py).
CERTIFIED_BOUNDS = tuple(b.name for b in BOUNDS if b.certified)


@dataclass(frozen=True)
class CertTask:
    """One instance of one configuration, certified at the given horizons."""

    config: str
    instance: int
    horizons: tuple[int, ...]
    seed: int


class CertificateStore:
    """``certificates.sqlite`` next to a run's ``results.sqlite``: one row per
    (config, instance, horizon), the certificate as JSON (``Certificate.to_json``)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path)
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS certificates (config TEXT, instance INTEGER, "
            "horizon INTEGER, data TEXT, PRIMARY KEY (config, instance, horizon))"
        )
        self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        self.db.commit()

    def close(self) -> None:
        """Close the database."""
        self.db.close()

    def add(self, rows: Iterable[tuple[str, int, int, dict]]) -> None:
        """Store (config, instance, horizon, certificate JSON) rows in one transaction."""
        self.db.executemany(
            "INSERT OR REPLACE INTO certificates VALUES (?, ?, ?, ?)",
            [(c, i, t, json.dumps(d, sort_keys=True)) for c, i, t, d in rows],
        )
        self.db.commit()

    def keys(self) -> set[tuple[str, int, int]]:
        """The stored (config, instance, horizon)."""
        return set(self.db.execute("SELECT config, instance, horizon FROM certificates"))

    def certificates(self) -> dict[tuple[str, int, int], dict]:
        """Every stored certificate, by (config, instance, horizon)."""
        rows = self.db.execute("SELECT config, instance, horizon, data FROM certificates")
        return {(c, i, t): json.loads(d) for c, i, t, d in rows}

    def meta(self) -> dict[str, object]:
        """The stored description of the certification (sample, command...)."""
        return {k: json.loads(v) for k, v in self.db.execute("SELECT key, value FROM meta")}

    def set_meta(self, values: dict[str, object]) -> None:
        """Store description entries."""
        self.db.executemany(
            "INSERT OR REPLACE INTO meta VALUES (?, ?)",
            [(k, json.dumps(v)) for k, v in values.items()],
        )
        self.db.commit()


def sample_instances(plan: Plan, config: str, size: int) -> list[int]:
    """The random sample of instances of ``config`` certified at T > FULL_UP_TO (sorted)."""
    rng = np.random.default_rng([plan.seed, SAMPLE_STREAM, CONFIG_ID[config]])
    size = min(size, plan.beliefs)
    return sorted(int(i) for i in rng.choice(plan.beliefs, size=size, replace=False))


def flagged(record: dict) -> bool:
    """Whether a record's float verdict is a violation or near a threshold (NEAR)."""
    gap = record.get("bound_gap")
    if gap is not None and (gap > AGREE_TOL or abs(gap) <= NEAR):
        return True
    return 0.0 < record["loss"] <= NEAR


def selection(plan: Plan, records: Sequence[dict], sample: int) -> dict[tuple[str, int, int], str]:
    """{(config, instance, T): why} of the decisions to certify (module docstring).

    ``why`` is ``all`` (T <= FULL_UP_TO), ``sample`` (the random sample) or ``flagged``.
    """
    chosen: dict[tuple[str, int, int], str] = {}
    samples = {c: set(sample_instances(plan, c, sample)) for c in plan.configs}
    for c in plan.configs:
        for t in plan.horizons:
            for i in range(plan.beliefs):
                if t <= FULL_UP_TO:
                    chosen[(c, i, t)] = "all"
                elif i in samples[c]:
                    chosen[(c, i, t)] = "sample"
    for r in records:
        key = (r["config"], r["instance"], r["horizon"])
        if key not in chosen and r["horizon"] in plan.horizons and flagged(r):
            chosen[key] = "flagged"
    return chosen


def tasks_of(keys: Iterable[tuple[str, int, int]], seed: int) -> list[CertTask]:
    """The decisions grouped by instance (one interval model serves all its horizons)."""
    by: dict[tuple[str, int], list[int]] = {}
    for c, i, t in keys:
        by.setdefault((c, i), []).append(t)
    return [CertTask(c, i, tuple(sorted(ts)), seed) for (c, i), ts in sorted(by.items())]


def certify_task(task: CertTask) -> list[tuple[str, int, int, dict]]:
    """Certify one instance at its horizons; rows for :meth:`CertificateStore.add`."""
    from mabsense.fast.experiments.instances import paper_instance
    from mabsense.reference.certify.certificate import certify
    from mabsense.reference.certify.model import interval_model

    spec = paper_instance(instance_rng(task.seed, task.config, task.instance), task.config)
    model = interval_model(spec, max(task.horizons))
    rows = []
    for t in task.horizons:
        cert = certify(spec, t, CERTIFIED_BOUNDS, model=model)
        rows.append((task.config, task.instance, t, cert.to_json()))
    return rows


def _warm_up() -> None:
    from mabsense.reference.certify.certificate import warm_up

    warm_up()


def _execute(todo: Sequence[CertTask], workers: int, scheduler: str | None) -> Iterator[list]:
    if not todo:
        return
    _warm_up()  # fills numba's on-disk cache once, before any worker loads it
    if scheduler is not None:
        try:
            from distributed import Client
            from distributed import as_completed as dask_completed
        except ImportError:
            raise ValueError(
                "scheduler: dask[distributed] is not installed (pip install 'mabsense[dask]')"
            ) from None
        with Client(scheduler) as client:
            client.run(_warm_up)
            futures = client.map(certify_task, list(todo), pure=False)
            for future in dask_completed(futures):
                yield future.result()
    elif workers > 1:
        with ProcessPoolExecutor(max_workers=workers, initializer=_warm_up) as pool:
            futures = [pool.submit(certify_task, t) for t in todo]
            for future in as_completed(futures):
                yield future.result()
    else:
        for t in todo:
            yield certify_task(t)


def run_certification(
    todo: Sequence[CertTask],
    store: CertificateStore,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
) -> float:
    """Certify the tasks, storing each instance's certificates as it finishes; wall seconds."""
    start = time.perf_counter()
    bar = tqdm(total=len(todo), desc="certify", unit="instance", disable=not progress)
    try:
        for rows in _execute(todo, workers, scheduler):
            store.add(rows)
            bar.update()
    finally:
        bar.close()
    return time.perf_counter() - start


# -- verdicts ----------------------------------------------------------------------------


def _bound_of(planner: str) -> str | None:
    name = planner.removeprefix("rtbss-")
    return name if planner.startswith("rtbss-") and name in CERTIFIED_BOUNDS else None


def verdicts(records: Sequence[dict], certificates: dict[tuple[str, int, int], dict]) -> list[dict]:
    """One row per certified record: the float verdicts beside the certified ones.

    Keys: the record's config, instance, horizon, planner, action; ``float_agree`` and
    ``certified_agree`` (True, False, or None when the certificate is not complete);
    for RTBSS records ``float_violation`` (bound_gap > 1e-9), ``bound_verdict`` (the
    certificate's) and ``certified_violation`` (verdict ``below``; None if undecided);
    ``overturned``: the names of the float verdicts that certification contradicts.
    """
    out = []
    for r in records:
        cert = certificates.get((r["config"], r["instance"], r["horizon"]))
        if cert is None:
            continue
        complete = cert["complete"]
        agree = (r["action"] in cert["optimal_actions"]) if complete else None
        row = {
            "config": r["config"],
            "instance": r["instance"],
            "horizon": r["horizon"],
            "planner": r["planner"],
            "action": r["action"],
            "float_agree": bool(r["agree"]),
            "certified_agree": agree,
            "loss": r["loss"],
            "overturned": [],
        }
        if agree is not None and agree != row["float_agree"]:
            row["overturned"].append("agree")
        bound = _bound_of(r["planner"])
        if bound is not None and "bound_gap" in r:
            verdict = cert["bounds"][bound]["verdict"]
            certified = None if verdict == "undecided" else verdict == "below"
            row["bound_gap"] = r["bound_gap"]
            row["float_violation"] = r["bound_gap"] > AGREE_TOL
            row["bound_verdict"] = verdict
            row["certified_violation"] = certified
            if certified is not None and certified != row["float_violation"]:
                row["overturned"].append("violation")
        out.append(row)
    return out


# -- the command ---------------------------------------------------------------------------


def certify_results(
    results: str | Path,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    sample: int = DEFAULT_SAMPLE,
    reports: str | Path | None = None,
    progress: bool = True,
    command: str = "mabsense certify",
) -> list[Path]:
    """Certify a results folder (resumably) and write its certified report; the paths written."""
    from mabsense.fast.experiments.certified_report import write_certified_report
    from mabsense.fast.experiments.cli import reports_folder
    from mabsense.fast.experiments.store import stored_run
    from mabsense.options import UsageError
    from mabsense.reference.theory.report import git_revision

    plan, records, meta = stored_run(results)
    chosen = selection(plan, records, sample)
    certs = CertificateStore(Path(results) / "certificates.sqlite")
    try:
        stored_meta = certs.meta()
        if stored_meta.get("sample") not in (None, sample):
            raise UsageError(
                f"results: {certs.path} holds a certification with --sample "
                f"{stored_meta['sample']}, not {sample}; use that value or delete the file"
            )
        todo = tasks_of(set(chosen) - certs.keys(), plan.seed)
        print(
            f"{len(chosen) - sum(len(t.horizons) for t in todo)} of {len(chosen)} decisions "
            f"already certified in {certs.path}",
            file=sys.stderr,
        )
        wall = run_certification(
            todo, certs, workers=workers, scheduler=scheduler, progress=progress
        )
        runs = list(stored_meta.get("runs", []))
        if todo:
            runs.append(
                {
                    "decisions": sum(len(t.horizons) for t in todo),
                    "wall_seconds": wall,
                    "workers": workers if scheduler is None else "dask",
                    "revision": git_revision(),
                    "command": command,
                }
            )
        certs.set_meta({"sample": sample, "runs": runs})
        certificates = {k: v for k, v in certs.certificates().items() if k in chosen}
        cmeta = certs.meta()
    finally:
        certs.close()
    folder = reports_folder(
        None if reports is None else str(reports), bool(meta.get("full")), results
    )
    return [
        write_certified_report(
            records, certificates, chosen, {**meta, "certification": cmeta}, plan, folder
        )
    ]


def cmd_certify_results(args: object) -> int:
    """``mabsense certify --results DIR``."""
    from mabsense.fast.experiments.cli import portable_command

    command = portable_command("mabsense certify", getattr(args, "argv", []))
    for path in certify_results(
        args.results,
        workers=args.workers or 1,
        scheduler=args.scheduler,
        sample=args.sample or DEFAULT_SAMPLE,
        reports=args.reports,
        progress=not args.quiet,
        command=command,
    ):
        print(f"wrote {path}")
    return 0


# -- the benchmark (``mabsense bench --fast certify``) ---------------------------------------


def bench_certify(seed: int = 0, beliefs: int = 20) -> list[dict]:
    """Seconds per certified decision on the 6 x 6 grid at T = 4 and T = 6.

    For Case 1 and Case 2 (medium), ``beliefs`` random beliefs (x0 uniform, P(Y_i = 1)
    ~ U[0, 1], as ``benchmark.random_beliefs``) of one paper instance; at each belief the
    float exhaustive search, the certification of V* and the Q* and the certification
    with the four root bounds run in turn (interleaved).  Targets (issue 11): a decision
    at T = 4 in at most 2 s, at T = 6 in at most 60 s.  The numba warm-up is reported
    apart.
    """
    import dataclasses
    import statistics

    from mabsense.fast.experiments.instances import paper_instance
    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.planners import Exhaustive, plan
    from mabsense.reference.certify.certificate import certify, warm_up
    from mabsense.reference.exact import as_fraction

    rows: list[dict] = [{"measure": "certify warm-up (compile or cache load)", "s": warm_up()}]
    targets = {4: 2.0, 6: 60.0}
    for case in ("1", "2-medium"):
        spec = paper_instance(np.random.default_rng(seed), case)
        rng = np.random.default_rng(seed + 1)
        points = []
        for _ in range(beliefs):
            x0 = int(rng.integers(spec.cells))
            prior = tuple(as_fraction(float(p)) for p in rng.uniform(0.0, 1.0, spec.cells))
            points.append(dataclasses.replace(spec, x0=x0, prior=prior))
        for horizon, target in targets.items():
            times: dict[str, list[float]] = {"float": [], "certify": [], "certify+bounds": []}
            widths = []
            for point in points:
                problem = FactoredProblem.from_monitoring(point)
                belief = Belief(point.x0, np.array([float(p) for p in point.prior]))
                times["float"].append(plan(Exhaustive(), problem, belief, horizon).seconds)
                start = time.perf_counter()
                cert = certify(point, horizon)
                times["certify"].append(time.perf_counter() - start)
                start = time.perf_counter()
                certify(point, horizon, CERTIFIED_BOUNDS)
                times["certify+bounds"].append(time.perf_counter() - start)
                widths.append(cert.width)
            for name, ts in times.items():
                row = {
                    "measure": f"Case {case} T={horizon}: {name}",
                    "median s": statistics.median(ts),
                    "max s": max(ts),
                    "x float (medians)": statistics.median(ts) / statistics.median(times["float"]),
                }
                if name != "float":
                    met = max(ts) <= target
                    row["target"] = f"{target:g} s " + ("met" if met else "MISSED")
                    row["widest enclosure"] = max(widths)
                rows.append(row)
    return rows
