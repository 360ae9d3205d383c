"""Baselines every rope-dynamics model must beat, on the same windows.

- static rope: ``X^{t+k} = X^t``;
- rigid follow: while a node is grasped the whole rope moves rigidly with the
  gripper (its translation and its rotation); otherwise it stays where it is.

All arrays are normalised as the dataset stores them; ``scale_m`` (the
enclosure's size in metres along x and y) makes the rotation metric when the
normalisation is anisotropic.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rigid_follow", "static_rope"]


def static_rope(nodes: np.ndarray, horizon: int) -> np.ndarray:
    """(B, N, 2) → (B, T, N, 2): the rope does not move."""
    return np.repeat(np.asarray(nodes)[:, None], horizon, axis=1)


def rigid_follow(nodes: np.ndarray, grasp: np.ndarray, actions: np.ndarray, gripper: np.ndarray | None = None,
                 scale_m: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """The rope carried rigidly by the gripper while grasped.

    Parameters
    ----------
    nodes : (B, N, 2) array
        X^t.
    grasp : (B, N) array
        One-hot grasped node (all zero: not grasped → static).
    actions : (B, T+1, 3) array
        a^{t:t+T}; a^{t+k-1} is the gripper pose (x, y, θ/π) at frame t+k.
    gripper : (B, 3) array, optional
        The gripper pose at t (``observation.state``). Without it the grasped
        node stands for the gripper position and a^t for its angle.
    scale_m : (2,) metres per normalised unit along x and y.

    Returns
    -------
    (B, T, N, 2) array
    """
    nodes = np.asarray(nodes, np.float64)
    actions = np.asarray(actions, np.float64)
    grasp = np.asarray(grasp)
    b, n = nodes.shape[:2]
    horizon = actions.shape[1] - 1
    s = np.asarray(scale_m, np.float64)
    held = grasp.max(axis=1) > 0
    g = np.argmax(grasp, axis=1)
    if gripper is not None:
        p0, th0 = np.asarray(gripper, np.float64)[:, :2], np.asarray(gripper, np.float64)[:, 2] * math.pi
    else:
        p0, th0 = nodes[np.arange(b), g], actions[:, 0, 2] * math.pi
    pk = actions[:, :horizon, :2] * s  # (B, T, 2)
    # the gripper turns through the raw difference: its angle lives in [0, π) and is interpolated linearly
    d = actions[:, :horizon, 2] * math.pi - th0[:, None]
    c, sn = np.cos(d), np.sin(d)
    rel = nodes * s - (p0 * s)[:, None]  # (B, N, 2)
    x = c[:, :, None] * rel[:, None, :, 0] - sn[:, :, None] * rel[:, None, :, 1]
    y = sn[:, :, None] * rel[:, None, :, 0] + c[:, :, None] * rel[:, None, :, 1]
    moved = (np.stack([x, y], axis=-1) + pk[:, :, None]) / s
    out = static_rope(nodes, horizon)
    out[held] = moved[held]
    return out.astype(np.float32)
