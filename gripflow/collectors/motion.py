"""Sampling gripper motions (pure functions of a random generator).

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

__all__ = ["between", "grasp_angle", "interpolate", "local_heading", "random_step", "workspace_bounds"]

_THETA_MAX = math.pi - 1e-6


def workspace_bounds(card: Card) -> np.ndarray:
    """(2, 2) array ``[[x_lo, x_hi], [y_lo, y_hi]]`` the gripper may command, metres."""
    ws = card.workspace
    m = ws.margin_m
    return np.array([[ws.enclosure_x_m[0] + m, ws.enclosure_x_m[1] - m],
                     [ws.enclosure_y_m[0] + m, ws.enclosure_y_m[1] - m]])


def between(a: GripperState, b: GripperState, f: float) -> tuple[float, float, float, float]:
    """(x, y, z, θ) the share ``f`` of the way from ``a`` to ``b``: where the gripper is within one physics
    step of a transition (the opening does not move the fingers' bodies while the cell steps)."""
    return (a.x_m + (b.x_m - a.x_m) * f, a.y_m + (b.y_m - a.y_m) * f, a.z_m + (b.z_m - a.z_m) * f,
            a.theta_rad + (b.theta_rad - a.theta_rad) * f)


def interpolate(a: GripperState, b: GripperState, n: int) -> list[GripperState]:
    """``n`` poses from just after ``a`` to ``b``, linear in every coordinate."""
    out = []
    for k in range(1, n + 1):
        t = k / n
        out.append(GripperState(*(va + (vb - va) * t for va, vb in
                                  zip((a.x_m, a.y_m, a.z_m, a.theta_rad, a.opening),
                                      (b.x_m, b.y_m, b.z_m, b.theta_rad, b.opening)))))
    return out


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
