"""Cameras beyond the base camera: a top colour camera and an overhead depth camera, recorded and read back."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.collectors.record import record_episode
from gripflow.collectors.rope.workcell import RopeWorkcell
from gripflow.datasets import CameraModel, load_card, open_episode
from gripflow.errors import CardError
from tests.conftest import SMALL, TOP_CAMERA_TOML

OVERHEAD = 'extends = "rope-standard"\n' + TOP_CAMERA_TOML + """
[depth_camera]
width_px = 160
height_px = 120
fx_px = 150.0
fy_px = 150.0
cx_px = 80.0
cy_px = 60.0
distortion = [0.0, 0.0, 0.0, 0.0, 0.0]
position_m = [0.11, 0.08, 0.40]
rotation_rpy_rad = [3.14159265, 0.0, 0.0]
"""


@pytest.fixture(scope="module")
def overhead(tmp_path_factory):
    d = tmp_path_factory.mktemp("cams")
    (d / "overhead.toml").write_text(OVERHEAD)
    card = load_card(d / "overhead.toml", overrides=SMALL)
    path = record_episode(RopeWorkcell(card, 2, 0), d / "ep.mcap", seed=2).path
    return card, d, path


def test_a_turned_camera_projects_and_measures_depth():
    cam = CameraModel(320, 240, 300.0, 300.0, 160.0, 120.0, (0.0,) * 5, (0.1, 0.1, 0.4), (np.pi, 0.0, 0.0))
    px = cam.project([[0.1, 0.1, 0.0], [0.11, 0.1, 0.0], [0.1, 0.11, 0.0]])
    np.testing.assert_allclose(px, [[160, 120], [167.5, 120], [160, 112.5]], atol=1e-9)  # v grows towards -y
    assert cam.depth_m([[0.1, 0.1, 0.0]])[0] == pytest.approx(0.4)
    pts = np.array([[0.05, 0.12, 0.01], [0.15, 0.03, 0.0]])
    np.testing.assert_allclose(cam.unproject(cam.project(pts), cam.depth_m(pts)), pts, atol=1e-9)
    assert CameraModel.from_dict(cam.to_dict()) == cam


def test_the_base_camera_is_unchanged_by_the_other_cameras(overhead, tmp_path):
    card, _, path = overhead
    plain = load_card("rope-standard", overrides=SMALL)
    record_episode(RopeWorkcell(plain, 2, 0), tmp_path / "plain.mcap", seed=2)
    with open_episode(path) as a, open_episode(tmp_path / "plain.mcap") as b:
        fa, fb = list(a.frames()), list(b.frames())
        assert len(fa) == len(fb) > 5
        assert all(x.image.data == y.image.data and x.sim.keys() == y.sim.keys() for x, y in zip(fa, fb))
        assert all(not y.images for y in fb) and b.header.cameras == {}


def test_top_and_depth_images_are_recorded_on_their_topics_and_read_back(overhead):
    card, _, path = overhead
    with open_episode(path) as ep:
        assert "/camera/top/image" in ep.topics and "/camera/depth/image" in ep.topics
        depth_cam = ep.header.cameras["depth"]
        assert set(ep.header.cameras) == {"top", "depth"} and depth_cam.rotated
        for frame in list(ep.frames())[::6]:
            top = frame.images["top"].decode()
            assert top.shape == (240, 320, 3) and top.std() > 3
            depth = frame.images["depth"]
            assert depth.format == "raw" and depth.encoding == "16UC1"
            mm = depth.decode()
            assert mm.shape == (120, 160) and mm.dtype == np.uint16
            # the plate is 400 mm away; the rope's top (7 mm above it) is nearer, where its nodes are
            assert abs(np.median(mm) - 400) <= 2
            nodes = frame.sim["rope/nodes_m"]
            uv = np.rint(depth_cam.project(nodes[:, :2])).astype(int)
            inside = (uv[:, 0] >= 0) & (uv[:, 0] < 160) & (uv[:, 1] >= 0) & (uv[:, 1] < 120)
            seen = mm[uv[inside, 1], uv[inside, 0]].astype(float)
            assert np.median(seen) == pytest.approx(400 - 2 * card.rope.radius_m * 1000, abs=2.0)


def test_a_camera_over_the_plate_must_look_down(tmp_path):
    bad = OVERHEAD.replace("rotation_rpy_rad = [3.14159265, 0.0, 0.0]\njpeg_quality", "jpeg_quality")
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(CardError, match="top_camera.rotation_rpy_rad: the camera must look down"):
        load_card(tmp_path / "bad.toml")


def test_the_viewer_shows_the_other_cameras(overhead, tmp_path):
    from gripflow.viz.rerun_view import view

    _, _, path = overhead
    s = view(path, save=str(tmp_path / "ep.rrd"))
    assert {"cameras/top", "cameras/depth", "image"} <= set(s.entities)
    assert (tmp_path / "ep.rrd").stat().st_size > 10_000
