"""The rope seen through the camera: points along the mask when the labeller cannot read the rope."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.collectors.run import collect
from gripflow.datasets import load_card, read_episode
from gripflow.datasets.frames import GripperState
from gripflow.labelers.calibration.lookup import load_calibration
from gripflow.robots.policies import Observation, make_policy
from gripflow.robots.sight import LOOK_FRAMES, RopeSight, rough_nodes_px, skeleton_chain_px


def _drawn(points, shape=(160, 220)):
    import cv2

    mask = np.zeros(shape, np.uint8)
    cv2.polylines(mask, [np.round(points).astype(np.int32)], False, 1, thickness=7)
    return mask.astype(bool)


def test_rough_nodes_spread_along_a_drawn_rope_from_one_end_to_the_other():
    t = np.linspace(0, 1, 400)
    wave = np.column_stack([20 + 160 * t, 60 + 30 * np.sin(2 * np.pi * t)])
    # a "G": both ends curl inwards, so the pixel farthest from the centroid is not an end
    a = np.linspace(0.3 * np.pi, 2.2 * np.pi, 400)
    g = np.column_stack([110 + 60 * np.cos(a), 80 + 60 * np.sin(a)])
    g = np.vstack([g, g[-1] + np.column_stack([np.linspace(0, -35, 60), np.zeros(60)])])
    for curve in (wave, g):
        chain = skeleton_chain_px(_drawn(curve), 5000)
        pts = rough_nodes_px(chain, 16)
        assert pts.shape == (16, 2)
        d = np.linalg.norm(pts[:, None] - curve[None], axis=2)
        assert d.min(axis=1).max() < 2.5  # every point on the curve ...
        along = d.argmin(axis=1)
        # ... the first and last at its two ends, and the rest in order between them
        assert min(along[0], along[-1]) < 15 and max(along[0], along[-1]) > len(curve) - 16
        assert np.all(np.diff(along) > 0) or np.all(np.diff(along) < 0)
    assert skeleton_chain_px(np.zeros((50, 50), bool), 5000) is None
    assert skeleton_chain_px(_drawn(wave), 50) is None  # longer than a rope can be: a blob, not a rope


@pytest.fixture(scope="module")
def flagged_frame(tmp_path_factory, label_raw):
    """A rope-standard frame whose label is flagged without nodes, the episode's labels before it fed first."""
    card = load_card("rope-standard")
    out = tmp_path_factory.mktemp("sight")
    collect(card, out, episodes=1, seed=0)
    sight = RopeSight(card, load_calibration(label_raw / "calib.json"))
    for frame in read_episode(out / "episodes" / "episode_000000.mcap"):
        view = sight.see(frame.image.data)
        if not view.ok and not np.isfinite(view.nodes_px).all() and sight.rough() is not None:
            return card, sight, frame, view
    pytest.fail("no flagged frame without nodes in the episode: pick another")


def _off_axis_m(points_m, centre_m):
    """Each point's (K, 2+) distance from the polyline ``centre_m`` (L, 2+), metres."""
    a, ab = centre_m[:-1, :2], np.diff(centre_m[:, :2], axis=0)
    p = points_m[:, None, :2]
    f = np.clip(((p - a) * ab).sum(axis=2) / (ab * ab).sum(axis=1), 0.0, 1.0)
    return np.linalg.norm(a + f[..., None] * ab - p, axis=2).min(axis=1)


def test_a_flagged_frames_rough_points_and_centreline_lie_on_the_rope(flagged_frame):
    card, sight, frame, view = flagged_frame
    assert not np.isfinite(view.nodes_m).any() and view.reason
    nodes, centre = sight.rough()
    truth = frame.sim["rope/centreline_m"]
    for points in (nodes, centre):
        d = _off_axis_m(points, truth)
        assert d.max() < card.rope.radius_m and np.median(d) < 0.0005  # on the rope, near its axis
    assert np.allclose(nodes[:, 2], card.rope.radius_m) and len(centre) > 5 * len(nodes)  # a dense centreline
    # and the truth's axis has no stretch far from the rough centreline: it covers the whole rope
    assert _off_axis_m(truth, centre).max() < 0.01


def _drain(looks):
    """The steps a ``_look`` generator yields, and what it returns."""
    steps = []
    while True:
        try:
            steps.append(next(looks))
        except StopIteration as stop:
            return steps, stop.value


def test_random_waypoints_goes_on_from_the_rough_points_and_a_policy_that_needs_the_order_does_not(flagged_frame,
                                                                                                    label_raw):
    from gripflow.errors import RopeUnseen

    card, sight, frame, _ = flagged_frame
    g = frame.gripper
    pose = GripperState(g.x_m, g.y_m, g.z_m, g.theta_rad, g.opening)

    def observe():  # a new observation of the same resting rope each frame
        return Observation(pose, jpeg=frame.image.data, t_s=0.0)

    policy = make_policy("random-waypoints", calibration=str(label_raw / "calib.json"))
    policy.sight = sight  # the labeller as it stands after that frame
    steps, (nodes, centre) = _drain(policy._look(pose, 0, policy._follow(observe)))
    assert len(steps) == LOOK_FRAMES and {s.command.mode for s in steps} == {"look"}
    assert np.isfinite(nodes).all() and nodes.shape == (card.rope.gt_nodes, 3)
    np.testing.assert_array_equal(nodes, sight.rough()[0])
    policy.rough_ok = False  # as rope-shape-mpc: it must know which node is which
    with pytest.raises(RopeUnseen, match="could not read the rope, holding still for 10 frames"):
        _drain(policy._look(pose, 0, policy._follow(observe)))
