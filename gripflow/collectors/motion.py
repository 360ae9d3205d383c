"""Sampling rope shapes and gripper motions (pure functions of a random generator).

Follows the CloudGripper rope protocol: grasp a node ``i_g ~ U(0, N-1)`` with
``theta_g = mod(theta_local, pi)``, rotate, move to the node, close, follow
random waypoints, release; or push the rope with the closed gripper. Every
transition between two waypoints is split into ``poses_per_transition`` poses.
"""

from __future__ import annotations

import math

import numpy as np

from gripflow.datasets.card_specs import Card
from gripflow.datasets.frames import GripperState

__all__ = ["interpolate", "local_heading", "random_step", "sample_rope_shape", "workspace_bounds"]

_THETA_MAX = math.pi - 1e-6


def workspace_bounds(card: Card) -> np.ndarray:
    """(2, 2) array ``[[x_lo, x_hi], [y_lo, y_hi]]`` the gripper may command, metres."""
    ws = card.workspace
    m = ws.margin_m
    return np.array([[ws.enclosure_x_m[0] + m, ws.enclosure_x_m[1] - m],
                     [ws.enclosure_y_m[0] + m, ws.enclosure_y_m[1] - m]])


def interpolate(a: GripperState, b: GripperState, n: int) -> list[GripperState]:
    """``n`` poses from just after ``a`` to ``b``, linear in every coordinate."""
    out = []
    for k in range(1, n + 1):
        t = k / n
        out.append(GripperState(*(va + (vb - va) * t for va, vb in
                                  zip((a.x_m, a.y_m, a.z_m, a.theta_rad, a.opening),
                                      (b.x_m, b.y_m, b.z_m, b.theta_rad, b.opening)))))
    return out


def sample_rope_shape(card: Card, rng: np.random.Generator, *, max_bend_rad: float,
                      tries: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """A random smooth rope lying inside the enclosure, no joint bent more than ``max_bend_rad``.

    Returns
    -------
    angles : (links,) ndarray
        Absolute heading of each link, rad.
    start_m : (2,) ndarray
        Position of the taped tip.
    """
    rope, ws = card.rope, card.workspace
    n, seg = rope.links, rope.length_m / rope.links
    s = (np.arange(n) + 0.5) / n
    clearance = rope.radius_m + 0.003
    lo = np.array([ws.enclosure_x_m[0], ws.enclosure_y_m[0]]) + clearance
    hi = np.array([ws.enclosure_x_m[1], ws.enclosure_y_m[1]]) - clearance
    for attempt in range(tries):
        scale = 6.0 + 30.0 * attempt / tries  # curl more if a loose shape does not fit
        amp = rng.uniform(-scale, scale, 3) / rope.length_m
        freq = rng.uniform(0.3, 2.0, 3)
        phase = rng.uniform(0, 2 * np.pi, 3)
        curvature = (amp[:, None] * np.sin(2 * np.pi * freq[:, None] * s[None, :] + phase[:, None])).sum(0)
        angles = rng.uniform(0, 2 * np.pi) + np.cumsum(curvature * seg)
        xy = np.vstack([[0.0, 0.0], np.cumsum(seg * np.column_stack([np.cos(angles), np.sin(angles)]), axis=0)])
        span = xy.max(0) - xy.min(0)
        if np.all(span < hi - lo) and np.abs(np.diff(angles)).max() <= max_bend_rad:
            offset = lo - xy.min(0) + rng.uniform(0, 1, 2) * (hi - lo - span)
            return angles, offset
    raise RuntimeError(f"card {card.name!r}: no rope shape fits the enclosure; the rope is too long for it")


def local_heading(nodes: np.ndarray, i: int) -> float:
    """Direction of the rope at node ``i`` (rad), from its neighbours."""
    a, b = nodes[max(i - 1, 0)], nodes[min(i + 1, len(nodes) - 1)]
    return math.atan2(b[1] - a[1], b[0] - a[0])


def random_step(rng: np.random.Generator, pose: GripperState, card: Card, *, rotate: bool = True) -> GripperState:
    """A random next waypoint within ``step_max_m`` of ``pose`` and inside the workspace."""
    ep = card.episode
    bounds = workspace_bounds(card)
    dist = rng.uniform(0.3, 1.0) * ep.step_max_m
    ang = rng.uniform(0, 2 * np.pi)
    x = float(np.clip(pose.x_m + dist * math.cos(ang), *bounds[0]))
    y = float(np.clip(pose.y_m + dist * math.sin(ang), *bounds[1]))
    theta = pose.theta_rad
    if rotate:
        theta = float(np.clip(theta + rng.uniform(-ep.rotation_max_rad, ep.rotation_max_rad), 0.0, _THETA_MAX))
    return GripperState(x, y, pose.z_m, theta, pose.opening)


def grasp_angle(theta_local: float) -> float:
    """``theta_g = mod(theta_local, pi)``: the gripper's x-axis along the rope."""
    return float(theta_local % math.pi)  # Python's % already lands in [0, pi) for negative angles
