"""The rope seen through the camera: points along the mask when the labeller cannot read the rope."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.collectors.run import collect
from gripflow.datasets import load_card, read_episode
from gripflow.datasets.frames import GripperState
from gripflow.labelers.calibration.lookup import load_calibration
from gripflow.robots.policies import Observation, make_policy
from gripflow.robots.sight import LOOK_FRAMES, RopeSight, rough_nodes_px


def test_rough_nodes_spread_along_a_drawn_rope():
    import cv2

    mask = np.zeros((120, 200), np.uint8)
    t = np.linspace(0, 1, 200)
    curve = np.column_stack([20 + 160 * t, 60 + 30 * np.sin(2 * np.pi * t)])
    cv2.polylines(mask, [curve.round().astype(np.int32)], False, 1, thickness=7)
    pts = rough_nodes_px(mask.astype(bool), 16)
    assert pts.shape == (16, 2)
    # every point on the curve, the first and last at its two ends, and in order along it
    d = np.linalg.norm(pts[:, None] - curve[None], axis=2)
    assert d.min(axis=1).max() < 2.0
    along = d.argmin(axis=1)
    assert min(along[0], along[-1]) < 10 and max(along[0], along[-1]) > 189
    assert np.all(np.diff(along) > 0) or np.all(np.diff(along) < 0)
    assert rough_nodes_px(np.zeros((50, 50), bool), 16) is None


@pytest.fixture(scope="module")
def flagged_frame(tmp_path_factory, label_raw):
    """A rope-standard frame at rest whose label is flagged without nodes, its predecessor's labels fed first."""
    card = load_card("rope-standard")
    out = tmp_path_factory.mktemp("sight")
    collect(card, out, episodes=1, seed=0)
    sight = RopeSight(card, load_calibration(label_raw / "calib.json"))
    for frame in read_episode(out / "episodes" / "episode_000000.mcap"):
        view = sight.see(frame.image.data)
        if not view.ok and not np.isfinite(view.nodes_px).all() and np.isfinite(view.rough_nodes_m).all():
            return card, sight, frame, view
    pytest.fail("no flagged frame without nodes in the episode: pick another")


def test_a_flagged_frames_rough_points_lie_on_the_rope(flagged_frame):
    card, _, frame, view = flagged_frame
    assert not np.isfinite(view.nodes_m).any() and view.reason
    centre = frame.sim["rope/centreline_m"][:, :2]
    a, ab = centre[:-1], np.diff(centre, axis=0)  # the axis's segments
    p = view.rough_nodes_m[:, None, :2]
    f = np.clip(((p - a) * ab).sum(axis=2) / (ab * ab).sum(axis=1), 0.0, 1.0)
    d = np.linalg.norm(a + f[..., None] * ab - p, axis=2).min(axis=1)
    assert d.max() < card.rope.radius_m and np.median(d) < 0.0005  # on the rope: 0.3 mm from its axis at the median
    assert np.allclose(view.rough_nodes_m[:, 2], card.rope.radius_m)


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
    np.testing.assert_array_equal(nodes, sight.latest.rough_nodes_m)
    policy.rough_ok = False  # as rope-shape-mpc: it must know which node is which
    with pytest.raises(RopeUnseen, match="could not read the rope, holding still for 10 frames"):
        _drain(policy._look(pose, 0, policy._follow(observe)))
