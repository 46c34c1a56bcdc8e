"""Wilson intervals against known values."""

import pytest

from mabsense.fast.experiments.reports.stats import wilson_interval


def test_known_values() -> None:
    # 81 of 263 (Wilson 1927 style example; values from the closed form)
    lo, hi = wilson_interval(81, 263)
    assert lo == pytest.approx(0.2553, abs=1e-4)
    assert hi == pytest.approx(0.3662, abs=1e-4)


def test_all_successes() -> None:
    lo, hi = wilson_interval(100, 100)
    assert hi == 1.0
    assert lo == pytest.approx(100 / (100 + 1.959963984540054**2), abs=1e-12)


def test_bad_input() -> None:
    with pytest.raises(ValueError):
        wilson_interval(3, 0)
    with pytest.raises(ValueError):
        wilson_interval(4, 3)
