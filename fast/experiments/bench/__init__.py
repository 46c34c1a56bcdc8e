"""The benchmarks, one home (``mabsense bench``; the kinds are listed in ``kinds``).

``kinds`` (the table of kinds and the command), ``common`` (the grids and random
beliefs they share), ``planners`` (the fast planners), ``certified`` (the anytime
planner and the index policy), ``cli`` (whole processes: ``--help``, ``plan``, a stored
``reproduce``, the first compile), ``loop`` (the closed loop's cost per step), ``exact``
(the exact reference), ``factored`` (the exact factored mode), ``certify`` (certified
decisions), ``faults`` (interrupts and refusals), ``pomdp`` (pomdp-py's planners
beside ours) and ``report`` (``mabsense bench --report FILE``: the performance page).
"""
