"""Shared test settings: on CI, property tests draw the same examples every run."""

from __future__ import annotations

import os

try:
    from hypothesis import settings
except ImportError:  # pragma: no cover - hypothesis is in the test extra
    settings = None

if settings is not None:
    # CI judges one commit by one run: the examples must not change between runs.
    # Locally the examples stay random, so new cases keep being found.
    settings.register_profile("ci", derandomize=True, print_blob=True)
    if os.environ.get("CI"):
        settings.load_profile("ci")
