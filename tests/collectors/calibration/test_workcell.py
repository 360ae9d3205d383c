import cv2
import numpy as np

from gripflow.collectors.calibration.workcell import CalibrationWorkcell, grid_points


def test_grid_covers_the_workspace_once(small_calibration_card):
    xy, index = grid_points(small_calibration_card)
    assert len(xy) == 6 * 4 and len({tuple(i) for i in index.tolist()}) == 24
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    assert steps.max() < 0.05  # a serpentine: no long jumps between rows


def test_true_centroid_is_the_centroid_of_the_red_cube(small_calibration_card):
    with CalibrationWorkcell(small_calibration_card, 0, 0) as wc:
        frames = list(wc.frames())
    assert len(frames) == 24
    for f in frames[::5]:
        hsv = cv2.cvtColor(f.image_bgr, cv2.COLOR_BGR2HSV)
        red = ((hsv[..., 0] < 10) | (hsv[..., 0] > 170)) & (hsv[..., 1] > 120) & (hsv[..., 2] > 80)
        m = cv2.moments(red.astype(np.uint8))
        found = np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])
        np.testing.assert_allclose(found, f.sim["cube/centroid_px"], atol=0.35)
        np.testing.assert_allclose(f.sim["cube/position_m"][:2], [f.command.x_m, f.command.y_m])
