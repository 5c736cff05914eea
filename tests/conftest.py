"""Shared test configuration."""

import os
import tempfile

import numpy as np
import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")
# the runs the tests make (bench run / replay / fit) never land in the user's own run catalogue: the
# catalogue is a temporary file, and the per-user location ($XDG_DATA_HOME/continuum-bench/) a temporary
# directory too, for a test (or a subprocess) that clears $BENCH_CATALOG
_TMP = tempfile.mkdtemp(prefix="bench-tests-")
os.environ["BENCH_CATALOG"] = os.path.join(_TMP, "catalog.sqlite")
os.environ["XDG_DATA_HOME"] = os.path.join(_TMP, "xdg-data")

# Property tests explore the same examples on every run (CI must not turn red at
# random); set HYPOTHESIS_PROFILE=explore locally to search new inputs.
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("explore", deadline=None, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
