"""mabsense.reference.certify: certified enclosures at the paper's size (issue 11).

Rigorous enclosures of V*(b0), of every root Q*(b0, a) and of the RTBSS root bounds
of a monitoring problem, each float end rounded outward, and the certified optimal
set; where enclosures cannot decide, the exact reference does.

Modules, one idea each: ``rounding`` (outward-rounded float64 arithmetic, ln and
entropy enclosures, with their proofs), ``model`` (the problem's Fractions enclosed),
``kernels`` (interval exhaustive search and greedy values on binary cells, numba),
``cells`` (the exhaustive search on n-state cells with a |Z|-ary sensor, numba),
``arms`` (the Lagrangian grid minimum), ``bounds`` (the RTBSS root bounds, binary
cells), ``balls`` (the same search in python-flint's arb, at any precision, both kinds
of cells), ``exact_mode`` (the exact factored mode, which decides what enclosures
cannot), ``certificate`` (a decision's certificate) and ``cli`` (``mabsense certify``).

The floats here are the ends of enclosures, never approximations of exact values:
each one is proven below or above its exact number (``rounding``), so every
statement a certificate makes holds for the exact values of reference/.

Importing this package installs numba's cache folder (``mabsense.numba_cache``), as
``mabsense.fast`` does: the kernels here share the project's keyed cache.
"""

from mabsense import numba_cache as _numba_cache
from mabsense._lazy import lazy_exports

_numba_cache.install()

_EXPORTS = {
    "Certificate": "mabsense.reference.certify.certificate",
    "Enclosure": "mabsense.reference.certify.certificate",
    "certify": "mabsense.reference.certify.certificate",
    "ExactModeUnavailable": "mabsense.reference.certify.exact_mode",
    "exact_root": "mabsense.reference.certify.exact_mode",
    "exact_root_bound": "mabsense.reference.certify.exact_mode",
}
__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
