"""Shared test fixtures. Real components everywhere: MuJoCo, the sentence encoder, franky-sim."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

REPO_ROOT = Path(__file__).resolve().parents[1]
LILA_DIR = Path(os.environ.get("LILAC_LILA_DIR", REPO_ROOT.parent / "shared" / "data" / "lila"))


@pytest.fixture(scope="session")
def lila_dir() -> Path:
    """The public LILA dataset (../shared/data/lila, or $LILAC_LILA_DIR); skips when absent."""
    if not (LILA_DIR / "lila-demonstrations-mturk").is_dir():
        pytest.skip(f"the public LILA dataset is not at {LILA_DIR} (set LILAC_LILA_DIR to its folder)")
    return LILA_DIR
