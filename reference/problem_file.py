"""JSON problem files for the monitoring domain, read exactly.

Format (every number may be a JSON number, a decimal string or "a/b"; all
are read exactly, 0.05 -> 1/20; NaN and infinities are refused)::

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

``"graph": {"nodes": M, "edges": [[i, j], ...]}`` may replace ``grid`` (cells
0..M-1; ``nodes`` may also be the list [0, ..., M-1]).  ``prior`` and each
p01/p11 entry may be a list (one per cell) or a single number for every cell.  An optional
``"notes"`` object is kept as data and ignored by the model (counterexample
files record their horizon and gap there).

Files are parsed as data only (``json``, no eval, no pickle).  Any malformed
file raises :class:`ProblemFileError` naming the field; the CLI turns it into
exit code 2.  Checked by tests/test_problem_file.py (hypothesis-fed).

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
from collections.abc import Mapping
from fractions import Fraction
from pathlib import Path

from mabsense.reference.domains import Monitoring, grid_graph
from mabsense.reference.exact import ExactValueError, as_fraction
from mabsense.reference.model import ProblemError

__all__ = [
    "MAX_CELLS",
    "MAX_FILE_BYTES",
    "MAX_NUMBER_CHARS",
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
#: Quoted values are cut to this many characters in messages.
SHOWN_CHARS = 40

_KEYS = {
    "domain",
    "grid",
    "graph",
    "x0",
    "prior",
    "sensed",
    "unsensed",
    "q_minus",
    "q_plus",
    "gamma",
    "notes",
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
    """Validate a decoded JSON object and build the exact Monitoring instance."""
    if not isinstance(data, dict):
        raise ProblemFileError("file", f"expected a JSON object, got {_kind(data)}")
    unknown = set(data) - _KEYS
    if unknown:
        raise ProblemFileError(_key(sorted(unknown)[0]), "unknown key")
    if data.get("domain") != "monitoring":
        raise ProblemFileError("domain", f'expected "monitoring", got {shown(data.get("domain"))}')
    for key in ("x0", "prior", "sensed", "unsensed", "q_minus", "q_plus", "gamma"):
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
    if isinstance(unsensed, str):
        if unsensed not in ("stationary", "same"):
            raise ProblemFileError(
                "unsensed", f'expected "stationary", "same" or chains, got {shown(unsensed)}'
            )
        rest: str | tuple = unsensed
    else:
        rest = _chains(unsensed, m, "unsensed")
    try:
        return Monitoring(
            neighbors=neighbors,
            x0=x0,
            prior=_probabilities(data["prior"], m, "prior"),
            sensed=_chains(data["sensed"], m, "sensed"),
            unsensed=rest,
            q_minus=_probability(data["q_minus"], "q_minus"),
            q_plus=_probability(data["q_plus"], "q_plus"),
            gamma=_probability(data["gamma"], "gamma"),
            grid=grid,
        )
    except ProblemFileError:
        raise
    except ProblemError as error:
        raise ProblemFileError(error.field, str(error).split(": ", 1)[1]) from None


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


def to_data(problem: Monitoring, notes: Mapping | None = None) -> dict:
    """The JSON object of a problem (numbers as exact strings)."""
    data: dict = {"domain": "monitoring"}
    if problem.grid is not None:
        data["grid"] = list(problem.grid)
    else:
        edges = [[i, j] for i, nbrs in enumerate(problem.neighbors) for j in nbrs if i < j]
        data["graph"] = {"nodes": problem.cells, "edges": edges}
    data["x0"] = problem.x0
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
    data["gamma"] = _exact_text(problem.gamma)
    if notes:
        data["notes"] = dict(notes)
    return data


def dumps(problem: Monitoring, notes: Mapping | None = None) -> str:
    """JSON text of a problem; ``loads(dumps(p)) == p`` exactly."""
    return json.dumps(to_data(problem, notes), indent=2) + "\n"


def dump(problem: Monitoring, path: str | Path, notes: Mapping | None = None) -> None:
    """Write a problem file."""
    Path(path).write_text(dumps(problem, notes), encoding="utf-8")
