"""Test-suite settings shared by every folder.

Hypothesis: the ``ci`` profile (``HYPOTHESIS_PROFILE=ci``, set by ``.ci/run``) draws the same
examples on every run, so that CI passes or fails by the code alone; locally the default
profile keeps exploring new examples (a failure it finds is printed as a reproducible case)."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
