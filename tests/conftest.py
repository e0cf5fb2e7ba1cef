"""Shared fixtures. The ICT-FaceKit extract lives outside the repository, in
``../shared/data/ict-facekit`` (or wherever ``FACEGEO_ICT_MODEL`` points); tests
that need it skip cleanly when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ICT_MODEL = Path(os.environ.get(
    "FACEGEO_ICT_MODEL", REPO.parent / "shared" / "data" / "ict-facekit" / "ict_face_region.npz"))


@pytest.fixture(scope="session")
def ict_model_path() -> Path:
    """Path of the ICT-FaceKit face-region extract; skips the test when absent."""
    if not ICT_MODEL.is_file():
        pytest.skip(f"ICT-FaceKit extract not found at {ICT_MODEL}")
    return ICT_MODEL


#: Test files that run the workflow for real (FACEGEO_SLOW=1), the longest first. With
#: pytest-xdist (``-n``, the default in pyproject.toml) each file goes to one worker
#: (``--dist loadfile``: a file's module fixtures, such as the shared smoke run, are made once)
#: in collection order, so these start first and the short files fill the other workers.
LONG_FILES = ("test_workflow.py", "test_workflow_folder.py", "test_workflow_cluster.py",
              "test_workflow_hostile.py", "test_refine.py", "test_workflow_dryrun.py",
              "test_batch.py")
#: At most this many workers for ``-n auto``: each real workflow run uses two cores.
MAX_WORKERS = 4


def pytest_collection_modifyitems(config, items):
    rank = {name: k for k, name in enumerate(LONG_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: file order kept


def pytest_xdist_auto_num_workers(config):
    """A worker a core, at most `MAX_WORKERS` (one more than the cores was slower on 2 cores:
    the whole CI 25 min instead of 22.5)."""
    return max(1, min(MAX_WORKERS, len(os.sched_getaffinity(0))))
