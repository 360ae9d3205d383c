"""A rope's end touching another stretch of it, and strands that touch without crossing (issue 17: crossings
from a single frame). Masks are drawn from known centrelines."""

import numpy as np
import pytest

from gripflow.datasets.geometry import polyline_length, resample_polyline
from gripflow.labelers.rope.nodes import mask_to_nodes
from gripflow.labelers.rope.overlaps import overlap_kind
from gripflow.labelers.rope.touching import carry_touching_ends

from .shapes import drawn_mask


def _seg(p, q, n=40):
    return np.column_stack([np.linspace(p[0], q[0], n), np.linspace(p[1], q[1], n)])


def _arc(c, r, a0, a1, n=80):
    t = np.linspace(a0, a1, n)
    return np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])


def _six(width: float) -> np.ndarray:
    """A '6': down a straight stem, round a loop, and back to butt, square on, against the stem's side."""
    stem = _seg((150, 40), (150, 260))
    loop = _arc((220, 260), 70, np.pi, -np.pi / 2)  # down, right, up: along the top heading left
    back = _seg((220, 190), (150 + width / 2 + 1, 190), 20)
    return np.vstack([stem, loop[1:], back[1:]])


def _band(centre):
    length = polyline_length(centre)
    return 0.9 * length, 1.05 * length


@pytest.mark.parametrize("width", [8, 14])
@pytest.mark.parametrize("mirror", [False, True])
@pytest.mark.parametrize("tip_at_free_end", [True, False])
def test_an_end_butting_against_the_rope_is_read_as_a_tee_the_right_way_round(width, mirror, tip_at_free_end):
    centre = _six(width)
    if mirror:  # the loop on the other side: which way round it runs must come from the T, not pixel order
        centre = np.column_stack([400 - centre[:, 0], centre[:, 1]])
    if not tip_at_free_end:
        centre = centre[::-1].copy()
    mask = drawn_mask(centre, width, shape=(360, 420))
    res = mask_to_nodes(mask, 24, tip_px=tuple(centre[0]), length_band_px=_band(centre))
    assert res.ok, res.reason
    assert res.touching == ((False, True) if tip_at_free_end else (True, False))
    err = np.linalg.norm(res.nodes_px - resample_polyline(centre, 24), axis=1)
    assert err.mean() < 2.0 and err.max() < 0.5 * width, err.round(1)
    # the touching end stops at the stem's edge, where the drawn rope stops, not on across the stem
    end = res.path_px[-1] if tip_at_free_end else res.path_px[0]
    true_end = centre[-1] if tip_at_free_end else centre[0]
    assert np.linalg.norm(end - true_end) < 2.0, (end, true_end)


def _both_ends_touch(width: float) -> np.ndarray:
    """Both ends butt against one straight bar, one from each side, farther apart than a crossing's
    junctions merge: in at the right, round, up the bar, round the left, and in."""
    half = width / 2 + 1
    last = -3 * np.pi / 2 + np.arcsin(half / 70)  # the left loop stops as its cap meets the bar
    return np.vstack([_seg((150 + half, 130), (250, 130))[:-1], _arc((250, 195), 65, -np.pi / 2, np.pi / 2)[:-1],
                      _seg((250, 260), (150, 260))[:-1], _seg((150, 260), (150, 60))[:-1],
                      _arc((150, 130), 70, -np.pi / 2, last)])


@pytest.mark.parametrize("width", [8, 12])
def test_both_ends_touching_one_stretch_are_both_read_as_tees(width):
    centre = _both_ends_touch(width)
    mask = drawn_mask(centre, width, shape=(320, 360))
    res = mask_to_nodes(mask, 24, tip_px=tuple(centre[0]), length_band_px=_band(centre))
    assert res.ok, res.reason
    assert res.touching == (True, True)
    err = np.linalg.norm(res.nodes_px - resample_polyline(centre, 24), axis=1)
    assert err.mean() < 2.5 and err.max() < width, err.round(1)


def _balloon(width: float) -> np.ndarray:
    """Up a straight string into a round balloon, round it, and back to where the string meets it."""
    string = _seg((200, 330), (200, 220))
    r = 60.0
    c = (200.0, 220.0 - r)
    gap = (width / 2 + 1) / r  # the end's cap touches the loop where it leaves the string
    loop = _arc(c, r, np.pi / 2, np.pi / 2 - 2 * np.pi + gap, 160)
    return np.vstack([string, loop[1:]])


def test_an_end_touching_where_either_way_round_fits_is_flagged_unless_the_last_label_says():
    width = 10
    centre = _balloon(width)
    mask = drawn_mask(centre, width, shape=(360, 400))
    truth = resample_polyline(centre, 24)
    alone = mask_to_nodes(mask, 24, tip_px=tuple(centre[0]), length_band_px=_band(centre))
    assert not alone.ok and "ambiguous end" in alone.reason, alone.reason
    mirrored = np.column_stack([400 - centre[:, 0], centre[:, 1]])  # the other way round the balloon
    for way in (centre, mirrored):
        prior = resample_polyline(way, 24) + 1.0  # a frame ago, a little off
        picked = mask_to_nodes(mask, 24, tip_px=tuple(centre[0]), length_band_px=_band(centre), prior_px=prior)
        assert picked.ok, picked.reason
        assert picked.touching == (False, True)
        assert np.linalg.norm(picked.nodes_px - resample_polyline(way, 24), axis=1).mean() < 3.0
    # the two ways round are far apart: picking one is a real choice
    assert np.linalg.norm(truth - resample_polyline(mirrored, 24), axis=1).mean() > 4 * width


def _bounce(width: float) -> np.ndarray:
    """Two stretches that meet side by side and part again without crossing: a 'V' resting on a 'Λ'."""
    flat, a, arm = 0.75 * width, np.radians(35), 120.0
    dx, dy = arm * np.cos(a), arm * np.sin(a)
    y2 = 150 + width
    v_in = _seg((200 - flat - dx, 150 - dy), (200 - flat, 150))
    v_flat = _seg((200 - flat, 150), (200 + flat, 150), 12)
    v_out = _seg((200 + flat, 150), (200 + flat + dx, 150 - dy))
    r = (y2 + dy - (150 - dy)) / 2
    around = _arc((200 + flat + dx, (150 - dy + y2 + dy) / 2), r, -np.pi / 2, np.pi / 2)
    l_in = _seg((200 + flat + dx, y2 + dy), (200 + flat, y2))
    l_flat = _seg((200 + flat, y2), (200 - flat, y2), 12)
    l_out = _seg((200 - flat, y2), (200 - flat - dx, y2 + dy))
    return np.vstack([v_in, v_flat[1:], v_out[1:], around[1:], l_in[1:], l_flat[1:], l_out[1:]])


def _nudge(width: float) -> np.ndarray:
    """Straight down, round, and back as a '<' that touches the straight stretch's side and leaves it."""
    flat, a, arm = 0.75 * width, np.radians(55), 110.0
    x = 150 + width  # the '<' runs one width beside the straight stretch
    down = _seg((150, 40), (150, 330), 80)
    across = _arc((190, 330), 40, np.pi, 0.0, 60)[1:]  # round the bottom, below, to (230, 330)
    up = _seg((230, 330), (x + arm * np.cos(a), 200 + flat + arm * np.sin(a)))[1:]
    touch_in = _seg(up[-1], (x, 200 + flat))[1:]
    touch = _seg((x, 200 + flat), (x, 200 - flat), 12)[1:]
    leave = _seg((x, 200 - flat), (x + arm * np.cos(a), 200 - flat - arm * np.sin(a)))[1:]
    return np.vstack([down, across, up, touch_in, touch, leave])


@pytest.mark.parametrize("width", [8, 12])
@pytest.mark.parametrize("shape", [_bounce, _nudge])
def test_strands_that_touch_side_by_side_and_part_bounce_rather_than_cross(width, shape):
    centre = shape(width)
    mask = drawn_mask(centre, width, shape=(420, 520))
    res = mask_to_nodes(mask, 32, tip_px=tuple(centre[0]), length_band_px=_band(centre))
    assert res.ok, res.reason
    err = np.linalg.norm(res.nodes_px - resample_polyline(centre, 32), axis=1)
    # crossing straight over would swap the strands: half the nodes a strand's width or more away
    assert err.mean() < 3.0 and err.max() < width, err.round(1)


def test_strands_side_by_side_that_close_to_one_width_at_an_end_may_cross_there():
    side = np.r_[np.full(10, 1.4), np.full(40, 2.05), np.full(10, 1.4)]
    assert overlap_kind(side) == "side"
    assert overlap_kind(np.r_[side[:-6], np.full(10, 1.05)]) == "stacked"
    assert overlap_kind(np.r_[np.full(10, 2.0), np.full(20, 1.0), np.full(10, 2.0)]) == "crossing"


def test_touching_ends_are_carried_on_straight_or_cut_back_by_the_length_asked():
    path = _seg((0.0, 0.0), (100.0, 0.0), 101)
    longer = carry_touching_ends(path, (False, True), 12.5, 8.0)
    assert polyline_length(longer) == pytest.approx(112.5)
    assert np.allclose(longer[-1], [112.5, 0.0]) and np.allclose(longer[0], path[0])
    both = carry_touching_ends(path, (True, True), 10.0, 8.0)
    assert np.allclose(both[0], [-5.0, 0.0]) and np.allclose(both[-1], [105.0, 0.0])
    shorter = carry_touching_ends(path, (True, False), -7.0, 8.0)
    assert polyline_length(shorter) == pytest.approx(93.0, abs=1.0) and np.allclose(shorter[-1], path[-1])
    assert carry_touching_ends(path, (False, False), 5.0, 8.0) is path


class _Scale:
    """A calibration that maps pixels onto the plate at a fixed 1 mm a pixel (what respace_in_world reads)."""

    spacing_px = 20.0

    def pixel_to_world(self, uv, extrapolate_px=0.0):
        return np.asarray(uv, float) * 1e-3


def test_a_touching_end_is_carried_on_by_the_calibrated_length_or_flagged_hidden_along_the_rope():
    from gripflow.labelers.rope.nodes import MAX_TOUCHING_CARRY_WIDTHS, _place_touching_ends

    path = _seg((0.0, 0.0), (200.0, 0.0), 201)  # 200 px = 0.200 m at 1 mm a pixel
    width = 10.0
    carried, why = _place_touching_ends(path, (False, True), width, 0.208, _Scale())
    assert why == "" and polyline_length(carried) == pytest.approx(208.0, abs=0.5)
    assert np.allclose(carried[0], path[0]) and carried[-1][0] == pytest.approx(208.0, abs=0.5)
    # an end lying over the rope for more than 1.5 widths is not placed: where it runs is not seen
    short = 0.200 + (MAX_TOUCHING_CARRY_WIDTHS * width + 5.0) * 1e-3
    kept, why = _place_touching_ends(path, (True, False), width, short, _Scale())
    assert kept is path and "hidden along it" in why and "too short" in why
    long_, why = _place_touching_ends(path, (True, False), width, 0.180, _Scale())
    assert long_ is path and "too long" in why
