"""The rope workcell: physics validity, ground truth, rendering that matches the state, determinism."""

from dataclasses import replace

import numpy as np
import pytest

from gripflow.collectors.gripper import draw_fingers
from gripflow.collectors.rope.draw import RopePainter
from gripflow.collectors.rope.workcell import RopeWorkcell, check_rope
from gripflow.datasets import load_card
from gripflow.datasets.geometry import polyline_length
from tests.conftest import SMALL


def _frames(card, seed=0, index=0):
    with RopeWorkcell(card, seed, index) as wc:
        return [replace(f, image=f.image_bgr.copy()) for f in wc.frames()]


@pytest.fixture(scope="module", params=["rope-thin", "rope-standard", "rope-thick"])
def episode(request):
    card = load_card(request.param, overrides={**SMALL, "episode.waypoints_min": 12, "episode.waypoints_max": 12,
                                               "episode.push_share": 0.5})
    return card, _frames(card, seed=3)


def test_episode_shape_follows_the_card(episode):
    card, frames = episode
    waypoints = {f.command.waypoint_index for f in frames}
    assert waypoints == set(range(12))
    assert len(frames) == 12 * card.episode.poses_per_transition
    modes = {f.command.mode for f in frames}
    assert {"rotate", "approach", "close", "grasp", "release"} <= modes


def test_rope_stays_physical(episode):
    card, frames = episode
    assert all(f.violation == "" for f in frames)
    for f in frames:
        c = f.sim["rope/centreline_m"]
        assert np.all(np.isfinite(c))
        assert polyline_length(c) == pytest.approx(card.rope.length_m, rel=1e-3)
        np.testing.assert_allclose(c[:, 2], card.rope.radius_m, atol=1e-4)


def test_ground_truth_is_consistent(episode):
    card, frames = episode
    from gripflow.datasets import CameraModel

    cam = CameraModel.from_spec(card.camera)
    for f in frames:
        nodes_m, nodes_px = f.sim["rope/nodes_m"], f.sim["rope/nodes_px"]
        assert nodes_m.shape == (card.rope.gt_nodes, 3) and nodes_px.shape == (card.rope.gt_nodes, 2)
        np.testing.assert_allclose(cam.project(nodes_m), nodes_px)
        gaps = np.linalg.norm(np.diff(nodes_m, axis=0), axis=1)
        assert gaps.max() <= card.rope.length_m / (card.rope.gt_nodes - 1) + 1e-9


def test_grasp_holds_the_sampled_node(episode):
    card, frames = episode
    held = [f for f in frames if int(f.sim["rope/grasped_node"]) >= 0]
    assert held, "the episode should contain grasps"
    errors = [np.linalg.norm(f.sim["rope/nodes_m"][int(f.sim["rope/grasped_node"]), :2] - [f.gripper.x_m, f.gripper.y_m])
              for f in held]
    assert np.median(errors) < 0.003
    # the gripper's x-axis lies along the rope at the grasp: theta_g = mod(theta_local, pi)
    for f in held[:1]:
        assert 0.0 <= f.gripper.theta_rad < np.pi


def test_rendered_rope_is_where_the_truth_says(episode):
    card, frames = episode
    for f in frames[::15]:
        img = f.image_bgr.astype(int)
        rope_bgr = np.array(card.rope.color_rgb[::-1])
        tape_bgr = np.array(card.rope.tape_color_rgb[::-1])
        uv = np.round(f.sim["rope/nodes_px"]).astype(int)
        colours = img[uv[:, 1], uv[:, 0]]
        # the end nodes sit on the rope's very ends (anti-aliased edges): look one node in.
        # node 1 (16 mm from the tip) is on the 20 mm red tape, the far end on rope colour
        assert colours[1, 2] > colours[1, 1] + 60, "node 1 should lie on the red tape"
        far = colours[-4:-1]
        assert np.all(np.abs(far - far.mean(0)) < 40) and far.mean() > img.mean()
        assert np.linalg.norm(far.mean(0) - rope_bgr) < 120 and np.linalg.norm(colours[1] - tape_bgr) < 120


def test_same_seed_same_frames_other_seed_other_frames(small_rope_card):
    a = _frames(small_rope_card, seed=1, index=2)
    b = _frames(small_rope_card, seed=1, index=2)
    c = _frames(small_rope_card, seed=1, index=3)
    assert len(a) == len(b)
    for fa, fb in zip(a, b):
        np.testing.assert_array_equal(fa.image_bgr, fb.image_bgr)
        np.testing.assert_array_equal(fa.sim["rope/nodes_m"], fb.sim["rope/nodes_m"])
    assert not np.array_equal(a[0].sim["rope/nodes_m"], c[0].sim["rope/nodes_m"])


def test_check_rope_flags_each_violation(small_rope_card):
    card = small_rope_card
    r, n = card.rope.radius_m, card.rope.links
    t = np.linspace(0.0, 1.0, n + 1)
    good = np.column_stack([0.03 + 0.15 * t, 0.08 + 0.02 * np.sin(3 * t), np.full(n + 1, r)])
    length = polyline_length(good)
    assert check_rope(good, good, card, 0.06, length) == ""
    bad = good.copy()
    bad[3, 0] = np.nan
    assert "non-finite" in check_rope(bad, None, card, 0.06, length)
    assert "left the plate" in check_rope(good + [0, 0, 0.01], None, card, 0.06, length)
    assert "enclosure wall" in check_rope(good - [0, 0.09, 0], None, card, 0.06, length)
    assert "length changed" in check_rope(good, None, card, 0.06, length * 1.2)
    assert "explosion" in check_rope(good, good - [0.5, 0, 0], card, 0.06, length)


def test_noise_only_where_drawn_gives_the_full_frame_pixels(episode):
    """The fast path (finished background bank, noise added inside the drawn box) must equal drawing on the
    clean background and adding the frame's noise everywhere."""
    card, frames = episode
    with RopeWorkcell(card, 3, 0) as wc:
        r = wc.renderer
        for i in range(0, len(frames), 7):
            f = frames[i]
            g = f.gripper
            img = r.new_frame()
            draw_fingers(r, img, g.x_m, g.y_m, g.z_m, g.theta_rad, g.opening)
            RopePainter(r).draw(img, f.sim["rope/centreline_m"], card.rope.radius_m, card.rope.tape_length_m)
            r.finish(img, i)
            np.testing.assert_array_equal(img, f.image_bgr, err_msg=f"frame {i}")


def test_sensor_noise_changes_from_frame_to_frame(episode):
    card, frames = episode
    with RopeWorkcell(card, 3, 0) as wc:
        r = wc.renderer
        noisy = [r.finish(r.new_frame(), k).astype(int) - r.background for k in range(4)]
    for k in range(4):
        assert 0.5 < noisy[k].std() < 4.0  # the card's noise_std range is [1, 3]
        for j in range(k):
            assert np.abs(noisy[k] - noisy[j]).mean() > 0.5, (k, j)
