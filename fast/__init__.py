"""mabsense.fast: float64 and numba planners on factored beliefs, and the experiments.

* ``mabsense.fast.model``: the factored problem, beliefs and information
  (the same names as ``mabsense.reference``'s model, belief and information).
* ``mabsense.fast.search``: the planners and their registry, their bounds, search
  trees, size checks, and :func:`~mabsense.fast.search.planners.plan`.
* ``mabsense.fast.simulate``: the closed loop (planners against a hidden truth).
* ``mabsense.fast.experiments``: the experiments, their store and runner, the reports,
  the certification of runs, CI's check of the reports and the benchmarks.

Importing this package installs numba's cache folder (``mabsense.numba_cache``: a
folder keyed on the kernel sources, set when numba is first imported), so importing a
light module of it (the planner registry, a settings class) imports no numba.
``CACHE_DIR`` is that folder.
"""

from pathlib import Path

from mabsense import numba_cache as _numba_cache

_numba_cache.install()


def __getattr__(name: str) -> Path:
    if name == "CACHE_DIR":  # computed on first use: it hashes the kernel sources
        return _numba_cache.folder()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
