"""Hypothesis profiles shared by proofs_check/ and tests/ (like xarray's properties/).

* ``ci`` (default): bounded so that the whole suite stays within CI time on 2 cores;
  derandomised, so a CI run is reproducible.
* ``dev``: many more examples, for a long local search:
  ``HYPOTHESIS_PROFILE=dev pytest proofs_check``.
"""

import os

from hypothesis import HealthCheck, settings

_QUIET = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example]


def load() -> None:
    """Register both profiles and load the one named by $HYPOTHESIS_PROFILE."""
    settings.register_profile(
        "ci", max_examples=25, deadline=None, derandomize=True, suppress_health_check=_QUIET
    )
    settings.register_profile("dev", max_examples=400, deadline=None, suppress_health_check=_QUIET)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
