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


@pytest.fixture(scope="session")
def dev_recordings(walking_dir: Path):
    """The two dev recordings (pre, post) as Recordings, read once per test session."""
    from ncd_ros.data.bag_io import load_recording

    return (load_recording(walking_dir / "moore2015_s15_pre.csv"),
            load_recording(walking_dir / "moore2015_s15_post.csv"))


@pytest.fixture(scope="session")
def dev_model_path(dev_recordings, tmp_path_factory) -> Path:
    """A model trained by the default search on Protocol A's window ([5, 25) s of pre), saved once per session."""
    from ncd_ros.gait.training import GaitNCD

    path = tmp_path_factory.mktemp("models") / "pre_5_25.npz"
    GaitNCD().fit(dev_recordings[0].window(5, 20)).model_.save(path)
    return path


@pytest.fixture(scope="session")
def dev_model(dev_model_path):
    from ncd_ros.gait.model import GaitModel

    return GaitModel.load(dev_model_path)
