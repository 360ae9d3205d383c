"""Finding the red cube: its centroid where the workcell drew it, and a reason when there is none to accept."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.labelers.calibration.cube import find_cube


def test_the_cube_found_in_the_calibration_workcells_frames_is_at_its_true_centroid(small_calibration_card):
    from gripflow.collectors.calibration.workcell import CalibrationWorkcell

    errors = []
    with CalibrationWorkcell(small_calibration_card, 0, 0) as wc:
        for f in wc.frames():
            d = find_cube(f.image_bgr)
            assert d.ok, d.reason
            errors.append(np.hypot(*(np.array(d.centroid_px) - f.sim["cube/centroid_px"])))
    assert len(errors) == 24 and max(errors) < 0.5


@pytest.mark.parametrize("draw, reason", [
    (lambda img: None, "not found"),
    (lambda img: img.__setitem__((slice(0, 30), slice(0, 30)), (30, 30, 210)), "cut by the image border"),
    (lambda img: img.__setitem__((slice(100, 103), slice(100, 103)), (30, 30, 210)), "not found"),
    (lambda img: [img.__setitem__((slice(50, 70), slice(x, x + 20)), (30, 30, 210)) for x in (50, 150)],
     "ambiguous: 2 red blobs"),
    (lambda img: img.__setitem__((slice(10, 230), slice(10, 310)), (30, 30, 210)), "too large"),
])
def test_no_acceptable_cube_gives_a_reason(draw, reason):
    img = np.full((240, 320, 3), 60, np.uint8)
    draw(img)
    d = find_cube(img)
    assert not d.ok and d.centroid_px is None and reason in d.reason
