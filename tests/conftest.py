"""Shared fixtures: the lab worlds and seeded generators."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from mdpkit import worlds  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
#: ``shared/`` sits beside the repository (CI clones it next to its copy of shared/).
SHARED = REPO.parent / "shared"
POMDP_DATA = SHARED / "data" / "pomdp"


@pytest.fixture(params=worlds.LAB_WORLDS)
def lab_world(request):
    """Each of the four lab worlds, by name and model."""
    return request.param, worlds.lab(request.param)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def pomdp_data() -> Path:
    if not POMDP_DATA.is_dir():
        pytest.skip(f"shared POMDP data folder not found at {POMDP_DATA}")
    return POMDP_DATA
