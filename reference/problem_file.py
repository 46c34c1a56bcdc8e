"""JSON problem files for the monitoring domain, read exactly.

Two forms.  The *binary form* (the paper's cells: two values, the sensor of eq. 12)::

    {
      "domain": "monitoring",
      "grid": [2, 1],                       # [width, height], row-major cells
      "x0": 0,
      "prior": ["1/10", "3/20"],            # P(Y_i = 1) per cell
      "sensed": {"p01": ["1/5", "3/20"], "p11": ["1", "4/5"]},   # w_i
      "unsensed": "stationary",             # or "same", or {"p01": ..., "p11": ...}
      "q_minus": "1/20", "q_plus": "1/20",  # eq. (12)
      "gamma": "19/20"
    }

``prior`` and each p01/p11 entry may be a list (one per cell) or a single number for
every cell.

The *general form* (n-state cells, a |Z|-ary sensor) is a file with ``"states"``::

    {
      "domain": "monitoring", "grid": [3, 2], "x0": 4, "gamma": "9/10",
      "states": 3,                          # n for every cell, or [n_0, n_1, ...]
      "prior": [["1/2", "1/4", "1/4"], ...],   # per cell, or one distribution for all
      "sensed": {"transition": [["9/10", "1/20", "1/20"], ["0", "4/5", "1/5"],
                                ["0", "0", "1"]]},
      "unsensed": "stationary",             # or "same", or {"transition": ...}
      "sensor": {"likelihood": [["4/5", "3/20", "1/20"], ["1/10", "4/5", "1/10"],
                                ["1/20", "3/20", "4/5"]]}
    }

* ``states``: n >= 2 for every cell, or a list with n_i per cell (at most
  :data:`MAX_STATES`).
* ``prior``: per cell a distribution over its n_i values (a list of lists), or one
  distribution for every cell.
* ``sensed.transition``: w_i, row = value now, column = value next (n_i x n_i, rows
  sum to one exactly); one matrix for every cell or a list of matrices, one per cell.
* ``unsensed``: ``"stationary"`` (Case 1), ``"same"`` (Case 2: the sensed chain) or
  ``{"transition": ...}`` as ``sensed``.
* ``sensor.likelihood``: p(z' | y') of the sensed cell after its transition, row =
  value, column = observation (n_i x |Z|, rows sum to one); one matrix for every cell
  or one per cell; |Z| >= 2 (at most :data:`MAX_OBSERVATIONS`) is the same for every
  cell.

A binary file written in the general form means exactly what its p01/p11/q_minus/q_plus
form means: p01 = transition[0][1], p11 = transition[1][1], and the likelihood
[[1 - q_minus, q_minus], [q_plus, 1 - q_plus]]; both read to the same (equal)
:class:`~mabsense.reference.domains.Monitoring` (tests/test_problem_file_general.py
``test_binary_file_in_general_form_is_the_same_problem``).  :func:`dumps` writes the
binary form for a binary problem and the general form otherwise (``form="general"``
writes the general form for any problem), so ``loads(dumps(p)) == p``;
``python -m mabsense.reference.problem_file IN.json --form general`` rewrites a file.
docs/guide/problem_files.md walks through both forms.

Both forms: ``"graph": {"nodes": M, "edges": [[i, j], ...]}`` may replace ``grid``
(cells 0..M-1; ``nodes`` may also be the list [0, ..., M-1]).  Every number may be a JSON
number, a decimal string or "a/b"; all are read exactly, 0.05 -> 1/20; NaN and
infinities are refused.  An optional ``"notes"`` object is kept as data and ignored by
the model (counterexample files record their horizon and gap there).

Files are parsed as data only (``json``, no eval, no pickle).  Any malformed
file raises :class:`ProblemFileError` naming the field (e.g. ``sensed.transition[0][2]:
sums to 9/10, not 1``); the CLI turns it into exit code 2.  Checked by
tests/test_problem_file.py (hypothesis-fed, both forms).

Sizes are checked before they are read: a file of more than :data:`MAX_FILE_BYTES`
bytes is refused after reading that many (so ``/dev/zero`` is refused too), and a
number written with more than :data:`MAX_NUMBER_CHARS` characters is refused before
it is converted.  A UTF-8 byte-order mark at the start of a file is skipped.  Values
quoted in messages are shortened (:func:`shown`), so every message is one short line
(tests/test_faults_limits.py).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from fractions import Fraction
from pathlib import Path

from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import ExactValueError, as_fraction
from mabsense.reference.model import ProblemError

__all__ = [
    "MAX_CELLS",
    "MAX_FILE_BYTES",
    "MAX_NUMBER_CHARS",
    "MAX_OBSERVATIONS",
    "MAX_STATES",
    "ProblemFileError",
    "dump",
    "dumps",
    "load",
    "loads",
    "parse",
    "shown",
]

#: Files describing more cells than this are refused (fast/ handles 6x6 = 36
#: easily; the exact reference refuses more than 12 at model construction).
MAX_CELLS = 10_000
#: Files longer than this are refused (a file of MAX_CELLS cells written with
#: 20-character numbers has about 1 MB).
MAX_FILE_BYTES = 16 * 2**20
#: Numbers written with more characters than this are refused before conversion.
MAX_NUMBER_CHARS = 1000
#: A cell of the general form has at most this many values.
MAX_STATES = 256
#: A sensor of the general form has at most this many readings.
MAX_OBSERVATIONS = 256
#: Quoted values are cut to this many characters in messages.
SHOWN_CHARS = 40

_COMMON = {"domain", "grid", "graph", "x0", "prior", "sensed", "unsensed", "gamma", "notes"}
#: The keys of each form, and those the form must have.
_BINARY = _COMMON | {"q_minus", "q_plus"}
_GENERAL = _COMMON | {"states", "sensor"}
_REQUIRED = {
    "binary": ("x0", "prior", "sensed", "unsensed", "q_minus", "q_plus", "gamma"),
    "general": ("x0", "states", "prior", "sensed", "unsensed", "sensor", "gamma"),
}


class ProblemFileError(ProblemError):
    """A malformed problem file; ``field`` names the offending entry."""


class _Decimal(str):
    """A JSON number literal with a fraction or exponent, kept as its text.

    It is read exactly (through ``as_fraction``) where its field is known.
    """

    __slots__ = ()


def shown(value: object) -> str:
    """``repr(value)`` (``str`` for numbers), cut to SHOWN_CHARS characters for a message."""
    return _cut_text(str(value) if isinstance(value, int | Fraction) else repr(value))


def _key(key: str) -> str:
    """A JSON key as a field name, cut to SHOWN_CHARS characters."""
    return _cut_text(key)


def _cut_text(text: str) -> str:
    if len(text) <= SHOWN_CHARS:
        return text
    return f"{text[: SHOWN_CHARS - 10]}...({len(text)} characters)"


def _reject_constant(name: str) -> None:
    raise ProblemFileError("json", f"{name} is not a finite number")


def _no_duplicates(pairs: list[tuple[str, object]]) -> dict:
    out: dict = {}
    for k, v in pairs:
        if k in out:
            raise ProblemFileError(_key(k), "is given twice")
        out[k] = v
    return out


def _number(value: object, field: str) -> Fraction:
    if isinstance(value, dict | list) or value is None:
        raise ProblemFileError(field, f"expected a number, got {_kind(value)}")
    if isinstance(value, str) and len(value) > MAX_NUMBER_CHARS:
        raise ProblemFileError(
            field,
            f"a number of {len(value)} characters; at most {MAX_NUMBER_CHARS} are read "
            "(MAX_NUMBER_CHARS in reference/problem_file.py)",
        )
    try:
        return as_fraction(value, field)
    except ExactValueError as error:
        raise ProblemFileError(field, _cut(str(error).split(": ", 1)[1])) from None


def _cut(message: str) -> str:
    """A message of ``as_fraction`` with its quoted value shortened."""
    if len(message) <= 2 * SHOWN_CHARS + 40:
        return message
    return f"{message[:SHOWN_CHARS]}... is not a readable number"


def _probability(value: object, field: str) -> Fraction:
    p = _number(value, field)
    if not 0 <= p <= 1:
        raise ProblemFileError(field, f"{shown(p)} is outside [0, 1]")
    return p


def _integer(value: object, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProblemFileError(field, f"expected an integer, got {_kind(value)}")
    return value


def _kind(value: object) -> str:
    if isinstance(value, _Decimal):
        return f"the number {_cut_text(str(value))}"
    return {dict: "an object", list: "a list", str: "a string", type(None): "null"}.get(
        type(value), shown(value)
    )


def _probabilities(value: object, m: int, field: str) -> tuple[Fraction, ...]:
    """A list of m probabilities, or one probability for every cell."""
    if isinstance(value, list):
        if len(value) != m:
            raise ProblemFileError(field, f"has {len(value)} entries, expected {m} (one per cell)")
        return tuple(_probability(v, f"{field}[{i}]") for i, v in enumerate(value))
    return (_probability(value, field),) * m


def _chains(value: object, m: int, field: str) -> tuple[tuple[Fraction, Fraction], ...]:
    if not isinstance(value, dict):
        raise ProblemFileError(field, f'expected {{"p01": ..., "p11": ...}}, got {_kind(value)}')
    extra = set(value) - {"p01", "p11"}
    if extra:
        raise ProblemFileError(f"{field}.{_key(sorted(extra)[0])}", "unknown key")
    for key in ("p01", "p11"):
        if key not in value:
            raise ProblemFileError(f"{field}.{key}", "is missing")
    p01 = _probabilities(value["p01"], m, f"{field}.p01")
    p11 = _probabilities(value["p11"], m, f"{field}.p11")
    return tuple(zip(p01, p11, strict=True))


def _graph(data: Mapping) -> tuple[tuple[tuple[int, ...], ...], tuple[int, int] | None]:
    if ("grid" in data) == ("graph" in data):
        raise ProblemFileError("grid", 'give exactly one of "grid" and "graph"')
    if "grid" in data:
        grid = data["grid"]
        if not isinstance(grid, list) or len(grid) != 2:
            raise ProblemFileError("grid", "expected [width, height]")
        w, h = (_integer(v, f"grid[{i}]") for i, v in enumerate(grid))
        if w < 1 or h < 1:
            raise ProblemFileError(
                "grid", f"width and height must be positive, got {shown(w)}x{shown(h)}"
            )
        if w * h > MAX_CELLS:
            raise ProblemFileError(
                "grid",
                f"{shown(w * h)} cells; at most {MAX_CELLS} are accepted "
                "(MAX_CELLS in reference/problem_file.py)",
            )
        g = grid_graph(w, h)
        return tuple(tuple(sorted(g.neighbors(i))) for i in range(w * h)), (w, h)
    graph = data["graph"]
    if not isinstance(graph, dict) or set(graph) != {"nodes", "edges"}:
        raise ProblemFileError("graph", 'expected {"nodes": ..., "edges": [[i, j], ...]}')
    nodes = graph["nodes"]
    if isinstance(nodes, list):
        if nodes != list(range(len(nodes))) or any(isinstance(n, bool) for n in nodes):
            raise ProblemFileError("graph.nodes", "a node list must be [0, 1, ..., M-1]")
        m = len(nodes)
    else:
        m = _integer(nodes, "graph.nodes")
    if not 1 <= m <= MAX_CELLS:
        raise ProblemFileError(
            "graph.nodes", f"expected 1..{MAX_CELLS} cells (MAX_CELLS), got {shown(m)}"
        )
    edges = graph["edges"]
    if not isinstance(edges, list):
        raise ProblemFileError("graph.edges", f"expected a list of [i, j], got {_kind(edges)}")
    nbrs: list[set[int]] = [set() for _ in range(m)]
    for k, edge in enumerate(edges):
        field = f"graph.edges[{k}]"
        if not isinstance(edge, list) or len(edge) != 2:
            raise ProblemFileError(field, "expected [i, j]")
        i, j = (_integer(v, field) for v in edge)
        if not (0 <= i < m and 0 <= j < m):
            raise ProblemFileError(field, f"cells must be in 0..{m - 1}")
        if i == j:
            raise ProblemFileError(field, "self-loop (x is always in A(x) already)")
        nbrs[i].add(j)
        nbrs[j].add(i)
    return tuple(tuple(sorted(s)) for s in nbrs), None


def parse(data: object) -> Monitoring:
    """Validate a decoded JSON object and build the exact Monitoring instance.

    A file with ``"states"`` is read in the general form, any other in the binary
    form (module docstring).
    """
    if not isinstance(data, dict):
        raise ProblemFileError("file", f"expected a JSON object, got {_kind(data)}")
    form = "general" if "states" in data else "binary"
    unknown = set(data) - (_GENERAL if form == "general" else _BINARY)
    if unknown:
        key = sorted(unknown)[0]
        if key == "sensor":
            raise ProblemFileError("sensor", 'is read in the general form only (give "states")')
        if key in ("q_minus", "q_plus"):
            raise ProblemFileError(
                key, 'belongs to the binary form; with "states" give sensor.likelihood'
            )
        raise ProblemFileError(_key(key), "unknown key")
    if data.get("domain") != "monitoring":
        raise ProblemFileError("domain", f'expected "monitoring", got {shown(data.get("domain"))}')
    for key in _REQUIRED[form]:
        if key not in data:
            raise ProblemFileError(key, "is missing")
    if "notes" in data and not isinstance(data["notes"], dict):
        raise ProblemFileError("notes", "expected an object")
    neighbors, grid = _graph(data)
    m = len(neighbors)
    x0 = _integer(data["x0"], "x0")
    if not 0 <= x0 < m:
        raise ProblemFileError("x0", f"cell {shown(x0)} is not in 0..{m - 1}")
    unsensed = data["unsensed"]
    if isinstance(unsensed, str) and unsensed not in ("stationary", "same"):
        kind = "chains" if form == "binary" else '{"transition": ...}'
        raise ProblemFileError(
            "unsensed", f'expected "stationary", "same" or {kind}, got {shown(unsensed)}'
        )
    try:
        if form == "general":
            return _general(data, neighbors, grid, x0)
        return Monitoring(
            neighbors=neighbors,
            x0=x0,
            prior=_probabilities(data["prior"], m, "prior"),
            sensed=_chains(data["sensed"], m, "sensed"),
            unsensed=unsensed if isinstance(unsensed, str) else _chains(unsensed, m, "unsensed"),
            q_minus=_probability(data["q_minus"], "q_minus"),
            q_plus=_probability(data["q_plus"], "q_plus"),
            gamma=_probability(data["gamma"], "gamma"),
            grid=grid,
        )
    except ProblemFileError:
        raise
    except ProblemError as error:
        raise ProblemFileError(error.field, str(error).split(": ", 1)[1]) from None


# -- the general form ----------------------------------------------------------------


def _general(data: Mapping, neighbors: tuple, grid: tuple[int, int] | None, x0: int) -> Monitoring:
    """The general form (module docstring): states, prior, chains, sensor, in that order."""
    m = len(neighbors)
    states = _states(data["states"], m)
    prior = _per_cell(data["prior"], states, 1, "prior")
    dists = tuple(
        _row(v, states[i], field, f"n = {states[i]} in cell {i}")
        for i, (field, v) in enumerate(prior)
    )
    sensed = _transitions(data["sensed"], states, "sensed")
    unsensed = data["unsensed"]
    rest = unsensed if isinstance(unsensed, str) else _transitions(unsensed, states, "unsensed")
    sensor = _object(data["sensor"], "sensor", "likelihood")
    likelihood = _likelihoods(sensor, states)
    return Monitoring(
        neighbors=neighbors,
        x0=x0,
        prior=dists,
        sensed=sensed,
        unsensed=rest,
        q_minus=None,
        q_plus=None,
        gamma=_probability(data["gamma"], "gamma"),
        grid=grid,
        likelihood=likelihood,
    )


def _states(value: object, m: int) -> tuple[int, ...]:
    """n_i per cell: one integer for every cell, or a list of m."""
    if isinstance(value, list):
        if len(value) != m:
            raise ProblemFileError(
                "states", f"has {len(value)} entries, expected {m} (one per cell)"
            )
        named = [(f"states[{i}]", v) for i, v in enumerate(value)]
    else:
        named = [("states", value)] * m
    out = []
    for field, v in named:
        n = _integer(v, field)
        if n < 2:
            raise ProblemFileError(field, f"n = {shown(n)}; a cell has at least 2 states")
        if n > MAX_STATES:
            raise ProblemFileError(
                field,
                f"n = {shown(n)}; at most {MAX_STATES} states per cell are accepted "
                "(MAX_STATES in reference/problem_file.py)",
            )
        out.append(n)
    return tuple(out)


def _nested(value: object, depth: int) -> bool:
    """Whether ``value`` starts with ``depth`` nested lists (a list of lists of ...)."""
    for _ in range(depth):
        if not isinstance(value, list) or not value:
            return False
        value = value[0]
    return True


def _per_cell(value: object, states: tuple[int, ...], depth: int, field: str) -> list:
    """[(field name, item)] per cell: ``value`` is one item (``depth`` nested lists) for
    every cell, or a list with one item per cell."""
    m = len(states)
    if not isinstance(value, list):
        raise ProblemFileError(field, f"expected a list, got {_kind(value)}")
    if _nested(value, depth + 1):
        if len(value) != m:
            raise ProblemFileError(field, f"has {len(value)} entries, expected {m} (one per cell)")
        return [(f"{field}[{i}]", v) for i, v in enumerate(value)]
    if len(set(states)) > 1:
        raise ProblemFileError(
            field, "the cells have different numbers of states: give one entry per cell"
        )
    return [(field, value)] * m


def _row(value: object, width: int, field: str, what: str) -> tuple[Fraction, ...]:
    """A distribution over ``width`` points, summing to one exactly."""
    if not isinstance(value, list):
        raise ProblemFileError(
            field, f"expected a list of {width} probabilities, got {_kind(value)}"
        )
    if len(value) != width:
        raise ProblemFileError(field, f"has {len(value)} entries, expected {width} ({what})")
    row = tuple(_probability(v, f"{field}[{j}]") for j, v in enumerate(value))
    total = sum(row, Fraction(0))
    if total != 1:
        raise ProblemFileError(field, f"sums to {shown(total)}, not 1")
    return row


def _matrix(value: object, rows: int, width: int, field: str, what: str, columns: str):
    """A row-stochastic ``rows`` x ``width`` matrix."""
    if not isinstance(value, list):
        raise ProblemFileError(field, f"expected a matrix (a list of rows), got {_kind(value)}")
    if len(value) != rows:
        raise ProblemFileError(field, f"has {len(value)} rows, expected {rows} ({what})")
    return tuple(_row(r, width, f"{field}[{y}]", columns) for y, r in enumerate(value))


def _object(value: object, field: str, key: str) -> object:
    """The one entry ``key`` of the object ``{key: ...}`` at ``field``."""
    if not isinstance(value, dict):
        raise ProblemFileError(field, f'expected {{"{key}": ...}}, got {_kind(value)}')
    extra = set(value) - {key}
    if extra:
        raise ProblemFileError(
            f"{field}.{_key(sorted(extra)[0])}", f'unknown key (expected "{key}")'
        )
    if key not in value:
        raise ProblemFileError(f"{field}.{key}", "is missing")
    return value[key]


def _transitions(value: object, states: tuple[int, ...], field: str) -> tuple:
    """One n_i x n_i chain per cell from ``{"transition": ...}``."""
    kernels = _per_cell(_object(value, field, "transition"), states, 2, f"{field}.transition")
    return tuple(
        _matrix(k, states[i], states[i], name, f"n = {states[i]} in cell {i}", "n_i columns")
        for i, (name, k) in enumerate(kernels)
    )


def _likelihoods(value: object, states: tuple[int, ...]) -> tuple:
    """One n_i x |Z| likelihood per cell, |Z| the same for every cell."""
    field = "sensor.likelihood"
    kernels = _per_cell(value, states, 2, field)
    name, first = kernels[0]
    if not _nested(first, 2):
        raise ProblemFileError(name, f"expected a matrix (a list of rows), got {_kind(first)}")
    z = len(first[0])
    if z < 2:
        raise ProblemFileError(f"{name}[0]", f"|Z| = {z}; a sensor has at least 2 readings")
    if z > MAX_OBSERVATIONS:
        raise ProblemFileError(
            f"{name}[0]",
            f"|Z| = {z}; at most {MAX_OBSERVATIONS} readings are accepted "
            "(MAX_OBSERVATIONS in reference/problem_file.py)",
        )
    columns = f"|Z| = {z}, the width of the first row; |Z| is the same for every cell"
    return tuple(
        _matrix(k, states[i], z, name, f"n = {states[i]} in cell {i}", columns)
        for i, (name, k) in enumerate(kernels)
    )


def loads(text: str) -> Monitoring:
    """Parse a problem from JSON text into an exact :class:`Monitoring` (module docstring).

    Raises :class:`ProblemFileError` (a ``ProblemError``, a ``ValueError``) naming the
    field for malformed JSON, a missing or unknown key, a number that is not exact
    or a probability outside [0, 1].
    """
    data, _ = loads_with_notes(text)
    return data


def loads_with_notes(text: str) -> tuple[Monitoring, dict]:
    """Parse a problem and return it with its ``notes`` object ({} if absent).

    A leading byte-order mark (U+FEFF) is skipped.
    """
    text = text.removeprefix("\ufeff")
    try:
        data = json.loads(
            text,
            parse_float=_Decimal,
            parse_constant=_reject_constant,
            object_pairs_hook=_no_duplicates,
        )
    except json.JSONDecodeError as error:
        raise ProblemFileError("json", f"not valid JSON: {error}") from None
    except RecursionError:
        raise ProblemFileError("json", "nested too deeply") from None
    except ValueError as error:
        if isinstance(error, ProblemFileError):
            raise
        if "integer string conversion" in str(error):
            raise ProblemFileError(
                "json", f"an integer of more than {sys.get_int_max_str_digits()} digits"
            ) from None
        raise ProblemFileError("json", f"unreadable number: {_cut(str(error))}") from None
    problem = parse(data)
    return problem, dict(data.get("notes", {}))


def load(path: str | Path) -> Monitoring:
    """Read a JSON problem file into an exact :class:`Monitoring` (module docstring).

    Probabilities are read exactly (0.05 is 1/20).  Raises :class:`ProblemFileError`
    naming the field (or the file, when it cannot be read).
    """
    return load_with_notes(path)[0]


def load_with_notes(path: str | Path) -> tuple[Monitoring, dict]:
    """Read a problem file and its ``notes`` object (UTF-8, with or without a BOM).

    At most MAX_FILE_BYTES + 1 bytes are read; a longer file is refused.
    """
    try:
        with Path(path).open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
        if len(raw) > MAX_FILE_BYTES:
            raise ProblemFileError(
                "file",
                f"{shown(str(path))} has more than {MAX_FILE_BYTES} bytes (MAX_FILE_BYTES in "
                f"reference/problem_file.py); a problem of {MAX_CELLS} cells needs far fewer",
            )
        text = raw.decode("utf-8-sig")
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise ProblemFileError("file", f"cannot read {shown(str(path))}: {reason}") from None
    except UnicodeDecodeError as error:
        raise ProblemFileError(
            "file", f"cannot read {shown(str(path))}: not UTF-8 (byte {error.start})"
        ) from None
    return loads_with_notes(text)


def _exact_text(q: Fraction) -> str:
    return str(q)


#: The forms :func:`to_data` writes: "auto" (the binary form for a binary problem, else
#: the general one), "general" (any problem), "binary" (binary problems only).
FORMS = ("auto", "general", "binary")


def to_data(problem: Monitoring, notes: Mapping | None = None, form: str = "auto") -> dict:
    """The JSON object of a problem (numbers as exact strings) in ``form`` (:data:`FORMS`;
    module docstring)."""
    if form not in FORMS:
        raise ValueError(f"form: expected one of {FORMS}, got {form!r}")
    if form == "binary":
        problem.require_binary("the binary form", 'write form="general"')
    data: dict = {"domain": "monitoring"}
    if problem.grid is not None:
        data["grid"] = list(problem.grid)
    else:
        edges = [[i, j] for i, nbrs in enumerate(problem.neighbors) for j in nbrs if i < j]
        data["graph"] = {"nodes": problem.cells, "edges": edges}
    data["x0"] = problem.x0
    if problem.is_binary and form != "general":
        data["prior"] = [_exact_text(p) for p in problem.prior]
        chains = lambda cs: {  # noqa: E731
            "p01": [_exact_text(c[0]) for c in cs],
            "p11": [_exact_text(c[1]) for c in cs],
        }
        data["sensed"] = chains(problem.sensed)
        data["unsensed"] = (
            problem.unsensed if isinstance(problem.unsensed, str) else chains(problem.unsensed)
        )
        data["q_minus"] = _exact_text(problem.q_minus)
        data["q_plus"] = _exact_text(problem.q_plus)
    else:
        cells = [problem.cell(i) for i in range(problem.cells)]
        states = problem.states
        data["states"] = states[0] if len(set(states)) == 1 else list(states)
        data["prior"] = [[_exact_text(v) for v in c.prior] for c in cells]
        data["sensed"] = {"transition": _matrices_data([c.sensed for c in cells])}
        data["unsensed"] = (
            problem.unsensed
            if isinstance(problem.unsensed, str)
            else {"transition": _matrices_data([c.rest for c in cells])}
        )
        data["sensor"] = {"likelihood": _matrices_data([c.likelihood for c in cells])}
    data["gamma"] = _exact_text(problem.gamma)
    if notes:
        data["notes"] = dict(notes)
    return data


def _matrices_data(matrices: Sequence) -> list:
    """One matrix for every cell when all are equal, else one per cell (exact strings)."""
    text = [[[_exact_text(v) for v in row] for row in k] for k in matrices]
    return text[0] if all(k == matrices[0] for k in matrices) else text


def dumps(problem: Monitoring, notes: Mapping | None = None, form: str = "auto") -> str:
    """JSON text of a problem in ``form`` (:data:`FORMS`); ``loads(dumps(p)) == p`` exactly."""
    return json.dumps(to_data(problem, notes, form), indent=2) + "\n"


def dump(
    problem: Monitoring, path: str | Path, notes: Mapping | None = None, form: str = "auto"
) -> None:
    """Write a problem file."""
    Path(path).write_text(dumps(problem, notes, form), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    """Rewrite a problem file in another form, keeping its notes:
    ``python -m mabsense.reference.problem_file IN.json --form general --out OUT.json``
    (to standard output without ``--out``).  The problem read back is the same."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m mabsense.reference.problem_file")
    parser.add_argument("problem", help="a problem file")
    parser.add_argument("--form", choices=FORMS, default="general")
    parser.add_argument("--out", help="the file to write (default: standard output)")
    args = parser.parse_args(argv)
    try:
        problem, notes = load_with_notes(args.problem)
        text = dumps(problem, notes, args.form)
    except ProblemError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.out is None:
        sys.stdout.write(text)
    else:
        Path(args.out).write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
