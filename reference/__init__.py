"""mabsense.reference: the exact oracle (Fractions and exact information numbers).

Modules, one idea each: ``exact`` (numbers and certified comparison), ``model``
(the MOMDP), ``belief`` (eq. 1), ``information`` (eq. 2), ``value_iteration``
(eq. 3), ``relaxations`` (eqs. 4-6), ``whittle`` (the Lagrangian bound),
``occupancy`` (the occupancy LP bound and its certificate),
``domains`` (monitoring on grids and graphs), ``paper`` (the paper's Section VI
domain: its configurations and random instances), ``problem_file`` (JSON),
``limits`` (size estimates), ``cli`` (``mabsense exact`` and ``theory``), and the
subpackages ``factored`` (the exact factored mode), ``certify`` (certified enclosures
at the paper's size, ``mabsense certify``) and ``theory`` (the checkers of the paper's
claims, random problems, counterexamples, the theory report).  It imports nothing
from mabsense.fast (tests/test_layers.py).  Public names are loaded on first use.
"""

from mabsense._lazy import lazy_exports

_EXPORTS = {
    "InfoNumber": "mabsense.reference.exact",
    "compare": "mabsense.reference.exact",
    "sign": "mabsense.reference.exact",
    "MOMDP": "mabsense.reference.model",
    "ProblemError": "mabsense.reference.model",
    "check_problem": "mabsense.reference.model",
    "Belief": "mabsense.reference.belief",
    "initial_belief": "mabsense.reference.belief",
    "update": "mabsense.reference.belief",
    "successors": "mabsense.reference.belief",
    "entropy": "mabsense.reference.exact",
    "mutual_information": "mabsense.reference.information",
    "solve": "mabsense.reference.value_iteration",
    "Solution": "mabsense.reference.value_iteration",
    "bounds": "mabsense.reference.relaxations",
    "Bounds": "mabsense.reference.relaxations",
    "lagrangian_minimum": "mabsense.reference.whittle",
    "Monitoring": "mabsense.reference.domains",
    "load": "mabsense.reference.problem_file",
    "loads": "mabsense.reference.problem_file",
    "dump": "mabsense.reference.problem_file",
}
__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
