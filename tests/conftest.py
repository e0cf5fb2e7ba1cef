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
