"""Masks as a real camera gives them: holes, specks, ragged edges and gaps, repaired or survived.

Each defect is drawn over a synthetic rope of known centreline (gripflow.labelers.rope.defects, the
same drawings benchmarks/label.py puts over the simulator's frames); the labeller must still find
the centreline, or say why not.
"""

import numpy as np
import pytest

from gripflow.datasets.geometry import resample_polyline
from gripflow.labelers.rope.cleanup import clean_mask, pair_ends, skeleton_gap_bridges
from gripflow.labelers.rope.defects import DEFECT_KINDS, draw_defect
from gripflow.labelers.rope.nodes import mask_to_nodes
from gripflow.labelers.rope.track import track_path

from .shapes import capsule_mask, wave

WIDTH = 14.0


def _rope():
    centre = wave(40, 110, 420, 240, 70, 4)
    return centre, capsule_mask(centre, WIDTH / 2, ends_on_centreline=True)


def _error(nodes: np.ndarray, centre: np.ndarray) -> float:
    truth = resample_polyline(centre, len(nodes))
    if np.linalg.norm(nodes[0] - truth[-1]) < np.linalg.norm(nodes[0] - truth[0]):
        truth = truth[::-1]
    return float(np.linalg.norm(nodes - truth, axis=1).mean())


@pytest.mark.parametrize("kind", DEFECT_KINDS)
def test_each_defect_at_its_typical_strength_still_gives_the_centreline(kind):
    centre, mask = _rope()
    for seed in range(3):
        bad = draw_defect(mask, kind, 2, np.random.default_rng(seed), width_px=WIDTH,
                          centreline_px=resample_polyline(centre, 400))
        assert (bad != mask).sum() > 20, "the defect drew nothing"
        res = mask_to_nodes(clean_mask(bad, WIDTH).mask, 16)
        assert res.ok, (kind, seed, res.reason)
        assert _error(res.nodes_px, centre) < 1.5, (kind, seed)


def test_without_the_repair_the_defects_break_the_skeleton():
    """The same masks, not repaired: holes become false junctions, a cut leaves four ends."""
    centre, mask = _rope()
    rng = np.random.default_rng(0)
    holes = draw_defect(mask, "holes", 2, rng, width_px=WIDTH)
    assert "crossing" in mask_to_nodes(holes, 16, _bridge=False).reason
    cut = draw_defect(mask, "cuts", 2, rng, width_px=WIDTH, centreline_px=resample_polyline(centre, 400))
    assert "rope ends" in mask_to_nodes(cut, 16, _bridge=False).reason


def test_holes_are_filled_and_a_loop_of_the_rope_is_not():
    t = np.linspace(0, 2 * np.pi, 60)
    loop = np.column_stack([320 + 60 * np.cos(t), 240 + 60 * np.sin(t)])
    mask = capsule_mask(loop, WIDTH / 2)
    mask[240, 320 + 60] = False  # a pin hole on the loop itself
    cleaned = clean_mask(mask, WIDTH)
    assert cleaned.holes_filled == 1 and cleaned.mask[240, 380]
    assert not cleaned.mask[240, 320]  # the loop's own inside stays background


def test_specks_go_and_a_second_rope_is_counted():
    centre, mask = _rope()
    specked = mask.copy()
    specked[50:53, 50:53] = True  # a speck
    specked[400:440, 500:540] = True  # a blob, thicker than the rope
    far = np.column_stack([np.linspace(150, 450, 20), np.full(20, 420.0)])
    specked |= capsule_mask(far, WIDTH / 2)  # a rope-like piece nowhere near an end
    cleaned = clean_mask(specked, WIDTH)
    assert cleaned.specks_dropped == 1 and len(cleaned.blobs_px) == 1 and cleaned.gaps_bridged == 0
    assert len(cleaned.pieces_px) == 1 and cleaned.pieces_px[0] > 1000
    assert (cleaned.mask == mask).all()


def test_a_gap_is_bridged_only_where_both_ends_line_up():
    straight = np.column_stack([np.linspace(100, 500, 30), np.full(30, 240.0)])
    left = capsule_mask(straight[:14], WIDTH / 2)
    right = capsule_mask(straight[15:], WIDTH / 2)
    cleaned = clean_mask(left | right, WIDTH)
    assert cleaned.gaps_bridged == 1 and not cleaned.pieces_px
    res = mask_to_nodes(cleaned.mask, 12)
    assert res.ok and abs(res.length_px - 400 - WIDTH) < 3  # the capsules' caps reach half a width out
    # the same gap, but the far piece turned away at a right angle: not the same rope
    turned = capsule_mask(np.array([[straight[15, 0] + 8, 250.0], [straight[15, 0] + 8, 420.0]]), WIDTH / 2)
    assert clean_mask(left | turned, WIDTH).gaps_bridged == 0


def test_a_ring_is_not_the_rope_and_what_it_encloses_stays():
    """The piece with the most pixels is the rope, not the one whose outline encloses the most."""
    centre, mask = _rope()
    t = np.linspace(0, 2 * np.pi, 80)
    ring = capsule_mask(np.column_stack([320 + 230 * np.cos(t), 240 + 200 * np.sin(t)]), 1.5)
    cleaned = clean_mask(mask | ring, WIDTH)
    assert (cleaned.mask == mask).all()


def test_a_ring_with_its_ends_facing_is_not_closed_by_another_pieces_ends():
    """Four ends in the skeleton, two of them a nearly closed ring's: those two stay ends."""
    t = np.linspace(0.12, 2 * np.pi - 0.12, 90)  # its ends face each other across a fifth of a width
    ring = capsule_mask(np.column_stack([250 + 150 * np.cos(t), 240 + 150 * np.sin(t)]), WIDTH / 2)
    other = capsule_mask(np.column_stack([np.linspace(450, 620, 10), np.full(10, 240.0)]), WIDTH / 2)
    from skimage.morphology import skeletonize

    from gripflow.labelers.rope.skeleton import build_graph, prune_spurs

    graph = prune_spurs(build_graph(skeletonize(ring | other)), min_length_px=1.2 * WIDTH)
    assert skeleton_gap_bridges(graph, WIDTH) == []
    res = mask_to_nodes(ring | other, 16)
    assert not res.ok and "rope ends" in res.reason


def test_ends_of_one_piece_pair_only_while_it_keeps_two():
    pts = np.array([[0.0, 0.0], [0.0, 20.0], [0.0, 200.0], [0.0, 400.0]])
    dirs = np.array([[0.0, 1.0], [0.0, -1.0], [0.0, 1.0], [0.0, -1.0]])
    pairs, _ = pair_ends(pts, dirs, [0, 0, 0, 0], WIDTH)
    assert pairs == [(0, 1)]  # the rope's two real ends (2 and 3) stay ends
    pairs, _ = pair_ends(pts[:2], dirs[:2], [0, 0], WIDTH)
    assert pairs == []  # a rope's own two ends never close it into a ring


def test_following_the_previous_centreline_crosses_a_short_gap():
    centre, mask = _rope()
    prev = resample_polyline(centre, 500)
    cut = draw_defect(mask, "cuts", 2, np.random.default_rng(3), width_px=WIDTH, centreline_px=prev)
    uv, _, reason = track_path(cut.astype(np.uint8), prev, WIDTH)
    assert uv is not None, reason
    assert _error(resample_polyline(uv, 16), centre) < 1.0
    # a gap longer than one and a half widths is no longer a gap in the rope
    long_cut = mask.copy()
    long_cut[:, 300:330] = False
    assert track_path(long_cut.astype(np.uint8), prev, WIDTH)[0] is None


def test_defects_are_deterministic_and_checked():
    centre, mask = _rope()
    a = draw_defect(mask, "ragged", 3, np.random.default_rng(9), width_px=WIDTH)
    b = draw_defect(mask, "ragged", 3, np.random.default_rng(9), width_px=WIDTH)
    assert (a == b).all() and (a != mask).any()
    with pytest.raises(ValueError, match="unknown defect kind"):
        draw_defect(mask, "glare", 2, np.random.default_rng(0), width_px=WIDTH)
    with pytest.raises(ValueError, match="strength"):
        draw_defect(mask, "holes", 4, np.random.default_rng(0), width_px=WIDTH)
    with pytest.raises(ValueError, match="centreline"):
        draw_defect(mask, "cuts", 2, np.random.default_rng(0), width_px=WIDTH)
