"""Small statistics for the reports: Wilson score intervals for percentages."""

from __future__ import annotations

import math

__all__ = ["wilson_interval"]

#: The standard normal quantile for a two-sided 95% interval.
Z95 = 1.959963984540054


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval for a binomial proportion, as fractions in [0, 1].

    For p = k/n: centre (p + z^2/2n) / (1 + z^2/n), half-width
    z sqrt(p(1-p)/n + z^2/4n^2) / (1 + z^2/n).  Unlike the normal
    approximation it stays inside [0, 1] and is informative at p = 0 or 1
    (k = n gives the upper end 1 and the lower end n / (n + z^2)).  Checked
    against published values in tests/test_stats.py.
    """
    if trials <= 0:
        raise ValueError("trials must be positive")
    if not 0 <= successes <= trials:
        raise ValueError("successes must be in 0..trials")
    p = successes / trials
    d = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / d
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / d
    return max(0.0, centre - half), min(1.0, centre + half)
