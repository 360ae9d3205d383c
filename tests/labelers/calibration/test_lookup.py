"""Red-cube calibration against the true camera model."""

import cv2
import numpy as np
import pytest

from gripflow.collectors.run import collect
from gripflow.datasets import CameraModel, load_card
from gripflow.labelers import CalibrationError, build_calibration, find_cube, load_calibration
from gripflow.labelers.calibration.calibrate import calibrate_directory


@pytest.fixture(scope="module")
def calib_run(tmp_path_factory):
    card = load_card("calibration", overrides={"calibration.grid_nx": 18, "calibration.grid_ny": 13})
    out = tmp_path_factory.mktemp("calib")
    collect(card, out, episodes=1, seed=0)
    return card, out, calibrate_directory(out)


def test_lookup_tables_match_the_true_camera(calib_run):
    card, _, calib = calib_run
    cam = CameraModel.from_spec(card.camera)
    rng = np.random.default_rng(1)
    px, world = calib.points
    lo, hi = world.min(0) + 0.002, world.max(0) - 0.002
    xy = rng.uniform(lo, hi, (400, 2))
    uv = cam.project(xy)
    back = calib.pixel_to_world(uv)
    assert back.n_outside == 0
    err_mm = np.linalg.norm(np.asarray(back) - xy, axis=1) * 1e3
    assert np.sqrt(np.mean(err_mm ** 2)) < 0.3
    fwd = calib.world_to_pixel(xy)
    assert fwd.n_outside == 0 and np.abs(np.asarray(fwd) - uv).max() < 1.0
    hom_mm = np.linalg.norm(calib.homography_pixel_to_world(uv) - xy, axis=1) * 1e3
    assert np.sqrt(np.mean(hom_mm ** 2)) > 3 * np.sqrt(np.mean(err_mm ** 2))


def test_the_accepted_points_are_the_grids_finite_cells_computed_once_and_read_only(calib_run):
    _, _, calib = calib_run
    px, world = calib.points
    finite = np.isfinite(calib.grid_px.reshape(-1, 2)).all(axis=1)
    gx, gy = np.meshgrid(calib.grid_x_m, calib.grid_y_m)
    np.testing.assert_array_equal(px, calib.grid_px.reshape(-1, 2)[finite])
    np.testing.assert_array_equal(world, np.column_stack([gx.ravel(), gy.ravel()])[finite])
    assert calib.points[0] is px  # every lookup past the region reads them: not rebuilt each time
    with pytest.raises(ValueError):  # shared: nobody may change them under the lookups
        px[0, 0] = 0.0


def test_bounded_extrapolation_is_close_counted_and_stops(calib_run):
    card, _, calib = calib_run
    cam = CameraModel.from_spec(card.camera)
    _, world = calib.points
    lo, hi = world.min(0), world.max(0)
    step_m = float(np.diff(np.unique(world[:, 0]))[0])
    # a row of points one grid spacing beyond the grid's lower y edge, where the rope can lie along a wall
    xs = np.linspace(lo[0] + 0.01, hi[0] - 0.01, 25)
    near = np.c_[xs, np.full(len(xs), lo[1] - step_m)]
    uv = cam.project(near)
    assert calib.pixel_to_world(uv).n_outside == len(xs)  # without asking: NaN, counted
    look = calib.pixel_to_world(uv, extrapolate_px=2 * calib.spacing_px)
    assert look.n_extrapolated == len(xs) and look.n_outside == 0
    err_mm = np.linalg.norm(np.asarray(look) - near, axis=1) * 1e3
    assert err_mm.max() < 0.5
    far = cam.project(np.c_[xs[:3], np.full(3, lo[1] - 6 * step_m)])
    far_look = calib.pixel_to_world(far, extrapolate_px=2 * calib.spacing_px)
    assert far_look.n_outside == 3 and far_look.n_extrapolated == 0


def test_outside_the_calibrated_region_is_nan_and_counted(calib_run):
    _, _, calib = calib_run
    got = calib.pixel_to_world([[2.0, 2.0], [320.0, 240.0], [639.0, 479.0]])
    assert got.n_outside == 2
    assert np.isnan(got.values[0]).all() and np.isfinite(got.values[1]).all()
    assert calib.world_to_pixel([[-0.05, 0.08]]).n_outside == 1


def test_residuals_and_coverage_are_recorded(calib_run, tmp_path):
    _, _, calib = calib_run
    r = calib.residuals
    assert r["points"] == 18 * 13 and r["accepted_share"] == 1.0
    assert r["loo_mm_rms"] < 0.5 and r["loo_px_rms"] < 1.5 and r["homography_mm_rms"] > r["loo_mm_rms"]
    path = calib.save(tmp_path / "calib.json")
    again = load_calibration(path)
    np.testing.assert_array_equal(again.grid_px, calib.grid_px)
    np.testing.assert_allclose(np.asarray(again.pixel_to_world([[320, 240]])), np.asarray(calib.pixel_to_world([[320, 240]])))


def test_missing_cut_and_ambiguous_cubes_are_rejected_with_reasons():
    img = np.full((480, 640, 3), 40, np.uint8)
    assert find_cube(img).reason.startswith("cube not found")
    cv2.rectangle(img, (100, 100), (130, 130), (30, 30, 210), -1)
    one = find_cube(img)
    assert one.ok and one.centroid_px == pytest.approx((115.0, 115.0), abs=0.05)
    cv2.rectangle(img, (300, 300), (330, 330), (30, 30, 210), -1)
    assert "ambiguous" in find_cube(img).reason
    edge = np.full((480, 640, 3), 40, np.uint8)
    cv2.rectangle(edge, (0, 200), (25, 230), (30, 30, 210), -1)
    assert "border" in find_cube(edge).reason


def test_too_few_points_is_refused_with_the_count():
    cmd = np.array([[x, y] for x in (0.0, 0.1) for y in (0.0, 0.1)])
    with pytest.raises(CalibrationError, match="only 4 of 4 calibration points"):
        build_calibration(cmd, cmd * 1000)


def test_a_rope_run_is_not_a_calibration(tmp_path, small_rope_card):
    collect(small_rope_card, tmp_path, episodes=1)
    with pytest.raises(CalibrationError, match="not a calibration run"):
        calibrate_directory(tmp_path)


def test_non_finite_queries_are_nan_not_a_hang(calib_run):
    _, _, calib = calib_run
    got = calib.pixel_to_world([[np.nan, 10.0], [320.0, 240.0], [np.inf, np.inf]])
    assert got.n_outside == 2 and np.isfinite(got.values[1]).all()
    assert calib.world_to_pixel([[np.nan, 0.08]]).n_outside == 1
