"""Gripper motions: interpolation, random waypoints inside the workspace, the grasp angle."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gripflow.collectors.motion import grasp_angle, interpolate, random_step, workspace_bounds
from gripflow.datasets import GripperState, load_card

CARD = load_card("rope-standard")


def test_interpolate_ends_at_the_target_in_equal_steps():
    a, b = GripperState(0.0, 0.0, 0.02, 0.0, 1.0), GripperState(0.1, 0.05, 0.0, 1.0, 0.0)
    poses = interpolate(a, b, 4)
    assert len(poses) == 4 and poses[-1] == b
    xs = np.array([p.x_m for p in [a, *poses]])
    np.testing.assert_allclose(np.diff(xs), 0.025)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.floats(0.0, 0.22), st.floats(0.0, 0.16), st.floats(0.0, math.pi - 1e-6))
def test_random_steps_stay_inside_the_workspace_and_within_a_step(seed, x, y, theta):
    b = workspace_bounds(CARD)
    x, y = float(np.clip(x, *b[0])), float(np.clip(y, *b[1]))
    pose = GripperState(x, y, 0.0, theta, 0.3)
    nxt = random_step(np.random.default_rng(seed), pose, CARD)
    assert b[0, 0] <= nxt.x_m <= b[0, 1] and b[1, 0] <= nxt.y_m <= b[1, 1]
    assert math.hypot(nxt.x_m - x, nxt.y_m - y) <= CARD.episode.step_max_m + 1e-12
    assert 0.0 <= nxt.theta_rad < math.pi and abs(nxt.theta_rad - theta) <= CARD.episode.rotation_max_rad + 1e-12
    assert (nxt.z_m, nxt.opening) == (0.0, 0.3)


def test_the_grasp_angle_is_the_local_heading_modulo_pi():
    for heading in (-3.0, -0.1, 0.0, 1.0, 3.1, 7.0):
        g = grasp_angle(heading)
        assert 0.0 <= g < math.pi and math.isclose(math.sin(g - heading), 0.0, abs_tol=1e-12)
