"""The exact checks of the paper's theory (Section V) and the search for counterexamples.

``checks`` (Properties 1-3, factored prior, Corollary 1, Proposition 1's
requirements), ``random_problems`` (seeded and hypothesis-driven instances),
``counterexamples`` (certified counterexamples, stored and re-verified),
``occupancy`` (the occupancy LP's claims), ``paper_size`` (certified greedy-bound
counterexamples at the paper's size) and ``report`` (reports/theory.md).  The checkers
are re-exported here.
"""

from mabsense.reference.theory.checks import *  # noqa: F403
from mabsense.reference.theory.checks import __all__  # noqa: F401
