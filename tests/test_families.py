"""Family files (issue 19): the format and its checks, stable identities, the paper's
families with their legacy streams, runs of families in one store, export, reports."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mabsense.fast.experiments.families.file import (
    PAPER_FAMILIES,
    FamilyError,
    load,
    shipped,
)
from mabsense.fast.experiments.runs.plan import Plan, planner_names, tasks
from mabsense.reference.domains import Monitoring
from mabsense.reference.paper import CASES, CONFIGS, instance_rng, paper_instance, paper_spec

#: Minutes rather than seconds: outside the quick suite (pytest -m "not slow"); CI runs it.
pytestmark = pytest.mark.slow

#: A small family: a 3 x 2 grid of Case 2 cells, horizons 1-3, exhaustive to T = 2.
SMALL = """
name = "small"
seed = 5
gamma = "9/10"
horizons = [1, 2, 3]
beliefs = 3
bounds = ["whittle-k", "pk"]
planners = ["anytime", {planner = "pomcp", simulations = 20}]

[graph]
width = 3
height = 2

[cells]
prior = [0, 1]
p01 = [0.4, 0.6]
p11 = 0.5
unsensed = "same"

[sensor]
q_minus = 0.05
q_plus = [0.0, 0.1]

[reference]
up_to = 2
"""


def small(tmp_path: Path, text: str = SMALL, name: str = "small.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _old_paper_instance(rng: np.random.Generator, case: str) -> Monitoring:
    """paper_instance as it was before families (commit f0856bb), for the draw test."""
    from mabsense.reference.domains import grid_graph

    (lo01, hi01), (lo11, hi11), unsensed = CASES[case]
    m = 36
    x0 = int(rng.integers(m))
    prior = rng.uniform(0.0, 1.0, m)
    p01 = rng.uniform(lo01, hi01, m)
    p11 = rng.uniform(lo11, hi11, m)
    return Monitoring.from_graph(
        grid_graph(6, 6),
        x0=x0,
        prior=[float(v) for v in prior],
        sensed=[(float(a), float(b)) for a, b in zip(p01, p11, strict=True)],
        unsensed=unsensed,
        q_minus=0.05,
        q_plus=0.05,
        gamma=0.95,
        grid=(6, 6),
    )


@pytest.mark.parametrize("config", CONFIGS)
def test_paper_instance_draws_as_before(config: str) -> None:
    """The generic generator draws the paper's instances exactly as before, so the
    paper's records (and the committed reports) are unchanged."""
    for i in range(3):
        new = paper_instance(instance_rng(2015, config, i), config)
        assert new == _old_paper_instance(instance_rng(2015, config, i), config)


@pytest.mark.parametrize("config", CONFIGS)
def test_shipped_paper_families_are_the_paper_configurations(config: str) -> None:
    """The shipped paper files draw the paper's instances from the legacy stream, and
    their planners are the ``--full`` plan's."""
    family = load(PAPER_FAMILIES[config])
    assert family.key == config and family.instances == paper_spec(config)
    assert family.rng_key == (2015, CONFIGS.index(config) + 1)
    full = Plan.make(full=True)
    assert list(family.all_planners) == planner_names(config, full)
    assert family.horizons == full.horizons and family.beliefs == full.beliefs
    plan = Plan.of_family(family)
    first = tasks(plan)[1]
    paper_first = tasks(Plan.make(full=True, case="all"))[CONFIGS.index(config) * 1000 + 1]
    assert first.rng_key == paper_first.rng_key and first.config == paper_first.config
    assert first.records_wanted() == paper_first.records_wanted()


def test_every_shipped_family_reads() -> None:
    assert {f"paper-{c}" for c in CONFIGS} <= set(shipped())
    for name in shipped():
        assert load(name).name == name


def test_identity_is_the_normalised_content(tmp_path: Path) -> None:
    """Spelling does not change a family (defaults, number forms, key order); any field
    does, and the instance stream follows the identity."""
    a = load(small(tmp_path))
    spelled = SMALL.replace('gamma = "9/10"', "gamma = 0.9").replace(
        'planners = ["anytime"', 'planners = ["anytime-whittle-k"'
    )
    spelled = spelled.replace("seed = 5", 'seed = 5\nstart = "uniform"')
    b = load(small(tmp_path, spelled, "b.toml"))
    assert a.content == b.content and a.key == b.key and a.rng_key == b.rng_key
    assert a.key.startswith("small@") and len(a.rng_key) == 8
    for old, new in (
        ("seed = 5", "seed = 6"),
        ("beliefs = 3", "beliefs = 4"),
        ("up_to = 2", "up_to = 1"),
        ("p11 = 0.5", "p11 = 0.6"),
    ):
        c = load(small(tmp_path, SMALL.replace(old, new), "c.toml"))
        assert c.key != a.key and c.rng_key != a.rng_key, old
    assert a.instance(0) != a.instance(1)
    assert a.instance(2) == load(small(tmp_path, spelled, "b.toml")).instance(2)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ('name = "small"', 'name = "small"\ncolour = 3', "family.colour: unknown field"),
        ('name = "small"', "", "family.name: missing"),
        ("p01 = [0.4, 0.6]", "p01 = [0.6, 0.4]", "family.cells.p01: the range"),
        ("p01 = [0.4, 0.6]", "p01 = 1.5", "family.cells.p01: 3/2 is not a probability"),
        ("p01 = [0.4, 0.6]", "p01 = [0.1, 0.2, 0.3]", "family.cells.p01: expected a number"),
        ("p11 = 0.5", "p11 = true", "family.cells.p11: expected a number"),
        ("p11 = 0.5", "", "family.cells.p11: missing"),
        ("p11 = 0.5", "p11 = 0.5\nq = 3", "family.cells.q: unknown field"),
        ('unsensed = "same"', 'unsensed = "often"', "family.cells.unsensed"),
        ("q_minus = 0.05", "q_minus = 0.05\nnoise = 1", "family.sensor.noise: unknown field"),
        ('gamma = "9/10"', "gamma = 1", "family.gamma: expected 0 < gamma < 1"),
        ("horizons = [1, 2, 3]", "horizons = [0]", "family.horizons: expected an integer"),
        ("horizons = [1, 2, 3]", "horizons = []", "family.horizons: expected a non-empty"),
        ("beliefs = 3", "beliefs = 0", "family.beliefs"),
        ("width = 3", "width = 3\ncells = 4", "family.graph: give width and height"),
        ("height = 2", "", "family.graph.height: missing"),
        ('bounds = ["whittle-k", "pk"]', 'bounds = ["tight"]', "family.bounds[0]: unknown"),
        ('planners = ["anytime"', 'planners = ["anytime", "nope"', "family.planners[1]"),
        ("simulations = 20", "simulations = 20, depth = 3", "family.planners[1].depth"),
        ("simulations = 20", 'simulations = "many"', "family.planners[1].simulations"),
        ('planners = ["anytime"', 'planners = ["exhaustive"', "family.planners: exhaustive"),
        ('planners = ["anytime"', 'planners = ["rtbss-pk"', "family.planners: rtbss-pk"),
        ("up_to = 2", 'planner = "rtbss"', "family.reference.planner"),
        ("seed = 5", "seed = 5\nstream = 1", "family.stream: 1 is the paper's"),
        ("seed = 5", "seed = 5\nstart = 6", "family.start: expected an integer in 0..5"),
        ("seed = 5", "seed = 5\nstart = [0.5, 0.5]", "family.start: a distribution"),
    ],
)
def test_every_bad_field_is_named(tmp_path: Path, old: str, new: str, field: str) -> None:
    assert old in SMALL
    with pytest.raises(FamilyError, match=field.replace("[", r"\[").replace("]", r"\]")) as error:
        load(small(tmp_path, SMALL.replace(old, new, 1)))
    assert "\n" not in str(error.value) and "small.toml" in str(error.value)


def test_not_toml_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(FamilyError, match="is not TOML"):
        load(small(tmp_path, "name = ["))
    with pytest.raises(FamilyError, match="no shipped family"):
        load("no-such-family")
    with pytest.raises(FamilyError, match="cannot read"):
        load(tmp_path / "missing.toml")


# -- runs of families ------------------------------------------------------------------------

#: A family a test runs: 3 x 2 grid, Case 2 cells, T = 1..3, exhaustive to T = 2.
RUN = """
name = "run"
seed = 11
gamma = 0.9
horizons = [1, 2, 3]
beliefs = 3
bounds = ["whittle-k", "pk"]
planners = ["pomcp-20"]

[graph]
width = 3
height = 2

[cells]
prior = [0, 1]
p01 = [0.2, 0.4]
p11 = [0.6, 0.8]
unsensed = "same"

[sensor]
q_minus = 0.05
q_plus = 0.05

[reference]
up_to = 2
"""


def timeless(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "seconds"} for r in records]


def stored(results: Path, family_file: Path | str) -> list[dict]:
    from mabsense.fast.experiments.runs.store import ResultStore

    plan = Plan.of_family(load(family_file))
    with ResultStore(results / "results.sqlite", readonly=True) as store:
        return store.records(plan)


def reproduce(*words: str) -> int:
    from mabsense.cli import main

    return main(["reproduce", "--quiet", *words])


def test_a_family_runs_resumes_and_reports(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """Every (instance, T, planner) of the family is stored once, scored up to the
    reference's horizon; a rerun computes nothing; the report names its command and is
    rewritten identically from the store alone."""
    from mabsense.cli import main

    family = small(tmp_path, RUN, "run.toml")
    results = tmp_path / "r"
    assert reproduce("--family", str(family), "--results", str(results)) == 0
    records = stored(results, family)
    f = load(family)
    assert len(records) == 3 * len(f.pairs()) == 3 * (2 * 4 + 3)
    assert {r["config"] for r in records} == {f.key}
    for r in records:
        assert (r["agree"] is None) == (r["horizon"] == 3)
        if r["planner"] == "exhaustive":
            assert r["loss"] == 0 and r["agree"]
        if r["horizon"] <= 2 and r["planner"] == "rtbss-whittle-k":
            assert r["agree"] and r["bound_gap"] <= 1e-9  # a valid bound: RTBSS is exact
    report = results / "reports" / "families" / "run.md"
    text = report.read_text()
    assert "Generated by `mabsense reproduce --quiet --family" in text and f.key in text
    assert "## Agreement with the optimal action" in text and "## Bound violations" in text
    capsys.readouterr()
    assert reproduce("--family", str(family), "--results", str(results)) == 0
    assert "3 of 3 tasks already stored" in capsys.readouterr().err
    assert timeless(stored(results, family)) == timeless(records)
    report.unlink()
    assert main(["report", "--results", str(results), "--family", str(family)]) == 0
    assert report.read_text() == text


def test_families_share_a_store_and_workers_change_nothing(tmp_path: Path) -> None:
    """Two families in one store (and one run with two workers) hold the same records as
    each alone; a changed family reuses none of another's records."""
    one = small(tmp_path, RUN, "one.toml")
    two = small(
        tmp_path,
        RUN.replace('name = "run"', 'name = "two"').replace("seed = 11", "seed = 12"),
        "two.toml",
    )
    apart = tmp_path / "apart"
    assert reproduce("--family", str(one), "--results", str(apart / "a")) == 0
    assert reproduce("--family", str(two), "--results", str(apart / "b")) == 0
    shared = tmp_path / "shared"
    assert (
        reproduce(
            "--family", str(one), "--family", str(two), "--results", str(shared), "--workers", "2"
        )
        == 0
    )
    assert timeless(stored(shared, one)) == timeless(stored(apart / "a", one))
    assert timeless(stored(shared, two)) == timeless(stored(apart / "b", two))
    assert stored(shared, one) != [] and load(one).instance(0) != load(two).instance(0)
    changed = small(tmp_path, RUN.replace("beliefs = 3", "beliefs = 2"), "changed.toml")
    assert reproduce("--family", str(changed), "--results", str(shared)) == 0
    assert len(stored(shared, changed)) == 2 * len(load(changed).pairs())
    assert {r["config"] for r in stored(shared, changed)} == {load(changed).key}


def test_a_paper_family_keeps_the_paper_records(tmp_path: Path) -> None:
    """A paper family file (reduced to 2 instances, T = 1, 2) stores exactly the records
    of the paper's run of that configuration."""
    from mabsense.fast.experiments.runs.decisions import run_tasks
    from mabsense.fast.experiments.runs.store import ResultStore

    text = shipped()["paper-2-fast"].replace("horizons = [1, 2, 3, 4, 5, 6]", "horizons = [1, 2]")
    family = small(tmp_path, text.replace("beliefs = 1000", "beliefs = 2"), "p.toml")
    assert reproduce("--family", str(family), "--results", str(tmp_path / "f")) == 0
    plan = Plan.make(case="2", beliefs=2, horizons=(1, 2), seed=2015)
    with ResultStore(tmp_path / "paper" / "results.sqlite") as store:
        run_tasks([t for t in tasks(plan) if t.config == "2-fast"], store, progress=False)
        paper = [r for r in store.records(plan) if r["config"] == "2-fast"]
    assert timeless(stored(tmp_path / "f", family)) == timeless(paper)
    assert (tmp_path / "f" / "reports" / "case2.md").exists()


@pytest.mark.parametrize(
    ("words", "message"),
    [
        (["--horizons", "1-3"], "--horizons: the family file sets it"),
        (["--seed=3"], "--seed: the family file sets it"),
        (["--full"], "--full: the family file sets it"),
    ],
)
def test_options_a_family_sets_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture, words: list[str], message: str
) -> None:
    family = small(tmp_path, RUN, "run.toml")
    results = tmp_path / "r"
    assert reproduce("--family", str(family), "--results", str(results), *words) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and not results.exists()


def test_a_bad_family_is_refused_before_work(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    family = small(tmp_path, RUN.replace("p11 = [0.6, 0.8]", "p11 = [0.6, 1.8]"), "bad.toml")
    results = tmp_path / "r"
    assert reproduce("--family", str(family), "--results", str(results)) == 2
    err = capsys.readouterr().err
    assert "family.cells.p11: 9/5 is not a probability" in err and err.count("\n") == 1
    assert not results.exists()
    too_deep = small(
        tmp_path,
        RUN.replace("up_to = 2", "up_to = 12").replace("horizons = [1, 2, 3]", "horizons = [12]"),
        "deep.toml",
    )
    assert (
        reproduce("--family", str(too_deep), "--results", str(results), "--max-nodes", "1000") == 2
    )
    assert "family.reference.up_to: exhaustive" in capsys.readouterr().err
    assert not results.exists()


def test_export_replays_a_record(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """An exported instance is the one the records were computed on: ``plan`` and
    ``exact`` on the file agree with the stored record's value."""
    from mabsense.cli import main

    family = small(tmp_path, RUN, "run.toml")
    results = tmp_path / "r"
    assert reproduce("--family", str(family), "--results", str(results)) == 0
    record = next(
        r
        for r in stored(results, family)
        if (r["instance"], r["horizon"], r["planner"]) == (2, 2, "exhaustive")
    )
    out = tmp_path / "i2.json"
    capsys.readouterr()
    assert main(["export", "--family", str(family), "--instance", "2", "--out", str(out)]) == 0
    notes = json.loads(out.read_text())["notes"]
    assert notes["identity"] == load(family).key and notes["instance"] == 2
    capsys.readouterr()
    assert main(["plan", str(out), "-T", "2", "--planner", "exhaustive", "--json"]) == 0
    planned = json.loads(capsys.readouterr().out)
    assert planned["action"] == record["action"]
    assert abs(planned["value"] - record["v_star"]) < 1e-12
    assert main(["exact", str(out), "-T", "2", "--json"]) == 0
    exact = json.loads(capsys.readouterr().out)
    assert abs(float(exact["V_star"]["float"]) - record["v_star"]) < 1e-9
    assert main(["export", "--family", str(family), "--instance", "3"]) == 2
    assert "--instance: family run has instances 0..2" in capsys.readouterr().err


#: A family of three-state cells with a three-level sensor (issue 18's general form).
NSTATE = """
name = "three"
gamma = "9/10"
horizons = [1, 2]
beliefs = 2
bounds = ["whittle-k"]

[graph]
cells = 3
edges = [[0, 1], [1, 2]]

[cells]
states = 3
prior = ["1/2", "1/4", "1/4"]
sensed = [["9/10", "1/20", "1/20"], ["0", "4/5", "1/5"], ["0", "0", "1"]]
unsensed = "stationary"

[sensor]
likelihood = [["4/5", "3/20", "1/20"], ["1/10", "4/5", "1/10"], ["1/20", "3/20", "4/5"]]
"""


def test_n_state_families_export_to_the_exact_reference_and_refuse_fast_planners(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """An n-state family draws general cells: its instances export as problem files the
    exact reference solves; the fast planners do not take them yet, so reproduce refuses
    it in its size check (one line naming family.cells.states, exit 2, nothing written)."""
    from mabsense.cli import main

    family = small(tmp_path, NSTATE, "three.toml")
    f = load(family)
    spec = f.instance(1)
    assert spec.states == (3, 3, 3) and spec.observations == 3 and not spec.is_binary
    out = tmp_path / "three.json"
    assert main(["export", "--family", str(family), "--instance", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["exact", str(out), "-T", "2", "--json"]) == 0
    assert "V_star" in json.loads(capsys.readouterr().out)
    results = tmp_path / "r"
    assert reproduce("--family", str(family), "--results", str(results)) == 2
    err = capsys.readouterr().err
    assert (
        "family.cells.states: three: the planners exhaustive, rtbss-whittle-k take binary" in err
        and err.count("\n") == 1
    )
    assert not results.exists()
    bad = small(tmp_path, NSTATE.replace('["0", "4/5", "1/5"]', '["0", "4/5", "1/4"]'), "b.toml")
    with pytest.raises(FamilyError, match=r"family\.cells\.sensed: sensed\[0\]"):
        load(bad)


def test_verify_reruns_a_family_report(tmp_path: Path) -> None:
    """verify --family reruns a family and matches its report; an edited cell fails."""
    from mabsense.fast.experiments import verify

    family = small(tmp_path, RUN, "run.toml")
    reports = tmp_path / "reports"
    assert (
        reproduce(
            "--family", str(family), "--results", str(tmp_path / "r"), "--reports", str(reports)
        )
        == 0
    )
    argv = ["--family", str(family), "--reports", str(reports), "--workers", "1"]
    assert verify.main(argv) == 0
    path = reports / "families" / "run.md"
    text = path.read_text()
    row = next(line for line in text.splitlines() if line.startswith("| rtbss-pk "))
    cells = row.split("|")
    cells[2] = " changed" + cells[2]  # the first T column of rtbss-pk's agreement row
    path.write_text(text.replace(row, "|".join(cells), 1))
    assert verify.main(argv) == 1
