"""Shared fixtures: small cards that keep episodes short."""

from __future__ import annotations

import pytest

from gripflow.datasets import load_card

SMALL = {"episode.waypoints_min": 3, "episode.waypoints_max": 5, "episode.grasp_waypoints_min": 1,
         "episode.grasp_waypoints_max": 2}

#: a card's [top_camera] table: a 320 x 240 colour camera 0.40 m above the plate, looking down
TOP_CAMERA_TOML = """
[top_camera]
width_px = 320
height_px = 240
fx_px = 300.0
fy_px = 300.0
cx_px = 160.0
cy_px = 120.0
distortion = [0.0, 0.0, 0.0, 0.0, 0.0]
position_m = [0.11, 0.08, 0.40]
rotation_rpy_rad = [3.14159265, 0.0, 0.0]
jpeg_quality = 85
"""


@pytest.fixture(scope="session")
def small_rope_card():
    """rope-standard with 3-5 waypoints per episode (~40 frames)."""
    return load_card("rope-standard", overrides=SMALL)


@pytest.fixture(scope="session")
def small_calibration_card():
    return load_card("calibration", overrides={"calibration.grid_nx": 6, "calibration.grid_ny": 4})


@pytest.fixture(scope="session")
def label_raw(tmp_path_factory):
    """A calibration (calib.json) and two short rope-thin episodes (raw/), shared by the label, loader and view tests."""
    from gripflow.collectors.run import collect
    from gripflow.labelers.calibration.calibrate import calibrate_directory

    base = tmp_path_factory.mktemp("label")
    cal = load_card("calibration", overrides={"calibration.grid_nx": 18, "calibration.grid_ny": 13})
    collect(cal, base / "calib", episodes=1)
    calibrate_directory(base / "calib").save(base / "calib.json")
    rope = load_card("rope-thin", overrides={"episode.waypoints_min": 4, "episode.waypoints_max": 5,
                                             "episode.grasp_waypoints_min": 1, "episode.grasp_waypoints_max": 2})
    collect(rope, base / "raw", episodes=2, seed=4)
    return base


@pytest.fixture(scope="session")
def label_dataset(label_raw):
    """(dataset root, LabelSummary) of ``label_raw`` labelled into a LeRobot v3.0 dataset."""
    from gripflow.labelers.run import label_directory

    out = label_raw / "ds"
    summary = label_directory(label_raw / "raw", label_raw / "calib.json", out)
    return out, summary


PUSH_SHORT = {"pushes.pushes_min": 3, "pushes.pushes_max": 3, "pushes.speed_m_s": [0.03, 0.05]}


@pytest.fixture(scope="session")
def push_raw(label_raw):
    """Short episodes of the three push cards (``<card>/``, one each; push-t two), beside ``label_raw``'s calibration."""
    from gripflow.collectors.run import collect

    base = label_raw / "push"
    for name, n in (("push-cube", 1), ("push-cylinder", 1), ("push-t", 2)):
        collect(load_card(name, overrides=PUSH_SHORT), base / name, episodes=n, seed=2)
    return base


@pytest.fixture(scope="session")
def push_dataset(push_raw, label_raw):
    """(dataset root, LabelSummary) of the push-t episodes labelled into a LeRobot v3.0 dataset."""
    from gripflow.labelers.run import label_directory

    out = push_raw / "push-t-ds"
    return out, label_directory(push_raw / "push-t", label_raw / "calib.json", out)
