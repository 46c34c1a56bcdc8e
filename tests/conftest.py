"""Hypothesis profiles (see mabsense/testing/profiles.py)."""

from mabsense.testing import profiles

profiles.load()
