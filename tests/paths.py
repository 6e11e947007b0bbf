"""Where the tests find the project and the shared real data."""
import os

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared", "data"))
DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")
#: the shared data sets whose runs take minutes: tests on them are marked slow (not in make
#: test-fast)
LARGE = ("jacksboro_utm17_20m.gpkg", "nepal")


def large(parts) -> bool:
    """Is the shared data file ``parts`` (as given to :func:`shared_file`) one of the LARGE sets?"""
    return any(p in LARGE for p in parts)


def shared_file(*parts):
    """Path of a file in ../shared/data; skips where it is absent (a user's clone), unless CI
    (TERRAIN_SKELETON_REQUIRE_DATA=1) demands it, where absence is an error."""
    path = os.path.join(SHARED, *parts)
    if not os.path.exists(path):
        if os.environ.get("TERRAIN_SKELETON_REQUIRE_DATA"):
            pytest.fail(f"shared data file missing: {path}")
        pytest.skip(f"shared data not available: {path}")
    return path
