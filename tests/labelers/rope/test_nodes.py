"""Rope labelling on masks and images it has never seen: synthetic shapes with known centrelines."""

import cv2
import numpy as np
import pytest

from gripflow.datasets.geometry import polyline_length, resample_polyline
from gripflow.labelers.rope.nodes import RopeParams, find_tip, label_frame, mask_to_nodes, segment

from .shapes import capsule_mask, drawn_mask, square_loop_graph, wave


def _wave(n=30):
    return wave(n, 120, 380, 240, 80, 5)


@pytest.mark.parametrize("width", [6, 12, 20])
def test_nodes_on_a_curved_rope_are_sub_pixel(width):
    centre = _wave()
    res = mask_to_nodes(drawn_mask(centre, width), 16, tip_px=(100, 240))
    assert res.ok, res.reason
    err = np.linalg.norm(res.nodes_px - resample_polyline(centre, 16), axis=1)
    assert err.mean() < 0.6 and err.max() < 3.0
    assert res.length_px == pytest.approx(polyline_length(centre), rel=0.01)
    assert res.width_px == pytest.approx(width, rel=0.25)


def test_tip_orders_the_nodes():
    centre = _wave()
    mask = drawn_mask(centre, 10)
    fwd = mask_to_nodes(mask, 8, tip_px=tuple(centre[0]))
    back = mask_to_nodes(mask, 8, tip_px=tuple(centre[-1]))
    np.testing.assert_allclose(fwd.nodes_px, back.nodes_px[::-1], atol=1e-6)
    assert np.linalg.norm(fwd.nodes_px[0] - centre[0]) < 2.0


def test_a_self_crossing_is_passed_straight_through():
    # a loop: right along the bottom, up, back left across its own start, and on
    t = np.linspace(0, 2 * np.pi * 0.8, 60)
    loop = np.column_stack([320 + 90 * np.sin(t), 300 - 90 * (1 - np.cos(t))])
    centre = np.vstack([np.column_stack([np.linspace(100, 320, 20), np.full(20, 300)])[:-1], loop,
                        loop[-1] + np.outer(np.linspace(0.05, 1, 15), [-200, 60])])
    mask = drawn_mask(centre, 12)
    res = mask_to_nodes(mask, 24, tip_px=(100, 300))
    assert res.ok, res.reason
    err = np.linalg.norm(res.nodes_px - resample_polyline(centre, 24), axis=1)
    assert err.mean() < 2.0, err.round(1)


def test_bad_masks_are_flagged_not_guessed():
    assert mask_to_nodes(np.zeros((50, 50), bool), 8).reason == "empty mask"
    ring = np.zeros((200, 200), np.uint8)
    cv2.circle(ring, (100, 100), 60, 255, 10)
    res = mask_to_nodes(ring > 0, 8)
    assert not res.ok and "closed loop" in res.reason and np.isnan(res.nodes_px).all()
    star = np.zeros((200, 200), np.uint8)
    for a in (0, 60, 120):
        d = 70 * np.array([np.cos(np.radians(a)), np.sin(np.radians(a))])
        cv2.line(star, tuple((100 - d).astype(int)), tuple((100 + d).astype(int)), 255, 8)
    assert not mask_to_nodes(star > 0, 8).ok
    with pytest.raises(ValueError, match="n_nodes"):
        mask_to_nodes(ring > 0, 1)


def _photo(centre, width=12, tape=True, bg=50):
    img = np.full((480, 640, 3), bg, np.uint8)
    pts = np.round(centre * 16).astype(np.int32)
    cv2.polylines(img, [pts], False, (150, 190, 215), width, cv2.LINE_AA, 4)
    if tape:
        cv2.polylines(img, [pts[:3]], False, (36, 32, 205), width, cv2.LINE_AA, 4)
    return img


def test_label_frame_flags_a_hidden_tip_but_keeps_the_order():
    params = RopeParams(min_ropeness=200, n_nodes=10)
    centre = _wave()
    first = label_frame(_photo(centre), params)
    assert first.ok and np.linalg.norm(first.nodes_px[0] - centre[0]) < 8
    hidden = label_frame(_photo(centre + [2, 1], tape=False), params, prev=first)
    assert not hidden.ok and "no visible tip" in hidden.reason
    assert np.linalg.norm(hidden.nodes_px - first.nodes_px, axis=1).mean() < 5  # not flipped


def test_label_frame_flags_border_length_and_components():
    params = RopeParams(min_ropeness=200, n_nodes=10, length_band_px=(600, 700))
    centre = _wave()
    lab = label_frame(_photo(centre), params)
    assert not lab.ok and "outside [600, 700]" in lab.reason
    img = _photo(centre)
    cv2.line(img, (30, 30), (250, 100), (150, 190, 215), 12)
    assert "2 large components" in label_frame(img, RopeParams(min_ropeness=200, n_nodes=10)).reason
    edge = _photo(np.column_stack([np.linspace(0, 300, 20), np.full(20, 200)]))
    assert "border" in label_frame(edge, RopeParams(min_ropeness=200, n_nodes=10)).reason


def test_segment_and_tip_on_an_image():
    params = RopeParams(min_ropeness=200, n_nodes=10)
    centre = _wave()
    img = _photo(centre)
    mask = segment(img, params)
    assert mask[240, 120] and not mask[50, 50]
    tip = find_tip(img, mask, params)
    assert tip is not None and np.linalg.norm(np.array(tip) - centre[1]) < 15
    assert find_tip(_photo(centre, tape=False), mask, params) is None


@pytest.mark.parametrize("width", [12, 28])
def test_a_wide_rope_is_centred_on_its_mask_and_its_ends_found(width):
    """The skeleton of a wide rope wanders off the centre at bends and ends; the labelled line must not."""
    t = np.linspace(0, 1, 14)  # segments longer than the caps' radius, as _draw needs
    centre = np.column_stack([140 + 360 * t, 260 - 60 * np.sin(np.pi * t)])  # a gentle arch
    res = mask_to_nodes(drawn_mask(centre, width), 16)
    assert res.ok, res.reason
    truth = resample_polyline(centre, 16)
    if np.linalg.norm(res.nodes_px[0] - truth[-1]) < np.linalg.norm(res.nodes_px[0] - truth[0]):
        truth = truth[::-1]
    err = np.linalg.norm(res.nodes_px - truth, axis=1)
    assert err.mean() < 0.8, err.round(2)
    assert err[[0, -1]].max() < 1.5, err.round(2)


def test_label_frame_puts_the_end_at_half_contrast_when_the_threshold_is_low():
    """A threshold set for the darkest rope cuts a bright rope's edge low and the mask runs long;
    the end is put where the image crosses halfway between rope and background."""
    t = np.linspace(0, 1, 30)
    centre = np.column_stack([150 + 340 * t, np.full(30, 240.0)])
    img = np.full((480, 640, 3), 40, np.uint8)
    pts = centre.copy()
    pts[0, 0] += 8
    pts[-1, 0] -= 8  # caps of radius 8 end exactly at the centreline's ends
    cv2.polylines(img, [np.round(pts * 16).astype(np.int32)], False, (200, 220, 230), 16, cv2.LINE_AA, 4)
    img = cv2.GaussianBlur(img, (0, 0), 1.2)  # a soft edge, as optics and JPEG give
    low = label_frame(img, RopeParams(min_ropeness=90, n_nodes=8))  # far below half contrast
    ends = low.nodes_px[[0, -1], 0]
    assert np.abs(np.sort(ends) - [150, 490]).max() < 1.0, ends


def test_a_crossing_the_rope_would_have_to_turn_sharply_through_is_flagged_ambiguous():
    """Of the pairings that run the rope end to end, the best turns a strand ~135 degrees inside
    the crossing: the skeleton does not say which way the rope runs, so the frame is flagged."""
    from gripflow.labelers.rope.trace import trace_path

    g, _ = square_loop_graph()
    path, reason = trace_path(g, width_px=4.0, start_rc=np.array([50.0, 10.0]))
    assert "ambiguous crossing" in reason and len(path) == 0


def _scale_calibration(px_per_m=2000.0):
    """A calibration of a plain scale camera: world (m) = pixel / px_per_m, over the whole image."""
    from gripflow.labelers import build_calibration

    gx, gy = np.meshgrid(np.linspace(0, 0.32, 9), np.linspace(0, 0.24, 7))
    world = np.column_stack([gx.ravel(), gy.ravel()])
    return build_calibration(world, world * px_per_m)


def test_world_length_is_the_ropes_not_its_node_chords():
    """A tightly curled rope: the 16 nodes' chords are well short of the rope, its own length is not."""
    t = np.linspace(0, 1, 200)
    centre = np.column_stack([150 + 300 * t, 240 + 40 * np.sin(6 * np.pi * t)])  # three tight waves
    length_px = polyline_length(centre)
    img = np.full((480, 640, 3), 50, np.uint8)
    pts = np.round(centre * 16).astype(np.int32)
    cv2.polylines(img, [pts], False, (150, 190, 215), 8, cv2.LINE_AA, 4)
    cv2.polylines(img, [pts[:6]], False, (36, 32, 205), 8, cv2.LINE_AA, 4)
    calib = _scale_calibration()
    params = RopeParams(min_ropeness=200, n_nodes=16, length_m=length_px / 2000.0)
    lab = label_frame(img, params, calibration=calib)
    chords = polyline_length(lab.nodes_px) / length_px
    assert chords < 0.95  # the old measure would have flagged this rope
    assert "world length" not in lab.reason, lab.reason


def test_tape_away_from_the_ropes_ends_is_flagged_and_gives_no_order():
    centre = _wave()
    img = np.full((480, 640, 3), 50, np.uint8)
    pts = np.round(centre * 16).astype(np.int32)
    cv2.polylines(img, [pts], False, (150, 190, 215), 12, cv2.LINE_AA, 4)
    cv2.polylines(img, [pts[13:16]], False, (36, 32, 205), 12, cv2.LINE_AA, 4)  # red in the middle
    lab = label_frame(img, RopeParams(min_ropeness=200, n_nodes=10))
    assert not lab.ok and "tape not at an end" in lab.reason
    assert np.isnan(lab.nodes_px).all()  # nodes in an unknown order would be worse than none


@pytest.mark.parametrize("turn_deg", [-35, 25])
def test_an_end_on_a_bent_last_link_lies_on_that_links_axis(turn_deg):
    """A round cap has no apex of its own: the end is where the last link's axis leaves it, even when
    that link turns away from the rest of the rope (a thick rope's 1 cm links are 25 px here)."""
    a = np.radians(turn_deg)
    body = np.column_stack([np.linspace(200, 480, 12), np.full(12, 240.0)])
    inward = np.array([np.cos(a), np.sin(a)])
    end = body[0] - 25.0 * inward  # the rope's end: its last capsule's tip
    res = mask_to_nodes(capsule_mask(np.vstack([end + 13.0 * inward, body]), 13.0), 16, tip_px=tuple(end))
    assert res.ok, res.reason
    assert np.linalg.norm(res.nodes_px[0] - end) < 0.8, (res.nodes_px[0], end)


def test_lifting_to_the_ropes_axis_undoes_the_parallax_of_the_plate_lookup():
    from gripflow.labelers.rope.world import lift_to_height

    camera = np.array([0.11, 0.08, -0.16])
    rng = np.random.default_rng(0)
    axis = np.column_stack([rng.uniform(0.0, 0.22, 50), rng.uniform(0.0, 0.16, 50), np.full(50, 0.0035)])
    # where each camera ray through the rope's axis meets the plate, as the calibration's lookup gives
    plate = (camera + (axis - camera) * (-camera[2] / (axis[:, 2:] - camera[2])))[:, :2]
    assert np.abs(plate - axis[:, :2]).max() > 1e-3  # the plate lookup is off by up to 2 mm at the edges
    np.testing.assert_allclose(lift_to_height(plate, camera, 0.0035), axis[:, :2], atol=1e-12)
    with pytest.raises(ValueError, match="under the plate"):
        lift_to_height(plate, (0.1, 0.1, 0.3), 0.0035)


def test_the_grey_fingers_are_not_rope_where_they_pass_a_thin_ropes_threshold():
    """The thin rope's darkest shade lies so near the background that its threshold falls below the
    brightest fingers' score; a finger's pixels then pass it, and touching the rope they turn its
    mask ragged (false junctions). Only pixels within reach of one brighter than any finger stay."""
    from dataclasses import replace

    from gripflow.datasets import load_card

    card = load_card("rope-thin")
    params = RopeParams.from_card(card)
    r, g, b = (min(255, round(c * card.appearance.light[1])) for c in card.gripper.color_rgb)
    finger_score = max(r, g, b) + 3 * (r - b)
    assert params.min_ropeness < finger_score < params.core_ropeness  # the case this is about
    centre = _wave()
    img = np.full((480, 640, 3), 45, np.uint8)
    rb, rg, rr = (round(c * 0.9) for c in card.rope.color_rgb[::-1])
    cv2.polylines(img, [np.round(centre * 16).astype(np.int32)], False, (rb, rg, rr), 6, cv2.LINE_AA, 4)
    cv2.polylines(img, [np.round(centre[:3] * 16).astype(np.int32)], False, (36, 32, 205), 6, cv2.LINE_AA, 4)
    d = centre[16] - centre[14]
    u, v = (int(x) for x in centre[15] + np.array([-d[1], d[0]]) / np.hypot(*d) * 13)
    cv2.rectangle(img, (u - 6, v - 6), (u + 6, v + 6), (b, g, r), -1)  # a finger beside the rope
    mask = segment(img, params)
    finger = np.zeros(mask.shape, bool)
    finger[v - 6:v + 7, u - 6:u + 7] = True
    near = np.zeros(mask.shape, np.uint8)  # within the reach (2 px) of the rope's bright core
    cv2.polylines(near, [np.round(centre * 16).astype(np.int32)], False, 1, 6 + 2 * 3, cv2.LINE_8, 4)
    finger &= near == 0
    assert finger.sum() > 100 and not (mask & finger).any()
    rope = np.zeros(mask.shape, np.uint8)
    cv2.polylines(rope, [np.round(centre * 16).astype(np.int32)], False, 1, 4, cv2.LINE_8, 4)
    assert mask[rope > 0].all()  # the rope's own soft edge is kept
    assert (segment(img, replace(params, core_ropeness=None)) & finger).sum() > 50  # what it was before
    lab = label_frame(img, replace(params, length_band_px=(0, np.inf)))
    assert lab.ok, lab.reason


def test_a_node_that_moved_farther_than_the_rope_can_since_the_last_passing_label_is_flagged():
    """A label from scratch after flagged frames (a crossing taken the wrong way round) is checked
    against the last passing label, however many flagged frames lie between (up to anchor_frames)."""
    params = RopeParams(min_ropeness=200, n_nodes=10)
    centre = _wave()
    first = label_frame(_photo(centre), params)
    assert first.ok
    hidden = label_frame(_photo(centre, tape=False), params, prev=first)
    assert not hidden.ok and hidden.anchor_age == 1
    near = label_frame(_photo(centre + [30, 0]), params, prev=hidden)
    assert near.ok, near.reason  # 30 px in 2 frames: the rope can move that far
    far = label_frame(_photo(centre + [0, 70]), params, prev=hidden)
    assert not far.ok and "a node moved 70 px in 2 frames since the last passing label" in far.reason
    assert far.anchor_age == 2 and np.allclose(far.anchor_nodes_px, first.nodes_px)
    late = hidden
    for _ in range(params.anchor_frames):
        late = label_frame(_photo(centre, tape=False), params, prev=late)
    assert label_frame(_photo(centre + [0, 70]), params, prev=late).ok  # too long ago to say


def test_when_both_ends_lie_at_the_tape_the_last_passing_label_says_which_is_the_tip():
    from gripflow.labelers.rope.nodes import RopeNodes, _order_by_anchor

    path = np.column_stack([np.linspace(10.0, 200.0, 191), np.full(191, 50.0)])
    nodes = RopeNodes(path[::19][:10], 190.0, True, "", 8.0, path, (False, True))
    assert _order_by_anchor(nodes, None) is None
    kept = _order_by_anchor(nodes, nodes.nodes_px + 2.0)
    assert kept is nodes
    flipped = _order_by_anchor(nodes, nodes.nodes_px[::-1] + 2.0)
    assert np.array_equal(flipped.nodes_px, nodes.nodes_px[::-1]) and flipped.touching == (True, False)
    assert np.array_equal(flipped.path_px[0], path[-1])
    # a last label about as near either way round (the rope folded in two) decides nothing
    folded = np.tile(nodes.nodes_px.mean(axis=0), (10, 1))
    assert _order_by_anchor(nodes, folded) is None


def _two_crossings_close(gap: float) -> np.ndarray:
    """A thick rope's centreline: along, round, back under itself, and up and down across its first stretch
    twice, through a hairpin whose legs lie ``gap`` px apart (two crossings that far from each other)."""
    turn = np.linspace(-np.pi / 2, np.pi / 2, 30)
    top = np.linspace(0, np.pi, 20)
    x1, x2 = 300, 300 + gap
    return np.vstack([np.linspace((100, 240), (540, 240), 40)[:-1],
                      np.column_stack([540 + 90 * np.cos(turn), 330 + 90 * np.sin(turn)])[:-1],
                      np.linspace((540, 420), (x2, 420), 20)[:-1], np.linspace((x2, 420), (x2, 110), 25)[:-1],
                      np.column_stack([(x1 + x2) / 2 + gap / 2 * np.cos(top), 110 - gap / 2 * np.sin(top)])[:-1],
                      np.linspace((x1, 110), (x1, 360), 20)])


@pytest.mark.parametrize("gap", [34, 40, 55, 65])
def test_two_crossings_within_three_widths_are_read_apart(gap, monkeypatch):
    # merged as one crossing they make a junction of six branches, which no pairing of four reads
    centre = _two_crossings_close(gap)
    mask = drawn_mask(centre, 24)
    res = mask_to_nodes(mask, 24, tip_px=(100, 240))
    assert res.ok, res.reason
    err = np.linalg.norm(res.nodes_px - resample_polyline(centre, 24), axis=1)
    assert err.mean() < 2.0 and err.max() < 3.0, err.round(1)
    from gripflow.labelers.rope import trace

    monkeypatch.setattr(trace, "_MERGE_FALLBACK", ())
    assert mask_to_nodes(mask, 24, tip_px=(100, 240)).reason == "unresolvable crossing (a junction of 6 branches)"
    # crossings 1.4 widths apart merge even within 1.5 widths: only the last step reads them apart
    monkeypatch.setattr(trace, "_MERGE_FALLBACK", (1.5,))
    assert mask_to_nodes(mask, 24, tip_px=(100, 240)).ok == (gap > 36)
