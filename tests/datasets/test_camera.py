import cv2
import numpy as np

from gripflow.datasets import CameraModel, load_card


def _camera():
    return CameraModel.from_spec(load_card("calibration").camera)


def test_project_matches_opencv():
    cam = _camera()
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 0.22, 50), rng.uniform(0, 0.16, 50), rng.uniform(0, 0.01, 50)])
    ours = cam.project(pts)
    rel = pts - np.asarray(cam.position_m)
    ref, _ = cv2.projectPoints(rel, np.zeros(3), np.zeros(3), cam.K, np.asarray(cam.distortion))
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-6)


def test_enclosure_is_inside_the_image_and_distortion_is_strong():
    cam = _camera()
    corners = cam.project([[0, 0], [0.22, 0], [0.22, 0.16], [0, 0.16]])
    assert np.all(corners >= 0) and np.all(corners[:, 0] < 640) and np.all(corners[:, 1] < 480)
    # a homography fitted to the corners must miss the edge midpoints by pixels
    h, _ = cv2.findHomography(np.array([[0, 0], [0.22, 0], [0.22, 0.16], [0, 0.16]]), corners)
    mids = np.array([[0.11, 0.0], [0.22, 0.08], [0.11, 0.16], [0.0, 0.08]])
    pred = cv2.perspectiveTransform(mids[None], h)[0]
    assert np.abs(pred - cam.project(mids)).max() > 5.0


def test_dict_round_trip():
    cam = _camera()
    assert CameraModel.from_dict(cam.to_dict()) == cam


def test_two_d_points_lie_on_the_plate():
    cam = _camera()
    np.testing.assert_allclose(cam.project([[0.05, 0.05]]), cam.project([[0.05, 0.05, 0.0]]))
