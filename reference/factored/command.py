"""``mabsense exact`` in factored mode: the size check, then the six values.

The command chooses this mode for every factored problem (every monitoring
problem file is one: its prior is a product over cells and every cell moves by
its own chain), unless ``--joint`` asks for the joint reference.  The refusal
uses the closed-form estimates of module ``limits``: the instance is refused
(exit code 2) when the tree of V* is above ``--max-nodes``; a relaxation's V*
above it is skipped with a message, and every other value is still computed.
"""

from __future__ import annotations

from mabsense.options import UsageError
from mabsense.reference.domains import Monitoring
from mabsense.reference.factored.limits import tree_sizes
from mabsense.reference.factored.model import FactoredModel
from mabsense.reference.factored.relaxations import FactoredBounds, bounds

__all__ = ["factored_bounds"]


def factored_bounds(spec: Monitoring, horizon: int, max_nodes: int) -> FactoredBounds:
    """The values of ``mabsense exact`` at the file's b_0; UsageError when V*'s tree is too big."""
    model = FactoredModel.from_monitoring(spec)
    size = tree_sizes(model, model.x0, horizon, horizon - 1)["V_star"]
    if size > max_nodes:
        raise UsageError(
            f"instance too large for the exact reference: about {size} belief nodes for V* "
            f"at horizon {horizon} (factored mode, closed-form estimate; limit {max_nodes}; "
            "raise it with --max-nodes)"
        )
    return bounds(model, None, horizon, max_nodes=max_nodes)
