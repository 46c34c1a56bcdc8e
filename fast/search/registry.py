"""The planner registry: one table of planners that ``plan``, the CLIs, the size checks,
the experiments and the reports read (docs/developer/extending.md).

The protocol.  A planner is a frozen dataclass of settings (every field documented with its
default) with one method::

    def search(self, problem, belief, horizon, *, rng, tree) -> Decision

``plan`` (fast/search/planners.py) calls it with a checked
:class:`~mabsense.fast.model.problem.FactoredProblem`, a checked
:class:`~mabsense.fast.model.belief.Belief` of that problem, an integer horizon T >= 1,
``rng`` (a ``numpy.random.Generator`` when the planner's entry says ``needs_rng``, which
``plan`` enforces; else whatever the caller gave, usually None) and ``tree`` (True: put the
search tree in ``Decision.tree`` as a networkx graph, or None if the planner keeps none).
It returns a :class:`~mabsense.fast.search.decision.Decision` whose ``action`` is in A(x),
whose ``value`` and ``q_values`` are finite nats (``value`` NaN and ``q_values`` empty for
a planner that evaluates nothing, the random policy), whose node counts are integers >= 0
and whose ``seconds`` is the search's wall time; ``check_planner``
(fast/search/check.py) checks exactly this, and the tests run it on every registered
planner.  The same ``rng`` seed must give the same decision.

An entry (:class:`PlannerEntry`) registers a settings class under its command-line name
with: a one-line ``summary``; ``needs_rng``; its ``options`` (the flags it takes: each
settings field declared with :func:`option`, plus ``command_options`` that configure the
command around it, such as ``--max-nodes`` or ``--trace``); a ``size_check`` (the
closed-form estimate of what a search allocates, checked before it runs:
fast/search/limits.py); ``warm`` (the settings whose kernels ``warm_up`` compiles);
``lookahead`` (False for a planner that ignores the horizon); and the *label* of its
settings, the string the experiments, the stores and the reports key records by
("exhaustive", "rtbss-pk", "pomcp-1000"): by default the name, the first field's value and
every other field that differs from its default as ``field=value``, joined by ``-``
(:func:`planner_label`, read back by :func:`settings_for_label`), or an entry's own
``format``/``parse``.

Where entries come from.  The built-in planners (exhaustive search, RTBSS, POMCP, the
anytime planner, the index policy, the greedy and the random policy) are referenced in
:data:`BUILTIN_PLANNERS` by ``"module:attribute"``; plugins are the entry points of the
group :data:`PLANNER_GROUP` (``mabsense.planners``), each naming a PlannerEntry, a
callable returning one, or a tuple of them; both are loaded on the first lookup, built-ins
first and then plugins by entry-point name, so every process sees the same table in the
same order (the order of the command line and the reports).  Entry points are the
standard way for an installed package to extend a command (pytest's and setuptools'
plugins use them): a ``mabsense plan`` process can only run a planner it can discover, and
a package that declares ``[project.entry-points."mabsense.planners"]`` is discovered
without any code of ours importing it.  :func:`register_planner` adds an entry in the
running process, for notebooks and tests.  Errors are one line: a name (or settings
class) registered twice, an entry point that fails to load (naming it), an unknown
planner (listing the known ones).

Nothing here imports numba, numpy or the exact side: the command line builds its options
from this table, and a planner's kernels load when it first searches.

Why this shape.  The settings classes themselves carry the flags (``option`` metadata on
their fields), so a flag cannot drift from the field it sets, and they live in modules
that import no kernels (fast/search/settings.py, fast/search/baselines.py): ``mabsense
--help`` and a bad option need no numba, and the kernel modules take the fields as
arguments and never import a settings module, so an edit to a help text leaves numba's
cache valid (fast/numba_cache.py).  A label is one generic rule rather than a parser per
planner because the stores, the experiments and the reports already keyed records by that
rule (fast/simulate's old ``planner_label``): the committed reports keep their bytes.
``warm`` is a function of the settings, not a list, because what a search compiles can
depend on them (the anytime planner and the index policy on ``"auto"`` trees also reach
the compact arm trees of fast/search/arms.py on large grids, which the warm-up's small
problem does not).
"""

from __future__ import annotations

import importlib
import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, Field, dataclass, field, fields, is_dataclass
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    import numpy as np

    from mabsense.fast.model.belief import Belief
    from mabsense.fast.model.problem import FactoredProblem
    from mabsense.fast.search.decision import Decision

__all__ = [
    "BUILTIN_PLANNERS",
    "PLANNER_GROUP",
    "Option",
    "Planner",
    "PlannerEntry",
    "RegistryError",
    "SearchSize",
    "entry_for",
    "label_order",
    "option",
    "planner_entry",
    "planner_label",
    "register_planner",
    "registered_planners",
    "settings_for_label",
    "unregister_planner",
]

#: The entry-point group of planner plugins.
PLANNER_GROUP = "mabsense.planners"
#: The built-in entries, loaded first and in this order (the order of the CLI and reports).
BUILTIN_PLANNERS = (
    "mabsense.fast.search.settings:ENTRIES",
    "mabsense.fast.search.baselines:ENTRIES",
)
#: A planner's name: what ``--planner`` takes and what its labels start with ("-" separates
#: a label's parts, so a name has none).
NAME = re.compile(r"[a-z][a-z0-9_]*\Z")
#: The metadata key of a settings field's command-line option (:func:`option`).
OPTION_KEY = "mabsense.option"


class RegistryError(ValueError):
    """A registration or lookup that cannot be served (one line, naming what failed)."""


class Planner(Protocol):
    """The planner protocol (module docstring): frozen settings with ``search``."""

    def search(
        self,
        problem: FactoredProblem,
        belief: Belief,
        horizon: int,
        *,
        rng: np.random.Generator | None,
        tree: bool,
    ) -> Decision:
        """The decision at ``belief`` for ``horizon`` decisions (module docstring)."""


@dataclass(frozen=True)
class Option:
    """One command-line flag of a planner.

    Attributes:
        flag: the flag, e.g. ``"--sims"``.
        help: one line for ``--help``, without the planner's name (the CLI adds it).
        type: the argparse type (a function of the text), default None (a string).
        choices: the values it takes, default None (any).
        metavar: the value's name in ``--help``, default None.
        field: the settings field it sets, default None: an option of the command around
            the planner (``--max-nodes`` as a size limit, ``--trace``), which the CLI reads.
        condition: (field, value, words), default None: the flag applies only when the
            settings' ``field`` is ``value`` (refused otherwise: "``flag`` applies to words").
    """

    flag: str
    help: str
    type: Callable[[str], Any] | None = None
    choices: tuple[str, ...] | None = None
    metavar: str | None = None
    field: str | None = None
    condition: tuple[str, object, str] | None = None

    @property
    def dest(self) -> str:
        """The argparse destination of the flag (``--relative-gap`` -> ``relative_gap``)."""
        return self.flag.lstrip("-").replace("-", "_")


def option(
    default: object,
    *,
    flag: str,
    help: str,
    type: Callable[[str], Any] | None = None,
    choices: Iterable[str] | None = None,
    metavar: str | None = None,
    condition: tuple[str, object, str] | None = None,
) -> Any:
    """A settings field with default ``default`` and its command-line flag (:class:`Option`)."""
    spec = Option(
        flag, help, type, None if choices is None else tuple(choices), metavar, None, condition
    )
    return field(default=default, metadata={OPTION_KEY: spec})


@dataclass(frozen=True)
class SearchSize:
    """What a planner's size check found (fast/search/limits.py): the belief nodes of the
    tree it searches (None: not a tree), the estimated bytes by part, and whether the
    ``--tree`` export is among them (False: it is sized after a first search, RTBSS's)."""

    nodes: int | None = None
    parts: Mapping[str, int] = field(default_factory=dict)
    tree_sized: bool = True


#: A size check: (problem, settings, horizon, *, max_nodes, tree, tree_nodes) -> SearchSize;
#: ``max_nodes`` None asks for the estimate alone (no refusal).
SizeCheck = Callable[..., SearchSize]


@dataclass(frozen=True)
class PlannerEntry:
    """A planner's registration (module docstring).

    Attributes:
        name: the command-line name (letters, digits, ``_``; no ``-``).
        settings: the frozen settings dataclass, with ``search`` (the protocol).
        summary: one line for ``--help`` and the docs.
        needs_rng: whether ``search`` draws from ``rng`` (then ``plan`` requires one),
            default False.
        command_options: options of the command around the planner (``Option.field`` None),
            default none.
        size_check: the closed-form size check (:data:`SizeCheck`), default None (no
            estimate: nothing is refused).
        warm: settings -> the settings whose kernels ``warm_up`` compiles for it (None:
            every variant ``warm_up()`` compiles), default: the settings themselves, and the
            default settings for None.
        lookahead: whether the planner uses the horizon, default True (the reports show a
            planner without look-ahead by its bare label).
        format: settings -> label, default the generic label (module docstring).
        parse: the text after ``name-`` (None for the bare name) -> settings, default the
            generic reading of the generic label.
    """

    name: str
    settings: type
    summary: str
    needs_rng: bool = False
    command_options: tuple[Option, ...] = ()
    size_check: SizeCheck | None = None
    warm: Callable[[Any], Iterable[Any]] | None = None
    lookahead: bool = True
    format: Callable[[Any], str] | None = None
    parse: Callable[[str | None], Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not NAME.match(self.name):
            raise RegistryError(
                f"planner name: expected lower-case letters, digits and _, got {self.name!r}"
            )
        cls = self.settings
        frozen = getattr(getattr(cls, "__dataclass_params__", None), "frozen", False)
        if not (isinstance(cls, type) and is_dataclass(cls) and frozen):
            raise RegistryError(f"planner {self.name!r}: settings must be a frozen dataclass")
        if not callable(getattr(cls, "search", None)):
            raise RegistryError(f"planner {self.name!r}: {cls.__name__} has no search method")
        for opt in self.command_options:
            if opt.field is not None:
                raise RegistryError(f"planner {self.name!r}: {opt.flag} sets a field; use option()")
        for opt in self.options:
            if not opt.flag.startswith("--"):
                raise RegistryError(f"planner {self.name!r}: flag {opt.flag!r} must start with --")

    @property
    def options(self) -> tuple[Option, ...]:
        """Every flag the planner takes: its settings fields' (declared with :func:`option`),
        then its command options."""
        out = []
        for f in fields(self.settings):
            spec = f.metadata.get(OPTION_KEY)
            if spec is not None:
                out.append(Option(**{**vars(spec), "field": f.name}))
        return (*out, *self.command_options)

    def warm_settings(self, settings: object | None) -> tuple:
        """The settings ``warm_up`` runs for ``settings`` (None: every variant)."""
        if self.warm is not None:
            return tuple(self.warm(settings))
        return (self.settings(),) if settings is None else (settings,)

    def label(self, settings: object) -> str:
        """The label of ``settings`` (module docstring)."""
        return self.format(settings) if self.format is not None else _generic_label(self, settings)

    def from_label(self, rest: str | None) -> object:
        """The settings of a label's text after ``name-`` (None: the bare name)."""
        if self.parse is not None:
            return self.parse(rest)
        return _generic_settings(self, rest)


# -- the table --------------------------------------------------------------------------

_ENTRIES: dict[str, PlannerEntry] = {}
_LOADED: list[bool] = []  # [True] once the built-ins and plugins are in _ENTRIES


def _add(entry: object, origin: str) -> None:
    if not isinstance(entry, PlannerEntry):
        raise RegistryError(f"{origin}: expected a PlannerEntry, got {type(entry).__name__}")
    known = _ENTRIES.get(entry.name)
    if known is not None:
        raise RegistryError(
            f"planner {entry.name!r} is registered twice ({_where(known)} and {origin})"
        )
    for other in _ENTRIES.values():
        if other.settings is entry.settings:
            raise RegistryError(
                f"{entry.settings.__name__} is registered twice, as {other.name!r} and "
                f"{entry.name!r} ({origin})"
            )
        _check_flags(other, entry)
    _ENTRIES[entry.name] = entry


def _where(entry: PlannerEntry) -> str:
    return f"{entry.settings.__module__}.{entry.settings.__qualname__}"


def _check_flags(known: PlannerEntry, new: PlannerEntry) -> None:
    """A flag two planners share must read its value the same way (one argparse option)."""
    theirs = {o.flag: o for o in known.options}
    for opt in new.options:
        other = theirs.get(opt.flag)
        if other is not None and (other.type, other.metavar) != (opt.type, opt.metavar):
            raise RegistryError(
                f"planner {new.name!r}: {opt.flag} reads its value differently from "
                f"planner {known.name!r}'s (type or metavar)"
            )


def _entries_of(value: object) -> list[object]:
    """What a ``module:attribute`` reference or an entry point names, as entries."""
    if callable(value):
        value = value()
    if isinstance(value, tuple | list):
        return list(value)
    return [value]


def _load_builtin(reference: str) -> None:
    module, _, attribute = reference.partition(":")
    value = getattr(importlib.import_module(module), attribute)
    for entry in _entries_of(value):
        _add(entry, reference)


def _load_plugins() -> None:
    for point in sorted(entry_points(group=PLANNER_GROUP), key=lambda p: p.name):
        origin = f"entry point {point.name!r} ({point.value}) of group {PLANNER_GROUP}"
        try:
            value = point.load()
            entries = _entries_of(value)
        except Exception as error:  # a broken plugin: one line naming it
            raise RegistryError(
                f"{origin} failed to load: {type(error).__name__}: {error}"
            ) from None
        for entry in entries:
            _add(entry, origin)


def _table() -> dict[str, PlannerEntry]:
    """The registry, loaded on first use (module docstring)."""
    if not _LOADED:
        _LOADED.append(True)
        try:
            for reference in BUILTIN_PLANNERS:
                _load_builtin(reference)
            _load_plugins()
        except Exception:
            _ENTRIES.clear()
            _LOADED.clear()
            raise
    return _ENTRIES


def register_planner(entry: PlannerEntry) -> PlannerEntry:
    """Add ``entry`` to this process's registry (after the built-ins and plugins); returns
    it.  RegistryError (a ValueError) for a name or settings class already registered."""
    table = _table()
    _add(entry, "register_planner")
    return table[entry.name]


def unregister_planner(name: str) -> PlannerEntry:
    """Remove the planner ``name`` from this process's registry; returns its entry."""
    entry = planner_entry(name)
    del _ENTRIES[entry.name]
    return entry


def registered_planners() -> tuple[PlannerEntry, ...]:
    """Every registered planner, built-ins first (module docstring)."""
    return tuple(_table().values())


def planner_entry(name: object) -> PlannerEntry:
    """The entry of the planner called ``name``; RegistryError listing the known names."""
    table = _table()
    if not isinstance(name, str) or name not in table:
        raise RegistryError(f"unknown planner {name!r}; known: {', '.join(table)}")
    return table[name]


def entry_for(settings: object) -> PlannerEntry:
    """The entry whose settings class ``settings`` is an instance of (exactly); a
    RegistryError naming the registered classes otherwise."""
    for entry in _table().values():
        if type(settings) is entry.settings:
            return entry
    names = ", ".join(e.settings.__name__ for e in _table().values())
    raise RegistryError(f"settings: expected one of {names}, got {settings!r}")


def planner_label(settings: object) -> str:
    """The label of registered settings: ``RTBSS()`` -> ``rtbss-whittle-k``,
    ``RTBSS("pk", "none")`` -> ``rtbss-pk-lower=none``, ``POMCP(1000)`` -> ``pomcp-1000``,
    ``Greedy()`` -> ``greedy`` (module docstring)."""
    return entry_for(settings).label(settings)


def _entry_of_label(label: str) -> tuple[PlannerEntry, str | None]:
    for name, entry in _table().items():
        if label == name:
            return entry, None
        if label.startswith(name + "-"):
            return entry, label[len(name) + 1 :]
    raise RegistryError(f"unknown planner label {label!r}; known planners: {', '.join(_table())}")


def settings_for_label(label: str) -> object:
    """The settings a label names (the inverse of :func:`planner_label`); RegistryError
    (a ValueError) for an unknown planner or a label its entry cannot read."""
    entry, rest = _entry_of_label(label)
    try:
        return entry.from_label(rest)
    except (TypeError, ValueError) as error:
        raise RegistryError(f"planner label {label!r}: {error}") from None


def label_order(label: str) -> tuple:
    """A sort key of labels: the registry's order of planners, then each settings field in
    turn (a choice by its position among the option's choices, a number by value); an
    unknown label sorts last, by its text."""
    try:
        entry, rest = _entry_of_label(label)
        settings = entry.from_label(rest)
    except (TypeError, ValueError):
        return (len(_table()), label)
    choices = {o.field: o.choices for o in entry.options if o.field and o.choices}
    keys: list[object] = []
    assert is_dataclass(settings)  # from_label builds the entry's settings dataclass
    for f in fields(settings):
        value = getattr(settings, f.name)
        if f.name in choices and value in choices[f.name]:
            keys.append(choices[f.name].index(value))
        elif isinstance(value, int | float) and not isinstance(value, bool):
            keys.append(value)
        else:
            keys.append(math.inf if value is None else str(value))
    return (list(_table()).index(entry.name), *keys)


# -- the generic label --------------------------------------------------------------------


def _generic_label(entry: PlannerEntry, settings: object) -> str:
    parts = [entry.name]
    if not is_dataclass(settings):
        raise RegistryError(f"planner {entry.name!r}: settings must be a dataclass")
    for i, f in enumerate(fields(settings)):
        value = getattr(settings, f.name)
        if i == 0:
            parts.append(str(value))
        elif f.default is MISSING or value != f.default:
            parts.append(f"{f.name}={value}")
    return "-".join(parts)


def _generic_settings(entry: PlannerEntry, rest: str | None) -> object:
    """Read a generic label: the first field's value, then ``field=value`` parts (a part
    without ``=`` continues the value before it: "whittle-k")."""
    flds = fields(entry.settings)
    if rest is None:
        return entry.settings()
    if not flds:
        raise ValueError(f"{entry.name} has no settings, got {rest!r}")
    by_name = {f.name: f for f in flds}
    groups: list[list[str]] = [[flds[0].name]]
    values: list[list[str]] = [[]]
    for token in rest.split("-"):
        key, sep, value = token.partition("=")
        if sep and key in by_name:
            groups.append([key])
            values.append([value])
        else:
            values[-1].append(token)
    kwargs = {}
    for (name,), tokens in zip(groups, values, strict=True):
        kwargs[name] = _value(by_name[name], "-".join(tokens))
    return entry.settings(**kwargs)


def _value(f: Field, text: str) -> object:
    """A field's value from its text, by the type of its default (a default None: a
    number if the text is one, else the text)."""
    default = f.default
    if isinstance(default, bool):
        if text not in ("True", "False"):
            raise ValueError(f"{f.name}: expected True or False, got {text!r}")
        return text == "True"
    if text == "None" and default is None:
        return None
    for kind in (int, float):
        if isinstance(default, kind) or default is None:
            try:
                return kind(text)
            except ValueError:
                if isinstance(default, kind):
                    raise
    return text
