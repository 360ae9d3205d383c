"""Contacts as wrenches: friction cones (exact and as k-sided pyramids), soft-finger torsion, the grasp matrix.

Pure functions on arrays. A contact is a point ``p`` (m, in the object frame) with
the unit normal ``n`` pointing *into* the object (the direction the finger pushes).
Forces are in newtons, torques about the object's reference point ``c``
(its centre of mass) in newton-metres, scaled by ``torque_scale`` (1/m) where a
quality metric wants force and torque in comparable units (Dex-Net scales by the
inverse of the object's size).
"""

from __future__ import annotations

import numpy as np

__all__ = ["cone_edges", "contact_frames", "contact_wrenches", "grasp_matrix", "tangent_basis"]


def tangent_basis(normal: np.ndarray) -> np.ndarray:
    """(2, 3) two unit tangents orthogonal to the unit ``normal`` (3,) and to each other, right-handed with it."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    helper = (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0)
    t1 = np.array(_cross(n, helper))
    t1 /= np.linalg.norm(t1)
    return np.array([t1, _cross(n, t1)])


def _cross(a, b) -> tuple[float, float, float]:
    """``np.cross`` of two 3-vectors, the same products and differences, without its overhead (40 µs a call)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


def contact_frames(normals: np.ndarray) -> np.ndarray:
    """(M, 3, 3) each contact's frame as columns (normal, tangent 1, tangent 2): force = R @ (f_n, f_t1, f_t2)."""
    normals = np.atleast_2d(np.asarray(normals, dtype=np.float64))
    frames = np.empty((len(normals), 3, 3))
    for i, n in enumerate(normals):
        t = tangent_basis(n)
        frames[i] = np.stack([n / np.linalg.norm(n), t[0], t[1]], axis=1)
    return frames


def cone_edges(normal: np.ndarray, mu: float, k: int = 8) -> np.ndarray:
    """(k, 3) edges of the k-sided friction pyramid inscribed in the cone, each with unit normal component.

    Edge j is ``n + mu (cos θ_j t1 + sin θ_j t2)``, θ_j = 2πj/k: a force of unit normal magnitude on
    the cone's surface. Any force in the pyramid is a non-negative combination of the edges.
    """
    if k < 3 and not (k == 1 and mu == 0):
        raise ValueError(f"a friction pyramid needs at least 3 sides, got k={k}")
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    t = tangent_basis(n)
    if mu == 0:
        return np.repeat(n[None], k, axis=0)  # no friction: the normal alone
    theta = 2 * np.pi * np.arange(k) / k
    return n + mu * (np.cos(theta)[:, None] * t[0] + np.sin(theta)[:, None] * t[1])


def grasp_matrix(points_m: np.ndarray, center_m: np.ndarray | None = None, torque_scale: float = 1.0) -> np.ndarray:
    """(6, 3M) maps the contacts' forces (stacked, in the object frame) to the wrench on the object.

    Column block i is ``[I; torque_scale * [p_i - c]x]``: point contacts, forces only (soft-finger
    torsion is added where a metric needs it).
    """
    p = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
    c = np.zeros(3) if center_m is None else np.asarray(center_m, dtype=np.float64)
    blocks = []
    for r in p - c:
        skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        blocks.append(np.vstack([np.eye(3), torque_scale * skew]))
    return np.hstack(blocks)


def contact_wrenches(points_m: np.ndarray, normals: np.ndarray, mu: float, *, k: int = 8,
                     soft_radius_m: float = 0.0, center_m: np.ndarray | None = None,
                     torque_scale: float = 1.0) -> np.ndarray:
    """(W, 6) the primitive wrenches of the contacts: every pyramid edge, plus ± torsion for soft fingers.

    Parameters
    ----------
    points_m : (M, 3)
    normals : (M, 3) inward unit normals
    mu : float
        Friction coefficient (>= 0).
    k : int
        Sides of each friction pyramid (Dex-Net uses 8).
    soft_radius_m : float
        Soft-finger contact radius r: each contact adds ``±π r² μ n`` (a torsional moment about its
        normal, Dex-Net's soft-finger model); 0 gives point contacts.
    center_m : (3,), optional
        The torque reference (default the origin).
    torque_scale : float
        Torques are multiplied by this (1/m).

    Returns
    -------
    (M * (k + 2 if soft else k), 6) array: [force (N), scaled torque].
    """
    p = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
    n = np.atleast_2d(np.asarray(normals, dtype=np.float64))
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    c = np.zeros(3) if center_m is None else np.asarray(center_m, dtype=np.float64)
    rows = []
    for pi, ni in zip(p, n):
        edges = cone_edges(ni, mu, k)
        torques = np.cross(pi - c, edges) * torque_scale
        rows.append(np.hstack([edges, torques]))
        if soft_radius_m > 0:
            torsion = np.pi * soft_radius_m ** 2 * mu * ni * torque_scale
            rows.append(np.array([[0, 0, 0, *torsion], [0, 0, 0, *(-torsion)]]))
    return np.vstack(rows)
