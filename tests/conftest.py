"""Session-wide test settings: the user-level cache (camera calibrations) goes to a temporary folder, not ~/.cache."""

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _coiler_cache(tmp_path_factory):
    old = os.environ.get("COILER_CACHE")
    os.environ["COILER_CACHE"] = str(tmp_path_factory.mktemp("coiler_cache"))  # subprocesses and workers inherit it
    yield
    if old is None:
        os.environ.pop("COILER_CACHE", None)
    else:
        os.environ["COILER_CACHE"] = old
