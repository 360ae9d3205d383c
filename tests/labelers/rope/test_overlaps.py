"""Stretches of a rope that overlap in the image: crossings too shallow to merge into one junction,
strands lying side by side, and strands lying one on the other (issue 17, crossings from a single frame)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from gripflow.datasets.geometry import polyline_length, resample_polyline
from gripflow.labelers.rope.nodes import mask_to_nodes

from .shapes import drawn_mask, square_loop_graph


def _draw(centre: np.ndarray, width: int) -> np.ndarray:
    return drawn_mask(centre, width, shape=(320, 420))


def _seg(p, q, n=30):
    return np.column_stack([np.linspace(p[0], q[0], n), np.linspace(p[1], q[1], n)])


def _arc(c, r, a0, a1, n=40):
    t = np.linspace(a0, a1, n)
    return np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])


def _shallow_crossing(width: float, angle_deg: float = 14.0) -> np.ndarray:
    """An alpha loop whose crossing is so shallow that the overlap runs about six widths."""
    a, half = np.radians(angle_deg / 2), 140.0
    s1 = _seg((200 - half * np.cos(a), 120 - half * np.sin(a)), (200 + half * np.cos(a), 120 + half * np.sin(a)))
    loop = _arc((s1[-1, 0] + 5, 120), half * np.sin(a), np.pi / 2, -np.pi / 2)
    s2 = _seg(loop[-1], (200 - half * np.cos(a), 120 + half * np.sin(a)))
    return np.vstack([s1, loop[1:], s2[1:]])


def _side_by_side(width: float) -> np.ndarray:
    """Along a row, round a loop, and back along the same row one width further down, touching."""
    s1 = _seg((40, 100), (260, 100))
    right = _arc((260, 140 + width / 2), 40 + width / 2, -np.pi / 2, np.pi / 2)
    back = _seg((260, 180 + width), (80, 180 + width))
    left = _arc((80, 140 + width), 40, np.pi / 2, 3 * np.pi / 2)
    s2 = _seg((80, 100 + width), (220, 100 + width))
    away = _arc((220, 125 + width), 25, -np.pi / 2, 0.3)
    return np.vstack([s1, right[1:], back[1:], left[1:], s2[1:], away[1:]])


def _band(centre):
    length = polyline_length(centre)
    return 0.95 * length, 1.05 * length


@pytest.mark.parametrize("width", [6, 10, 16])
def test_a_shallow_crossing_is_walked_through_once_along_each_strand(width):
    centre = _shallow_crossing(width)
    mask = _draw(centre, width)
    plain = mask_to_nodes(mask, 24, tip_px=tuple(centre[0]))  # no length: still read from the width profile
    res = mask_to_nodes(mask, 24, tip_px=tuple(centre[0]), length_band_px=_band(centre))
    for r in (plain, res):
        assert r.ok, r.reason
        err = np.linalg.norm(r.nodes_px - resample_polyline(centre, 24), axis=1)
        assert err.mean() < 1.2 and err.max() < 3.5, err.round(1)


@pytest.mark.parametrize("width", [6, 10, 16])
def test_strands_side_by_side_each_keep_their_side(width):
    centre = _side_by_side(width)
    res = mask_to_nodes(_draw(centre, width), 24, tip_px=tuple(centre[0]), length_band_px=_band(centre))
    assert res.ok, res.reason
    # the traced line lies on the rope all the way (each strand on its own side of the touching stretch)
    gap, _ = cKDTree(resample_polyline(centre, 4000)).query(res.path_px)
    p95 = np.percentile(gap, 95)
    assert p95 < 0.2 * width + 0.5 and gap.max() < 0.5 * width + 1.5, (p95, gap.max())
    assert res.length_px == pytest.approx(polyline_length(centre), rel=0.03)
    # and in the right order: the first strand's nodes run along the top row, the last ones along the lower
    nodes = resample_polyline(centre, 24)
    assert np.linalg.norm(res.nodes_px[:5] - nodes[:5], axis=1).max() < 0.3 * width + 1.0


def _stacked(width: float) -> np.ndarray:
    """Along a row, round a loop, and back along the same stretch on top of itself, then away below."""
    come = _seg((40, 60), (100, 150))
    s1 = _seg((100, 150), (250, 150))
    out = _seg((250, 150), (300, 110))
    loop = _arc((300, 150), 40, -np.pi / 2, np.pi / 2)  # round to the right and back below the row
    back = _seg((300, 190), (250, 150))
    s2 = _seg((250, 150), (100, 150))
    go = _seg((100, 150), (40, 240))
    return np.vstack([come, s1[1:], out[1:], loop[1:], back[1:], s2[1:], go[1:]])


def test_strands_lying_one_on_the_other_are_flagged_unless_the_last_label_says_which_way():
    width = 8
    centre = _stacked(width)
    mask = _draw(centre, width)
    truth = resample_polyline(centre, 24)
    alone = mask_to_nodes(mask, 24, tip_px=tuple(centre[0]), length_band_px=_band(centre))
    assert not alone.ok and "ambiguous overlap" in alone.reason and np.isnan(alone.nodes_px).all()
    # the last passing label (a frame ago, the rope has hardly moved) tells the two readings apart
    followed = mask_to_nodes(mask, 24, tip_px=tuple(centre[0]), length_band_px=_band(centre),
                             prior_px=truth + 1.5)
    assert followed.ok, followed.reason
    assert np.linalg.norm(followed.nodes_px - truth, axis=1).mean() < 2.0
    # a last label that fits neither reading better leaves the frame flagged
    far = mask_to_nodes(mask, 24, tip_px=tuple(centre[0]), length_band_px=_band(centre),
                        prior_px=np.tile(truth.mean(axis=0), (24, 1)))
    assert not far.ok and "ambiguous overlap" in far.reason


def test_the_last_passing_label_picks_the_way_round_an_ambiguous_crossing():
    from gripflow.labelers.rope.kernels import resample
    from gripflow.labelers.rope.trace import trace_path

    start = np.array([50.0, 10.0])
    g, ways = square_loop_graph()
    path, reason = trace_path(g, width_px=4.0, start_rc=start)
    assert "ambiguous crossing" in reason and len(path) == 0
    for way in ways:
        prior = resample(np.ascontiguousarray(way), 16) + 0.7  # a frame ago, a little off
        g, _ = square_loop_graph()
        path, reason = trace_path(g, width_px=4.0, start_rc=start, prior_rc=prior)
        assert reason == "" and len(path)
        nodes = resample(np.ascontiguousarray(path, dtype=np.float64), 16)
        assert np.linalg.norm(nodes - resample(np.ascontiguousarray(way), 16), axis=1).max() < 3.0
    # a label that fits both ways alike (or neither) leaves the frame flagged
    g, _ = square_loop_graph()
    path, reason = trace_path(g, width_px=4.0, start_rc=start, prior_rc=np.tile([65.0, 65.0], (16, 1)))
    assert "ambiguous crossing" in reason and "fits no one pairing" in reason and len(path) == 0
