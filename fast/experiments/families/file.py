"""Family files: a study of the experiments as one TOML file, read, checked and normalised.

A *family* is what ``mabsense reproduce --family FILE`` computes: how its instances are
drawn (``reference.paper.InstanceSpec``: graph, start, cells, sensor, gamma), the
horizons, the number of instances (``beliefs``), the planners and the seed.  The format,
every field and an example: docs/guide/families.md.  The paper's four configurations are
shipped as family files (:data:`PAPER_FAMILIES`, package data ``mabsense/data/families``),
as is one family beyond the paper (``grid10-fast``); ``--family NAME`` reads a shipped
family by its name.

Reading (:func:`load`, :func:`parse`) checks every field before any work: an unknown
field, a missing one or a bad value raises :class:`FamilyError`, one line naming it
(``family.cells.p01: ...``), exit code 2 on the command line.

Identity.  A family's *content* is its normalised data (:func:`normalise`): parsed,
defaults filled, every number as exact text ("1/20"), planners as their labels, then
canonical JSON (sorted keys, no spaces).  Its sha256 :attr:`Family.digest` names it:
the store keys its records by :attr:`Family.key` (``name@`` and the first 12 hex digits)
and instance i draws from ``np.random.default_rng([*words, i])``, ``words`` the digest
as eight 32-bit integers (:attr:`Family.rng_key`).  So a family changed in any field
(its horizons or planners included) is another family: it never reads or overwrites
another's records, and two families that share a store never collide.

The paper's families keep their legacy stream instead (``stream = CONFIG_ID``): their
key is the configuration ("1", "2-slow", ...) and instance i draws from
``default_rng([seed, stream, i])``, exactly as ``mabsense reproduce`` without a family
does (reference/paper.py), so their records are the paper run's.  A family with a
``stream`` must draw the paper's instances of that configuration (else
``family.stream`` is refused): only its horizons, beliefs, seed and planners may differ,
and those key the records themselves (horizon, planner label; the store binds one seed).
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from mabsense.reference.paper import (
    CONFIGS,
    BinaryCells,
    GeneralCells,
    InstanceSpec,
    paper_spec,
)

if TYPE_CHECKING:
    import numpy as np

    from mabsense.reference.domains import Monitoring

__all__ = [
    "FAMILY_FIELDS",
    "PAPER_FAMILIES",
    "Family",
    "FamilyError",
    "family_of_content",
    "load",
    "normalise",
    "parse",
    "shipped",
]

#: The top-level fields of a family file (any other is an error).
FAMILY_FIELDS = (
    "name",
    "graph",
    "start",
    "cells",
    "sensor",
    "gamma",
    "horizons",
    "beliefs",
    "seed",
    "bounds",
    "planners",
    "reference",
    "stream",
)
#: The shipped family of each of the paper's configurations.
PAPER_FAMILIES = {c: f"paper-{c}" for c in CONFIGS}
#: The folder of the shipped family files in the package ``mabsense`` (package data).
SHIPPED = ("data", "families")
#: Limits that keep a family's checks and messages small.
MAX_CELLS = 10_000
MAX_HORIZON = 64
MAX_BELIEFS = 10**7


class FamilyError(ValueError):
    """A family file that cannot be used; the message names the field (exit code 2)."""


def _fail(field: str, why: str) -> FamilyError:
    return FamilyError(f"family.{field}: {why}")


# -- numbers ------------------------------------------------------------------------------


def _exact(value: object, field: str) -> Fraction:
    from mabsense.reference.exact import ExactValueError, as_fraction

    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise _fail(field, f'expected a number (or "a/b"), got {_shown(value)}')
    try:
        return as_fraction(value, field)
    except (ExactValueError, ValueError):
        raise _fail(field, f'expected a number (or "a/b"), got {_shown(value)}') from None


def _probability(value: object, field: str) -> Fraction:
    p = _exact(value, field)
    if not 0 <= p <= 1:
        raise _fail(field, f"{p} is not a probability in [0, 1]")
    return p


def _value(value: object, field: str) -> Fraction | tuple[Fraction, Fraction]:
    """A fixed probability, or a uniform range [lo, hi] (0 <= lo <= hi <= 1)."""
    if isinstance(value, list):
        if len(value) != 2:
            raise _fail(field, f"expected a number or a range [lo, hi], got {len(value)} entries")
        lo, hi = (_probability(v, field) for v in value)
        if lo > hi:
            raise _fail(field, f"the range [{lo}, {hi}] is empty (lo > hi)")
        return (lo, hi)
    return _probability(value, field)


def _integer(value: object, field: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(field, f"expected an integer, got {_shown(value)}")
    if not lo <= value <= hi:
        raise _fail(field, f"expected an integer in {lo}..{hi}, got {value}")
    return value


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _text(value: Fraction | tuple) -> str | list:
    """The normalised text of an exact value or a range."""
    if isinstance(value, tuple):
        return [_text(v) for v in value]
    return str(value)


# -- the sections ---------------------------------------------------------------------------


def _table(data: Mapping, key: str, fields: tuple[str, ...], required: tuple[str, ...]) -> dict:
    value = data.get(key)
    if not isinstance(value, dict):
        raise _fail(key, f"expected a table ([{key}]), got {_shown(value)}")
    for name in value:
        if name not in fields:
            raise _fail(f"{key}.{name}", f"unknown field; {key} has {', '.join(fields)}")
    for name in required:
        if name not in value:
            raise _fail(f"{key}.{name}", "missing")
    return value


def _graph(data: Mapping) -> tuple[int, tuple[int, int] | None, tuple[tuple[int, int], ...]]:
    graph = _table(data, "graph", ("width", "height", "cells", "edges"), ())
    if "width" in graph or "height" in graph:
        if "cells" in graph or "edges" in graph:
            raise _fail("graph", "give width and height (a grid) or cells and edges, not both")
        for name in ("width", "height"):
            if name not in graph:
                raise _fail(f"graph.{name}", "missing (a grid needs width and height)")
        w = _integer(graph["width"], "graph.width", 1, MAX_CELLS)
        h = _integer(graph["height"], "graph.height", 1, MAX_CELLS)
        if w * h > MAX_CELLS:
            raise _fail("graph", f"{w} x {h} cells; at most {MAX_CELLS}")
        return w * h, (w, h), ()
    if "cells" not in graph:
        raise _fail("graph", "give width and height (a grid) or cells and edges")
    m = _integer(graph["cells"], "graph.cells", 1, MAX_CELLS)
    raw = graph.get("edges", [])
    if not isinstance(raw, list):
        raise _fail("graph.edges", f"expected a list of [i, j] pairs, got {_shown(raw)}")
    edges = set()
    for k, edge in enumerate(raw):
        where = f"graph.edges[{k}]"
        if not (isinstance(edge, list) and len(edge) == 2):
            raise _fail(where, f"expected a pair [i, j], got {_shown(edge)}")
        i, j = (_integer(v, where, 0, m - 1) for v in edge)
        if i == j:
            raise _fail(where, f"an edge joins two cells, got [{i}, {j}]")
        edges.add((min(i, j), max(i, j)))
    return m, None, tuple(sorted(edges))


def _start(data: Mapping, m: int) -> str | int | tuple[Fraction, ...]:
    start = data.get("start", "uniform")
    if start == "uniform":
        return start
    if isinstance(start, int) and not isinstance(start, bool):
        return _integer(start, "start", 0, m - 1)
    if isinstance(start, list):
        if len(start) != m:
            raise _fail("start", f"a distribution over the {m} cells needs {m} weights")
        weights = tuple(_probability(w, f"start[{k}]") for k, w in enumerate(start))
        if sum(weights) != 1:
            raise _fail("start", f"the weights sum to {sum(weights)}, not 1")
        return weights
    raise _fail("start", f'expected "uniform", a cell or {m} weights, got {_shown(start)}')


def _binary(cells: Mapping, sensor: Mapping) -> BinaryCells:
    for name in cells:
        if name not in ("prior", "p01", "p11", "unsensed"):
            raise _fail(
                f"cells.{name}",
                "unknown field; binary cells have prior, p01, p11, "
                "unsensed (or give states for n-state cells)",
            )
    for name in ("prior", "p01", "p11"):
        if name not in cells:
            raise _fail(f"cells.{name}", "missing")
    for name in sensor:
        if name not in ("q_minus", "q_plus"):
            raise _fail(f"sensor.{name}", "unknown field; a binary sensor has q_minus, q_plus")
    for name in ("q_minus", "q_plus"):
        if name not in sensor:
            raise _fail(f"sensor.{name}", "missing")
    unsensed = cells.get("unsensed", "stationary")
    if unsensed not in ("stationary", "same"):
        raise _fail("cells.unsensed", f'expected "stationary" or "same", got {_shown(unsensed)}')
    return BinaryCells(
        prior=_value(cells["prior"], "cells.prior"),
        p01=_value(cells["p01"], "cells.p01"),
        p11=_value(cells["p11"], "cells.p11"),
        unsensed=unsensed,
        q_minus=_value(sensor["q_minus"], "sensor.q_minus"),
        q_plus=_value(sensor["q_plus"], "sensor.q_plus"),
    )


def _nested(value: object, depth: int, field: str) -> tuple:
    """Nested lists of exact numbers (``depth`` levels) as tuples of Fractions."""
    if depth == 0:
        return _exact(value, field)
    if not isinstance(value, list) or not value:
        raise _fail(field, f"expected a non-empty list, got {_shown(value)}")
    return tuple(_nested(v, depth - 1, f"{field}[{k}]") for k, v in enumerate(value))


def _depth(value: object) -> int:
    d = 0
    while isinstance(value, list) and value:
        value, d = value[0], d + 1
    return d


def _general(cells: Mapping, sensor: Mapping, m: int) -> GeneralCells:
    for name in cells:
        if name not in ("states", "prior", "sensed", "unsensed"):
            raise _fail(
                f"cells.{name}", "unknown field; n-state cells have states, prior, sensed, unsensed"
            )
    for name in ("prior", "sensed"):
        if name not in cells:
            raise _fail(f"cells.{name}", "missing")
    for name in sensor:
        if name != "likelihood":
            raise _fail(f"sensor.{name}", "unknown field; an n-state sensor has likelihood")
    if "likelihood" not in sensor:
        raise _fail("sensor.likelihood", "missing")
    n = _integer(cells["states"], "cells.states", 2, 64)

    def per_cell(value: object, field: str, depth: int) -> tuple:
        d = _depth(value)
        if d not in (depth, depth + 1):
            raise _fail(
                field,
                f"expected one {'matrix' if depth == 2 else 'list'} for every cell or one per cell",
            )
        return _nested(value, d, field)

    unsensed = cells.get("unsensed", "stationary")
    if isinstance(unsensed, str) and unsensed not in ("stationary", "same"):
        raise _fail(
            "cells.unsensed", f'expected "stationary", "same" or a matrix, got {_shown(unsensed)}'
        )
    model = GeneralCells(
        prior=per_cell(cells["prior"], "cells.prior", 1),
        sensed=per_cell(cells["sensed"], "cells.sensed", 2),
        unsensed=unsensed if isinstance(unsensed, str) else per_cell(unsensed, "cells.unsensed", 2),
        likelihood=per_cell(sensor["likelihood"], "sensor.likelihood", 2),
    )
    sizes = {len(p) for p in (model.prior if _depth(cells["prior"]) == 2 else [model.prior])}
    if sizes != {n}:
        raise _fail("cells.prior", f"cells.states is {n}, the prior has {sorted(sizes)} values")
    return model


def _horizons(value: object) -> tuple[int, ...]:
    if not isinstance(value, list) or not value:
        raise _fail("horizons", f"expected a non-empty list of integers, got {_shown(value)}")
    out = sorted({_integer(t, "horizons", 1, MAX_HORIZON) for t in value})
    return tuple(out)


def _planners(data: Mapping) -> tuple[str, ...]:
    """The labels of ``bounds`` (RTBSS with each bound) then ``planners``, in file order."""
    from mabsense.fast.search.bound_registry import BOUND_CODES
    from mabsense.fast.search.registry import planner_entry, planner_label, settings_for_label
    from mabsense.fast.search.settings import RTBSS

    bounds = data.get("bounds", [])
    if not isinstance(bounds, list):
        raise _fail("bounds", f"expected a list of bound names, got {_shown(bounds)}")
    labels = []
    for k, b in enumerate(bounds):
        if b not in BOUND_CODES:
            raise _fail(
                f"bounds[{k}]", f"unknown bound {_shown(b)}; known: {', '.join(BOUND_CODES)}"
            )
        labels.append(planner_label(RTBSS(b)))
    planners = data.get("planners", [])
    if not isinstance(planners, list):
        raise _fail("planners", f"expected a list of planners, got {_shown(planners)}")
    for k, p in enumerate(planners):
        where = f"planners[{k}]"
        try:
            if isinstance(p, str):
                settings = settings_for_label(p)
            elif isinstance(p, dict):
                if "planner" not in p:
                    raise _fail(f"{where}.planner", "missing (the registry's planner name)")
                options = {k2: v for k2, v in p.items() if k2 != "planner"}
                entry = planner_entry(p["planner"])
                settings = entry.settings(**_checked_options(entry, options, where))
            else:
                raise _fail(where, f"expected a planner label or a table, got {_shown(p)}")
        except FamilyError:
            raise
        except (TypeError, ValueError) as error:
            raise _fail(where, str(error)) from None
        labels.append(planner_label(settings))
    if "exhaustive" in labels:
        raise _fail("planners", "exhaustive is the reference ([reference]); do not list it")
    for label in labels:
        if labels.count(label) > 1:
            raise _fail("planners", f"{label} is listed twice (bounds and planners included)")
    return tuple(labels)


def _checked_options(entry: object, options: dict, where: str) -> dict:
    """A planner table's settings, each a field of the entry's settings of its type."""
    from dataclasses import MISSING, fields

    known = {f.name: f for f in fields(entry.settings)}
    out = {}
    for name, value in options.items():
        f = known.get(name)
        if f is None:
            raise _fail(
                f"{where}.{name}",
                f"{entry.name} has no setting {name!r}; its settings: {', '.join(known) or 'none'}",
            )
        default = f.default
        if default is not MISSING and default is not None:
            kind = type(default)
            ok = isinstance(value, kind) and not (isinstance(value, bool) and kind is not bool)
            if kind is float and isinstance(value, int) and not isinstance(value, bool):
                value, ok = float(value), True
            if not ok:
                raise _fail(f"{where}.{name}", f"expected {kind.__name__}, got {_shown(value)}")
        out[name] = value
    return out


def _reference(data: Mapping, horizons: tuple[int, ...]) -> int:
    ref = data.get("reference", {})
    if not isinstance(ref, dict):
        raise _fail("reference", f"expected a table ([reference]), got {_shown(ref)}")
    for name in ref:
        if name not in ("planner", "up_to"):
            raise _fail(f"reference.{name}", "unknown field; reference has planner, up_to")
    if ref.get("planner", "exhaustive") != "exhaustive":
        raise _fail("reference.planner", "only exhaustive gives Q* of every root action")
    return _integer(ref.get("up_to", max(horizons)), "reference.up_to", 0, MAX_HORIZON)


# -- the family -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Family:
    """A parsed family file (module docstring).

    Attributes:
        name: the family's name (letters, digits, ``-``, ``_``, ``.``).
        instances: how an instance is drawn (``reference.paper.InstanceSpec``).
        horizons: the horizons T of every decision, sorted.
        beliefs: the number of instances (initial beliefs), 0..beliefs-1.
        seed: the family's seed (part of its content, so of its instances' key).
        planners: the labels of the planners scored against the reference, in order.
        reference_up_to: the largest horizon at which the exhaustive search runs and
            scores the others (0: never; above it the records carry no score).
        stream: the paper's configuration id for the paper's families, else None.
        content: the canonical JSON of the normalised data (module docstring).
    """

    name: str
    instances: InstanceSpec
    horizons: tuple[int, ...]
    beliefs: int
    seed: int
    planners: tuple[str, ...]
    reference_up_to: int
    stream: int | None
    content: str

    @property
    def digest(self) -> str:
        """The sha256 of :attr:`content`, hex."""
        return hashlib.sha256(self.content.encode()).hexdigest()

    @property
    def config(self) -> str | None:
        """The paper's configuration of a family with a ``stream``, else None."""
        return None if self.stream is None else CONFIGS[self.stream - 1]

    @property
    def key(self) -> str:
        """The store's key of the family's records (module docstring)."""
        return self.config if self.config is not None else f"{self.name}@{self.digest[:12]}"

    @property
    def rng_key(self) -> tuple[int, ...]:
        """The generator key before the instance number (module docstring)."""
        if self.stream is not None:
            return (self.seed, self.stream)
        raw = bytes.fromhex(self.digest)
        return tuple(int.from_bytes(raw[k : k + 4], "big") for k in range(0, 32, 4))

    @property
    def all_planners(self) -> tuple[str, ...]:
        """The reference (when it runs at some horizon) and the planners, record order."""
        return ("exhaustive", *self.planners) if self.reference_up_to >= 1 else self.planners

    def pairs(self) -> tuple[tuple[int, str], ...]:
        """Every (horizon, planner) a task of the family records."""
        return tuple(
            (t, p)
            for t in self.horizons
            for p in self.all_planners
            if p != "exhaustive" or t <= self.reference_up_to
        )

    def rng(self, instance: int) -> np.random.Generator:
        """The generator of instance ``instance``."""
        import numpy as np

        return np.random.default_rng([*self.rng_key, instance])

    def instance(self, instance: int) -> Monitoring:
        """Instance ``instance`` of the family, exactly."""
        from mabsense.reference.paper import draw_instance

        return draw_instance(self.instances, self.rng(instance))


def normalise(data: Mapping) -> dict:
    """The normalised data of a family file's data (module docstring); FamilyError naming
    the first bad field."""
    if not isinstance(data, Mapping):
        raise FamilyError("family: expected a table of fields")
    for name in data:
        if name not in FAMILY_FIELDS:
            raise _fail(name, f"unknown field; a family has {', '.join(FAMILY_FIELDS)}")
    for name in ("name", "graph", "cells", "sensor", "gamma", "horizons"):
        if name not in data:
            raise _fail(name, "missing")
    name = data["name"]
    if not (
        isinstance(name, str)
        and 0 < len(name) <= 60
        and name.replace("-", "").replace("_", "").replace(".", "").isalnum()
        and name.isascii()
    ):
        raise _fail("name", f"expected 1-60 ASCII letters, digits, -, _ or ., got {_shown(name)}")
    m, grid, edges = _graph(data)
    start = _start(data, m)
    cells = _table(data, "cells", ("prior", "p01", "p11", "unsensed", "states", "sensed"), ())
    sensor = _table(data, "sensor", ("q_minus", "q_plus", "likelihood"), ())
    model = _general(cells, sensor, m) if "states" in cells else _binary(cells, sensor)
    gamma = _exact(data["gamma"], "gamma")
    if not 0 < gamma < 1:
        raise _fail("gamma", f"expected 0 < gamma < 1, got {gamma}")
    horizons = _horizons(data["horizons"])
    beliefs = _integer(data.get("beliefs", 100), "beliefs", 1, MAX_BELIEFS)
    seed = _integer(data.get("seed", 2015), "seed", 0, 2**63 - 1)
    planners = _planners(data)
    up_to = _reference(data, horizons)
    stream = data.get("stream")
    if stream is not None:
        stream = _integer(stream, "stream", 1, len(CONFIGS))
    spec = InstanceSpec(m, grid, edges, start, model, gamma)
    _check_instance(spec)
    if stream is not None:
        config = CONFIGS[stream - 1]
        if spec != paper_spec(config, width=6, height=6):
            raise _fail(
                "stream",
                f"{stream} is the paper's configuration {config}, whose instances this family "
                "does not draw; remove stream (a family of its own draws from its content)",
            )
    return {
        "name": name,
        "graph": {"width": grid[0], "height": grid[1]}
        if grid
        else {"cells": m, "edges": [list(e) for e in edges]},
        "start": start if isinstance(start, str | int) else [_text(w) for w in start],
        "cells": _model_data(model),
        "sensor": _sensor_data(model),
        "gamma": _text(gamma),
        "horizons": list(horizons),
        "beliefs": beliefs,
        "seed": seed,
        "bounds": [],
        "planners": list(planners),
        "reference": {"planner": "exhaustive", "up_to": up_to},
        "stream": stream,
    }


def _nested_text(value: object) -> object:
    return [_nested_text(v) for v in value] if isinstance(value, tuple) else str(value)


def _model_data(model: BinaryCells | GeneralCells) -> dict:
    if isinstance(model, GeneralCells):
        n = len(model.prior[0]) if isinstance(model.prior[0], tuple) else len(model.prior)
        return {
            "states": n,
            "prior": _nested_text(model.prior),
            "sensed": _nested_text(model.sensed),
            "unsensed": model.unsensed
            if isinstance(model.unsensed, str)
            else _nested_text(model.unsensed),
        }
    return {
        "prior": _text(model.prior),
        "p01": _text(model.p01),
        "p11": _text(model.p11),
        "unsensed": model.unsensed,
    }


def _sensor_data(model: BinaryCells | GeneralCells) -> dict:
    if isinstance(model, GeneralCells):
        return {"likelihood": _nested_text(model.likelihood)}
    return {"q_minus": _text(model.q_minus), "q_plus": _text(model.q_plus)}


#: The exact model's field names and the family fields they come from.
_MODEL_FIELDS = {
    "prior": "cells.prior",
    "sensed": "cells.sensed",
    "unsensed": "cells.unsensed",
    "likelihood": "sensor.likelihood",
    "x0": "start",
    "gamma": "gamma",
    "graph": "graph",
}


def _check_instance(spec: InstanceSpec) -> None:
    """Draw one instance (of a fixed generator) so that the exact model checks the fixed
    values (rows summing to one, sizes): its errors name the family's field."""
    import numpy as np

    from mabsense.reference.model import ProblemError
    from mabsense.reference.paper import draw_instance

    try:
        draw_instance(spec, np.random.default_rng(0))
    except ProblemError as error:
        head = error.field.split("[")[0].split(".")[0]
        where = _MODEL_FIELDS.get(head, f"cells.{head}")
        rest = str(error).split(": ", 1)[1]
        raise _fail(where, f"{error.field}: {rest}") from None


def family_of_content(content: str | Mapping) -> Family:
    """The family of normalised data (a stored family), as :func:`parse` reads it."""
    data = json.loads(content) if isinstance(content, str) else content
    return parse({k: v for k, v in data.items() if v is not None})


def parse(data: Mapping, source: str = "") -> Family:
    """The family of a family file's data; FamilyError naming the first bad field (the
    ``source`` file is named after it)."""
    try:
        norm = normalise(data)
    except FamilyError as error:
        if source:
            raise FamilyError(f"{error} ({source})") from None
        raise
    content = json.dumps(norm, sort_keys=True, separators=(",", ":"))
    model = _model_of(norm)
    grid = (norm["graph"]["width"], norm["graph"]["height"]) if "width" in norm["graph"] else None
    m = grid[0] * grid[1] if grid else norm["graph"]["cells"]
    edges = () if grid else tuple(tuple(e) for e in norm["graph"]["edges"])
    start = norm["start"]
    if isinstance(start, list):
        start = tuple(Fraction(w) for w in start)
    spec = InstanceSpec(m, grid, edges, start, model, Fraction(norm["gamma"]))
    return Family(
        name=norm["name"],
        instances=spec,
        horizons=tuple(norm["horizons"]),
        beliefs=norm["beliefs"],
        seed=norm["seed"],
        planners=tuple(norm["planners"]),
        reference_up_to=norm["reference"]["up_to"],
        stream=norm["stream"],
        content=content,
    )


def _model_of(norm: Mapping) -> BinaryCells | GeneralCells:
    cells, sensor = norm["cells"], norm["sensor"]

    def exact(v: object) -> object:
        if isinstance(v, list):
            return tuple(exact(x) for x in v)
        return Fraction(v)

    if "states" in cells:
        unsensed = cells["unsensed"]
        return GeneralCells(
            prior=exact(cells["prior"]),
            sensed=exact(cells["sensed"]),
            unsensed=unsensed if isinstance(unsensed, str) else exact(unsensed),
            likelihood=exact(sensor["likelihood"]),
        )
    return BinaryCells(
        prior=exact(cells["prior"]),
        p01=exact(cells["p01"]),
        p11=exact(cells["p11"]),
        unsensed=cells["unsensed"],
        q_minus=exact(sensor["q_minus"]),
        q_plus=exact(sensor["q_plus"]),
    )


def shipped() -> dict[str, str]:
    """The shipped family files: name -> TOML text."""
    folder = resources.files("mabsense").joinpath(*SHIPPED)
    return {
        p.name.removesuffix(".toml"): p.read_text(encoding="utf-8")
        for p in sorted(folder.iterdir(), key=lambda p: p.name)
        if p.name.endswith(".toml")
    }


def load(where: str | Path) -> Family:
    """The family of a TOML file, or of a shipped family by its name (``paper-1``,
    ``grid10-fast``); FamilyError (exit code 2) for a missing file, bad TOML or a bad
    field."""
    path = Path(where)
    if path.suffix != ".toml" and not path.exists():
        files = shipped()
        if str(where) not in files:
            raise FamilyError(
                f"family: no file {str(where)[:80]!r} and no shipped family of that name "
                f"(shipped: {', '.join(files)})"
            )
        text, source = files[str(where)], f"shipped family {where}"
    else:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as error:
            why = getattr(error, "strerror", None) or "not UTF-8 text"
            raise FamilyError(f"family: cannot read {str(where)[:80]}: {why}") from None
        source = path.name
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise FamilyError(f"family: {source} is not TOML: {error}") from None
    return parse(data, source)
