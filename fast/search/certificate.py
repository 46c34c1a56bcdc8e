"""The float bracket L <= V* <= U of a certified planner, widened by its rounding error.

The anytime planner (fast/search/anytime.py) and the index policy (fast/search/index.py)
compute L (the exact expected value of a policy) and U (a valid bound, backed up) in
float64.  In exact arithmetic L <= V* <= U; the floats differ from those values by
rounding, so where the exact bracket is tight (L = V* = U: gamma = 1 with tied actions,
or q = 1/2, where every reward is 0) the float L can exceed the float U by a few units
in the last place (issue 23 item 7: L = 1.9350730876883782 > U = 1.9350730876883775 on a
6 x 6 file with gamma = 1 at T = 4; "L = 0.0 <= V* <= U = -0.0" with q = 1/2).  So the
bracket they report is

    [L - e, U + e],   e = ROUNDING * (T + 1) * (|U_0| + 1),

with U_0 the root's first (largest) upper bound.  Why this e.  Both values are sums
over at most T decision levels of terms gamma^d prod p(z) R (L) or of a bound's arm
values (U), each level a float sum of |Z| + 1 terms whose rounding error is a few units
u = 2^-53 of its magnitude, and each reward R = H(Z') - sum_y s_y H(L[y, :]) (eq. 10) a
difference of entropies of at most ln |Z| whose error is a few u ln |Z|.  To first order
the error of either value is then at most c u (T + 1) (|value| + 1) with c of the order
of |Z| + the cells a bound sums over; ROUNDING = 2^-40 = 8192 u takes c = 8192, far above
what the sums need at the sizes the planners accept, and e stays below 1e-10 nats for
T <= 20 and U <= 5 nats (a gap target of 1e-9 is reached as before).  Rounding the
beliefs themselves (whose effect on R is not bounded near p = 0 or 1) is not covered by
this argument; the tests check the bracket against the exact reference, degenerate files
included (tests/test_anytime.py, tests/test_faults_certified.py).

The anytime planner's stopping rule ``gap`` reads the widened bracket: it stops when
U - L <= max(gap, relative_gap (U + e)) - 2 e, so a run stopped by it reports a gap <= its
target; a target below 2 e (gap 0 included) is reached, as before, when the float bracket
closes (U - L <= 0), and then reports the gap 2 e.
"""

from __future__ import annotations

import math

__all__ = ["ROUNDING", "rounding_slack"]

#: The relative rounding allowance per decision level (module docstring): 2^-40.
ROUNDING = 2.0**-40


def rounding_slack(horizon: int, upper: float) -> float:
    """e = ROUNDING (T + 1) (|U_0| + 1): what the reported L and U are widened by (module
    docstring); ``upper`` is the root's first upper bound (+inf gives +inf)."""
    if math.isnan(upper):
        raise ValueError(f"upper: expected a number, got {upper!r}")
    return ROUNDING * (horizon + 1) * (abs(upper) + 1.0)
