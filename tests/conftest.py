"""Hypothesis profiles for the property tests of both suites.

"repeatable" (the default) draws the same examples on every run, so a test run is the same on
any machine and a red run can be repeated.  ODESKIN_HYPOTHESIS=explore draws new examples each
run (and keeps the failing ones in .hypothesis/): how defects are found.
"""
import os

from hypothesis import settings

settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("ODESKIN_HYPOTHESIS", "repeatable"))
