"""Following a rope's centreline from one frame to the next (synthetic masks with known centrelines)."""

import cv2
import numpy as np

from gripflow.datasets.geometry import polyline_length, resample_polyline
from gripflow.labelers.rope.nodes import RopeParams, label_frame
from gripflow.labelers.rope.track import track_path

from .shapes import capsule_mask


def _capsules(centre: np.ndarray, radius: float) -> np.ndarray:
    """uint8 mask of a rope whose ends lie exactly on the centreline's ends."""
    return capsule_mask(centre, radius, ends_on_centreline=True).astype(np.uint8)


def _dense(centre):
    return resample_polyline(centre, int(polyline_length(centre)) + 1)


def _loop(shift=(0.0, 0.0), n=120):
    """A rope that crosses itself once (a loop), tip at the start."""
    t = np.linspace(-4.0, 4.0, n)  # a prolate cycloid: one loop, crossing at about 80 degrees
    return np.column_stack([320 + 35 * t - 90 * np.sin(t), 260 - 90 * np.cos(t)]) + shift


def _mean_error(uv, truth):
    """Mean distance of 16 nodes (or a dense path's) to the truth's, in the truth's order."""
    nodes = uv if len(uv) == 16 else resample_polyline(uv, 16)
    return float(np.linalg.norm(nodes - resample_polyline(truth, 16), axis=1).mean())


def test_a_moved_rope_is_followed_through_its_crossing_in_the_same_order():
    before, after = _loop(), _loop(shift=(3.0, -2.0)) + np.linspace(0, 1, 120)[:, None] * [0.0, 4.0]
    uv, width, reason = track_path(_capsules(after, 7.0), _dense(before), 14.0)
    assert reason == "" and uv is not None
    assert abs(width - 14.0) < 1.0
    assert _mean_error(uv, after) < 0.5  # node 0 stays the tip; the loop is not short-cut at the crossing
    assert abs(polyline_length(uv) - polyline_length(after)) < 2.0


def test_the_ends_follow_a_rope_pulled_along_itself():
    line = np.column_stack([np.linspace(150, 450, 20), np.full(20, 240.0)])
    pulled = line + [12.0, 0.0]  # the tip end draws back off the old path, the far end runs past it
    uv, _, reason = track_path(_capsules(pulled, 6.0), _dense(line), 12.0)
    assert reason == ""
    assert np.linalg.norm(uv[0] - pulled[0]) < 0.7 and np.linalg.norm(uv[-1] - pulled[-1]) < 0.7


def test_too_large_a_move_or_a_changed_shape_is_refused():
    before = _loop()
    uv, _, reason = track_path(_capsules(_loop(shift=(0.0, 12.0)), 7.0), _dense(before), 14.0)
    assert uv is None and reason  # more than half a width across the rope: not a small step
    other = np.column_stack([np.linspace(150, 450, 30), 240 + 60 * np.sin(np.linspace(0, 3, 30))])
    mask = np.maximum(_capsules(before, 7.0), _capsules(other, 7.0))  # a second rope on the plate
    uv, _, reason = track_path(mask, _dense(before), 14.0)
    assert uv is None and "away from the followed centreline" in reason


def _photo(centre, tape=True):
    img = np.full((480, 640, 3), 50, np.uint8)
    mask = _capsules(centre, 7.0) > 0
    img[mask] = (150, 190, 215)
    if tape:
        head = _capsules(centre[:4], 7.0) > 0
        img[head & mask] = (36, 32, 205)
    return cv2.GaussianBlur(img, (3, 3), 0)


def test_label_frame_follows_the_previous_label_and_keeps_the_order_without_the_tape():
    params = RopeParams(min_ropeness=200, n_nodes=16)
    first = label_frame(_photo(_loop()), params)
    assert first.ok and first.path_px is not None  # a passing label carries its centreline on
    moved = _loop(shift=(2.0, 1.0))
    second = label_frame(_photo(moved, tape=False), params, prev=first)
    assert not second.ok and "no visible tip" in second.reason
    assert _mean_error(second.nodes_px, moved) < 0.5  # still from the tip end
