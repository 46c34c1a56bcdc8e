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

Certificates go to their own store next to the results (``certificates.sqlite``,
:class:`CertificateStore`) as soon as each instance is done, so an interrupted
certification resumes where it stopped.  The store is a result store
(fast/experiments/runs/store.py): validated before use (a damaged or foreign file is
refused with one line, exit code 2), locked by one certification at a time (a second
``certify --results R`` waits ``--wait`` seconds, then is refused, as ``reproduce``
is), and bound to the run it certifies (the run's plan, seed included, and the
sample): a store copied from another run is refused instead of mixing certificates of
two runs (issue 23 items 3 and 8).  The instances are certified by the one task
runner (fast/experiments/runs/runner.py): ``--workers`` and ``--scheduler`` work as in
``reproduce``, and so do Ctrl-C (exit code 130 within seconds, every finished instance
kept; the command says how many decisions are stored and how to resume) and the
progress bar.  A certificate depends on (seed, config, instance, T) only, so every
worker count gives the same certificates (only the ``seconds`` differ).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from mabsense.fast.experiments.runs import runner
from mabsense.fast.experiments.runs.decisions import AGREE_TOL
from mabsense.fast.experiments.runs.plan import RTBSS_BOUNDS, Plan, describe
from mabsense.fast.experiments.runs.store import ResultStore
from mabsense.fast.search.bound_registry import BOUNDS

__all__ = [
    "CERTIFIED_BOUNDS",
    "DEFAULT_SAMPLE",
    "FULL_UP_TO",
    "CertTask",
    "CertificateStore",
    "certify_results",
    "certify_task",
    "run_certification",
    "selection",
    "tasks_of",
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
#: encloses, ``Bound.certified`` of fast/search/bound_registry.py, that the runs use).
CERTIFIED_BOUNDS = tuple(b.name for b in BOUNDS if b.certified and b.name in RTBSS_BOUNDS)
#: The kind of the certificates in their store, and the file's name in a results folder.
KIND = "certificates"
STORE_NAME = "certificates.sqlite"
#: The kernel modules whose cache the certification loads (the compile notice).
KERNELS = ("mabsense.reference.certify.kernels",)
#: Fields every stored certificate has (``Certificate.to_json``), with their JSON types.
CERTIFICATE_FIELDS = {
    "complete": bool,
    "optimal_actions": list,
    "q_values": dict,
    "V_star": dict,
    "bounds": dict,
}


@dataclass(frozen=True)
class CertTask:
    """One instance of one configuration, certified at the given horizons."""

    config: str
    instance: int
    horizons: tuple[int, ...]
    seed: int


def _key(config: str, instance: int, horizon: int) -> str:
    return f"{config}|{instance}|{horizon}"


class CertificateStore:
    """``certificates.sqlite`` next to a run's ``results.sqlite`` (module docstring): one
    certificate (``Certificate.to_json``) per (config, instance, horizon).

    ``CertificateStore(path)`` opens (or creates), validates and locks the store, waiting
    up to ``wait`` seconds for another certification; ``holder`` is the command recorded
    in the lock.  Raises ``StoreError`` (exit code 2) naming ``certificates`` for a
    damaged, foreign or busy store.  :meth:`bind` ties it to the run it certifies.
    """

    def __init__(self, path: str | Path, *, holder: str = "", wait: float = 0.0) -> None:
        self.store = ResultStore(
            path,
            holder=holder,
            wait=wait,
            field="certificates",
            remedy="delete it to certify afresh, or use another --results folder",
        )
        self.path = self.store.path

    def close(self) -> None:
        """Close the store and release its lock."""
        self.store.close()

    def bind(self, plan: Plan, sample: int) -> None:
        """Tie the certificates to the run of ``plan`` and to ``sample``, or refuse
        (``StoreError``) when the store holds certificates of another run or sample."""
        self.store.claim(KIND, {"plan": describe(plan), "sample": sample})

    def add(self, rows: Iterable[tuple[str, int, int, dict]]) -> None:
        """Store (config, instance, horizon, certificate JSON) rows in one transaction."""
        self.store.add_items(KIND, [(_key(c, i, t), d) for c, i, t, d in rows])

    def keys(self) -> set[tuple[str, int, int]]:
        """The stored (config, instance, horizon)."""
        return {self._parse(k) for k in self.store.keys(KIND)}

    def _parse(self, key: str) -> tuple[str, int, int]:
        config, _, rest = key.partition("|")
        instance, _, horizon = rest.partition("|")
        if not (instance.isdigit() and horizon.isdigit()):
            raise self.store._damaged(f"holds a certificate with the key {key[:40]!r}")
        return config, int(instance), int(horizon)

    def certificates(self) -> dict[tuple[str, int, int], dict]:
        """Every stored certificate, by (config, instance, horizon), each checked to have
        the fields of a certificate (a damaged one raises ``StoreError`` naming it)."""
        out = {}
        for key, cert in self.store.items(KIND).items():
            for name, kind in CERTIFICATE_FIELDS.items():
                if not isinstance(cert.get(name), kind):
                    raise self.store._damaged(
                        f"holds the certificate {key[:40]!r} without a valid {name!r}"
                    )
            out[self._parse(key)] = cert
        return out

    def meta(self) -> dict[str, object]:
        """The stored description of the certification (sample, runs...)."""
        return self.store.meta()

    def set_meta(self, values: dict[str, object]) -> None:
        """Store description entries."""
        self.store.set_meta(values)


def sample_instances(plan: Plan, config: str, size: int) -> list[int]:
    """The random sample of instances of ``config`` certified at T > FULL_UP_TO (sorted)."""
    import numpy as np

    from mabsense.reference.paper import CONFIG_ID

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
    from mabsense.reference.certify.certificate import certify
    from mabsense.reference.certify.model import interval_model
    from mabsense.reference.paper import instance_rng, paper_instance

    spec = paper_instance(instance_rng(task.seed, task.config, task.instance), task.config)
    model = interval_model(spec, max(task.horizons))
    rows = []
    for t in task.horizons:
        cert = certify(spec, t, CERTIFIED_BOUNDS, model=model)
        rows.append((task.config, task.instance, t, cert.to_json()))
    return rows


def warm() -> None:
    """Compile (or load from numba's cache) the certification kernels, saying on stderr
    when it compiles (issue 23 item 9)."""
    from mabsense.numba_cache import announce
    from mabsense.reference.certify.certificate import warm_up

    announce(KERNELS)
    warm_up()


def _name(task: CertTask) -> str:
    return f"certifying (config {task.config}, instance {task.instance})"


def run_certification(
    todo: Sequence[CertTask],
    store: CertificateStore,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    restore_signals: bool = True,
) -> float:
    """Certify the tasks through the one runner, storing each instance's certificates as
    it finishes; wall seconds.  Raises ``runner.Interrupted`` (Ctrl-C) and
    ``runner.TaskFailed`` after storing what finished."""
    start = time.perf_counter()
    work = runner.Work(certify_task, warm, _name, unit="instance")
    runner.run(
        todo,
        work,
        store.add,
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        restore_signals=restore_signals,
    )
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


class Interrupted(runner.Interrupted):
    """Ctrl-C stopped a certification: ``stored`` of the ``total`` decisions chosen are
    certified in the store at ``path`` (a rerun certifies the rest)."""

    def __init__(self, stored: int, total: int, path: Path) -> None:
        super().__init__(stored, total)
        self.path = path


def certify_results(
    results: str | Path,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    sample: int = DEFAULT_SAMPLE,
    reports: str | Path | None = None,
    progress: bool = True,
    command: str = "mabsense certify",
    wait: float = 0.0,
    restore_signals: bool = True,
) -> list[Path]:
    """Certify a results folder (resumably) and write its certified report; the paths
    written.  Before any work: the run is read, the report's folder checked (``--reports``)
    and the certificates store opened, validated, locked and bound to the run; raises
    :class:`Interrupted` after Ctrl-C (every finished instance stored)."""
    from mabsense.core import git_revision
    from mabsense.fast.experiments.certify.report import write_certified_report
    from mabsense.fast.experiments.runs.store import reports_folder, stored_run
    from mabsense.options import writable_folder

    plan, records, meta = stored_run(results)
    folder = writable_folder(
        reports_folder(None if reports is None else str(reports), bool(meta.get("full")), results),
        "--reports",
    )
    chosen = selection(plan, records, sample)
    certs = CertificateStore(Path(results) / STORE_NAME, holder=command, wait=wait)
    try:
        certs.bind(plan, sample)
        todo = tasks_of(set(chosen) - certs.keys(), plan.seed)
        print(
            f"{len(chosen) - sum(len(t.horizons) for t in todo)} of {len(chosen)} decisions "
            f"already certified in {certs.path}",
            file=sys.stderr,
        )
        try:
            wall = run_certification(
                todo,
                certs,
                workers=workers,
                scheduler=scheduler,
                progress=progress,
                restore_signals=restore_signals,
            )
        except runner.Interrupted:
            raise Interrupted(len(set(chosen) & certs.keys()), len(chosen), certs.path) from None
        runs = list(certs.meta().get("runs", []))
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
    return [
        write_certified_report(
            records, certificates, chosen, {**meta, "certification": cmeta}, plan, folder
        )
    ]
