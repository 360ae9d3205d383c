"""The calibration file: write then read, exact; every problem of a bad one named at once."""

import json

import numpy as np
import pytest

from gripflow.datasets.calibration_file import CalibrationGrid, read_calibration, write_calibration
from gripflow.errors import CalibrationError


def _grid() -> CalibrationGrid:
    gx, gy = np.linspace(0.02, 0.2, 6), np.linspace(0.02, 0.14, 4)
    u, v = np.meshgrid(100 + 2000 * gx, 50 + 2000 * gy)
    px = np.stack([u, v], -1)
    px[1, 2] = np.nan  # a rejected point
    return CalibrationGrid(gx, gy, px, np.eye(3) * 1e-3, {"loo_mm_rms": 0.1}, ((3, "cube cut by the border"),), "x")


def test_write_then_read_is_exact(tmp_path):
    g = _grid()
    back = read_calibration(write_calibration(tmp_path / "c.json", g))
    for name in ("grid_x_m", "grid_y_m", "grid_px", "homography"):
        np.testing.assert_array_equal(getattr(back, name), getattr(g, name))
    assert back.residuals == g.residuals and back.rejected == g.rejected and back.source == "x"
    # world -> pixel over the grid: exact at the grid points, bilinear between, NaN outside
    np.testing.assert_allclose(back.grid_to_pixel([[0.02, 0.02]]), [[140.0, 90.0]])
    np.testing.assert_allclose(back.grid_to_pixel([[0.029, 0.05]]), [[158.0, 150.0]])
    assert np.isnan(back.grid_to_pixel([[0.5, 0.05], [np.nan, 0.1]])).all()


def test_every_problem_is_named_at_once(tmp_path):
    path = write_calibration(tmp_path / "c.json", _grid())
    d = json.loads(path.read_text())
    d["grid_x_m"] = d["grid_x_m"][::-1]
    d["homography"] = [[1, 0], [0, 1]]
    d["rejected"] = "none"
    path.write_text(json.dumps(d))
    with pytest.raises(CalibrationError) as info:
        read_calibration(path)
    message = str(info.value)
    assert message.startswith(f"{path}: not a usable gripflow calibration file")
    for part in ("grid_x_m: coordinates must increase", "homography: expected a 3 x 3", "rejected: expected"):
        assert part in message
    assert "\n" not in message
