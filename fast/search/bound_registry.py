"""The upper bounds of the tree searches, one record each: every list of bound names reads it.

A bound is the U_h(b) that fast/search/bounds.py ``node_bounds`` puts into
U(b, a) = R(b, a) + gamma sum_z p(z | b, a) U_{h-1}(tau(b, a, z)); RTBSS cuts on it
(fast/search/rtbss.py), the anytime planner and the index policy certify their gap with it
(fast/search/anytime.py, fast/search/index.py).  A :class:`Bound` says

* ``name``: what ``--bound`` and ``RTBSS(bound=...)`` take; ``code``: the integer the
  kernels switch on (``node_bounds``);
* ``valid``: U(b, a) >= Q*(b, a) always (then RTBSS is exact); the paper's greedy bounds
  ``pu`` and ``pk`` are not (fast/search/bounds.py docstring);
* what it needs per search: ``whittle`` (the Lagrangian variant whose arm trees the search
  builds, fast/search/whittle.py); fast/search/search_bounds.py builds that state once per
  search into the one bundle the kernels receive, and fast/search/limits.py sizes it;
* ``finite`` (False for ``none``, U = +inf): a bound that is valid and finite can close a
  gap, so the anytime planner and the index policy take exactly those
  (:data:`VALID_BOUNDS`);
* ``label`` (the reports' name), ``summary`` (one line for help texts), ``experiments``
  (``mabsense reproduce`` runs RTBSS with it: every bound but ``none``) and ``certified``
  (reference/certify encloses it at the root of every certified decision).

A bound is kernel code (a branch of ``node_bounds`` compiled into the searches), so the
table is closed: adding one is an edit of this table, of ``node_bounds`` and, if it keeps
per-search state, of one field of ``SearchBounds`` (docs/developer/extending.md), and no
kernel signature.  This module imports nothing heavy: the command line builds ``--bound``
from it without loading numba.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "BOUNDS",
    "BOUND_CODES",
    "BOUND_NONE",
    "BOUND_PK",
    "BOUND_PU",
    "BOUND_WHITTLE",
    "BOUND_WHITTLE_K",
    "DEFAULT_BOUND",
    "VALID_BOUNDS",
    "WHITTLE_VARIANTS",
    "Bound",
    "bound_by_code",
    "bound_code",
    "bound_named",
    "valid_bound_code",
]

#: The kernel codes (globals the numba kernels read; fast/search/bounds.py).
BOUND_NONE = 0
BOUND_PU = 1
BOUND_PK = 2
BOUND_WHITTLE = 3
BOUND_WHITTLE_K = 4


@dataclass(frozen=True)
class Bound:
    """One upper bound of the searches (module docstring)."""

    name: str
    code: int
    valid: bool
    label: str
    summary: str
    whittle: str | None = None
    finite: bool = True
    experiments: bool = True
    certified: bool = False

    @property
    def certifies(self) -> bool:
        """Whether a gap L <= V* <= U can be certified with it: valid and finite."""
        return self.valid and self.finite

    @property
    def needs(self) -> tuple[str, ...]:
        """The state a search builds for it, in words (the docs and the help)."""
        out = []
        if self.whittle is not None:
            out.append(f"the {self.whittle} Lagrangian arm trees (fast/search/whittle.py)")
        return tuple(out)


#: Every bound, in the order of the command line and the reports.
BOUNDS: tuple[Bound, ...] = (
    Bound(
        "none",
        BOUND_NONE,
        valid=True,
        label="none (+inf: exhaustive search)",
        summary="U = +inf: RTBSS is exhaustive search",
        finite=False,
        experiments=False,
    ),
    Bound(
        "pu",
        BOUND_PU,
        valid=False,
        label="P_u greedy (paper)",
        summary="V_u^{pi_G}, all cells sensable (the paper's; not valid)",
        certified=True,
    ),
    Bound(
        "pk",
        BOUND_PK,
        valid=False,
        label="P_k greedy (paper)",
        summary="V_k^{pi_G}, the cells within reach (the paper's; not valid)",
        certified=True,
    ),
    Bound(
        "whittle",
        BOUND_WHITTLE,
        valid=True,
        label="Lagrangian (valid)",
        summary="the Lagrangian bound (valid)",
        whittle="plain",
        certified=True,
    ),
    Bound(
        "whittle-k",
        BOUND_WHITTLE_K,
        valid=True,
        label="Lagrangian k-step (valid)",
        summary="the k-step Lagrangian bound (valid)",
        whittle="k",
        certified=True,
    ),
)
#: Bound names and their kernel codes.
BOUND_CODES = {b.name: b.code for b in BOUNDS}
#: The Lagrangian variant (fast/search/whittle.py) of each Whittle code.
WHITTLE_VARIANTS = {b.code: b.whittle for b in BOUNDS if b.whittle is not None}
#: Bounds that certify a gap (valid and finite): the anytime planner's and the index
#: policy's choices.
VALID_BOUNDS = tuple(b.name for b in BOUNDS if b.certifies)
#: The bound of RTBSS, the anytime planner and the index policy when none is given: the
#: valid k-step Lagrangian bound (the paper's greedy bounds can prune the optimal action).
DEFAULT_BOUND = "whittle-k"


_BY_NAME = {b.name: b for b in BOUNDS}
_BY_CODE = {b.code: b for b in BOUNDS}


def bound_named(name: object) -> Bound:
    """The bound called ``name``; ValueError naming the known names otherwise."""
    if not isinstance(name, str) or name not in _BY_NAME:
        raise ValueError(f"bound: expected one of {sorted(BOUND_CODES)}, got {name!r}")
    return _BY_NAME[name]


def bound_by_code(code: int) -> Bound:
    """The bound of a kernel code; ValueError for an unknown code."""
    if code not in _BY_CODE:
        raise ValueError(f"bound code: expected one of {sorted(_BY_CODE)}, got {code!r}")
    return _BY_CODE[code]


def bound_code(name: object) -> int:
    """The kernel code of a bound name; ValueError naming the known names otherwise."""
    return bound_named(name).code


def valid_bound_code(name: object) -> int:
    """The kernel code of a bound that certifies a gap; ValueError naming them otherwise."""
    if not isinstance(name, str) or name not in VALID_BOUNDS:
        raise ValueError(
            f"bound: expected a valid upper bound, one of {list(VALID_BOUNDS)}, got {name!r} "
            "(pu and pk are the paper's greedy bounds, which can be below V*)"
        )
    return BOUND_CODES[name]
