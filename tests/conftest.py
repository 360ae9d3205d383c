"""Shared fixtures: small cards that keep episodes short."""

from __future__ import annotations

import pytest

from gripflow.datasets import load_card

SMALL = {"episode.waypoints_min": 3, "episode.waypoints_max": 5, "episode.grasp_waypoints_min": 1,
         "episode.grasp_waypoints_max": 2}


@pytest.fixture(scope="session")
def small_rope_card():
    """rope-standard with 3-5 waypoints per episode (~40 frames)."""
    return load_card("rope-standard", overrides=SMALL)


@pytest.fixture(scope="session")
def small_calibration_card():
    return load_card("calibration", overrides={"calibration.grid_nx": 6, "calibration.grid_ny": 4})
