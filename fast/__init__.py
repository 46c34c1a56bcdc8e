"""mabsense.fast: float64 and numba planners on factored beliefs, and the experiments.

* ``mabsense.fast.model``: the factored problem, beliefs and information
  (the same names as ``mabsense.reference``'s model, belief and information).
* ``mabsense.fast.search``: exhaustive search, RTBSS, POMCP, their bounds, search
  trees, and :func:`~mabsense.fast.search.planners.plan`.
* ``mabsense.fast.experiments``: the paper's experiments, reports and benchmarks.

Importing this package points numba's kernel cache at a folder keyed on the
sources (module ``numba_cache``), before any kernel is defined.
"""

from mabsense.fast.numba_cache import configure as _configure_cache

CACHE_DIR = _configure_cache()
