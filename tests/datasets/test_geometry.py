import numpy as np
import pytest

from gripflow.datasets.geometry import polyline_length, resample_polyline


def test_even_spacing_along_a_bent_line():
    pts = resample_polyline([[0, 0], [3, 0], [3, 4]], 8)
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert polyline_length(pts) == pytest.approx(7.0, rel=0.02)
    # chords cut the corner a little; everywhere else the spacing is exactly 1
    assert np.allclose(np.delete(gaps, np.argmin(gaps)), 1.0)


def test_ends_are_kept():
    pts = resample_polyline([[1, 2, 3], [4, 6, 3]], 4)
    np.testing.assert_allclose(pts[[0, -1]], [[1, 2, 3], [4, 6, 3]])


def test_bad_arguments():
    with pytest.raises(ValueError, match="n must be"):
        resample_polyline([[0, 0], [1, 1]], 1)
    with pytest.raises(ValueError, match="points must be"):
        resample_polyline([[0, 0]], 5)
