"""Shared fixtures: the real walking recordings in ../shared/data (never copied into the repo)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
WALKING_DIR = Path(os.environ.get("NCD_WALKING_DIR", REPO.parent / "shared" / "data" / "walking"))


@pytest.fixture(scope="session")
def walking_dir() -> Path:
    """The dev walking CSVs; in CI their absence is a failure, elsewhere a skip."""
    if not (WALKING_DIR / "moore2015_s15_pre.csv").is_file():
        message = f"walking data not found in {WALKING_DIR} (set NCD_WALKING_DIR)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    return WALKING_DIR
