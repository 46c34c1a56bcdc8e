"""Hypothesis profiles for the theory checks (like xarray's properties/).

* ``ci`` (default): bounded so that ``pytest proofs_check`` stays within a few
  minutes on 2 cores.
* ``dev``: many more examples, for a long local search:
  ``HYPOTHESIS_PROFILE=dev pytest proofs_check``.
"""

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "dev",
    max_examples=400,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
