"""Where the closed fingers touch the labelled object: the contact point and its normal, in the object's frame.

The closed fingers are one block (``finger_length_m`` along the gripper's θ, two
``finger_width_m`` across; the block the cell collides is :data:`BLOCK_EXTRA_M` wider on each
side, :func:`block_half_m`), known from the gripper's own state; the object's
footprint is where its labelled pose puts it. They touch when the gripper is below
the object's top and the two outlines come within :data:`TOUCH_M`. The normal is
that of the object's edge at the contact, or, where an object corner meets the
block's face, the face's.
"""

from __future__ import annotations

import math

import numpy as np

from gripflow.datasets.push.mechanics import rotate

__all__ = ["BLOCK_EXTRA_M", "CORNER_M", "FLAT_RAD", "NO_CORNER_M", "PRESSED_M", "TOUCH_M", "block_half_m",
           "block_size_m", "contact_features", "find_contact", "pusher_polygon_m"]

BLOCK_EXTRA_M = 0.0005  # the closed fingers' block is 1 mm wider than the two fingers drawn
TOUCH_M = 0.0006  # the outlines this close (the pose's error is a fifth of it) are touching
CORNER_M = 0.001  # a contact this close to an object corner is the corner's
FLAT_RAD = math.radians(3.0)
NO_CORNER_M = 0.015  # a disc's contact features: no corner nearer than this
PRESSED_M = 0.006  # a block face this far inside an object's face still lies on it  # a block face this near parallel to an object face lies flat on it


def block_half_m(gripper) -> np.ndarray:
    """(2,) the closed fingers' block's half length (along the gripper's x) and half width, m: what touches a
    pushed object."""
    return np.array([gripper.finger_length_m / 2, gripper.finger_width_m + BLOCK_EXTRA_M])


def block_size_m(gripper) -> tuple[float, float]:
    """(length, width) of the closed fingers' collision block, m: what a push dataset's provenance records."""
    half = block_half_m(gripper)
    return float(2 * half[0]), float(2 * half[1])


def pusher_polygon_m(gripper_spec, x_m: float, y_m: float, theta_rad: float) -> np.ndarray:
    """(4, 2) the closed fingers' block on the plate, counter-clockwise (``gripper_spec``: the card's gripper,
    its two fingers as drawn, which the labeller's contact test uses; or (length, width) of a block in metres,
    e.g. a dataset's recorded collision block, :func:`block_half_m`, which the models roll out against)."""
    if isinstance(gripper_spec, tuple):
        half_along, half_across = gripper_spec[0] / 2, gripper_spec[1] / 2
    else:
        half_along, half_across = gripper_spec.finger_length_m / 2, gripper_spec.finger_width_m
    local = np.array([[-half_along, -half_across], [half_along, -half_across], [half_along, half_across],
                      [-half_along, half_across]])
    return rotate(local, theta_rad) + [x_m, y_m]


def _segments_nearest(p: np.ndarray, poly: np.ndarray):
    """The nearest point of the closed polygon's outline to p (2,), the edge it lies on and its place."""
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("kj,kj->k", p - a, d) / np.einsum("kj,kj->k", d, d), 0.0, 1.0)
    foot = a + t[:, None] * d
    dist = np.linalg.norm(foot - p, axis=1)
    k = int(np.argmin(dist))
    return foot[k], float(dist[k]), k, float(t[k])


def _closest_pair(obj: np.ndarray, block: np.ndarray):
    """The closest points between two convex-or-not polygons' outlines (vertex to edge, both ways)."""
    best = (math.inf, None, None, "")
    for v in obj:  # an object corner against the block's edges
        foot, dist, k, _ = _segments_nearest(v, block)
        if dist < best[0]:
            best = (dist, v, foot, ("corner", k))
    for v in block:  # a block corner against the object's edges
        foot, dist, k, _ = _segments_nearest(v, obj)
        if dist < best[0]:
            best = (dist, foot, v, ("edge", k))
    return best


def find_contact(footprint_m: np.ndarray, pose: np.ndarray, block_m: np.ndarray, *, disc_radius_m=None,
                 segment: bool = False):
    """The contact between the object at ``pose`` and the fingers' block (4, 2), or None.

    Returns
    -------
    (point, normal) : two (2,) ndarrays in the object's frame, or None
        The contact point on the object (m) and the unit normal into it. With ``segment``, a third
        item: a line contact's two ends (2, 2) on the object's face (a block face flat on it), else None.
    """
    found = _find_contact(footprint_m, pose, block_m, disc_radius_m)
    if found is None or segment:
        return found
    return found[:2]


def _find_contact(footprint_m, pose, block_m, disc_radius_m):
    theta = 0.0 if not np.isfinite(pose[2]) else float(pose[2])
    block = rotate(np.asarray(block_m) - pose[:2], -theta)  # the block in the object's frame
    if disc_radius_m is not None:
        foot, dist, _, _ = _segments_nearest(np.zeros(2), block)
        inside = _inside(np.zeros(2), block)
        gap = (-1.0 if inside else 1.0) * dist - disc_radius_m
        if gap > TOUCH_M or inside:
            return None
        n = -foot / max(float(np.linalg.norm(foot)), 1e-12)
        return -n * disc_radius_m, n, None
    obj = np.asarray(footprint_m, np.float64)
    dist, p_obj, p_block, (kind, k) = _closest_pair(obj, block)
    if dist > TOUCH_M and not _overlap(obj, block):
        return None
    flat = _face_contact(obj, block)
    if flat is not None:  # a face of the block flat on a face of the object: the middle of their overlap
        return flat
    if kind == "edge":
        a, b = obj[k], obj[(k + 1) % len(obj)]
        near_corner = min(np.linalg.norm(p_obj - a), np.linalg.norm(p_obj - b)) < CORNER_M
        if not near_corner:
            e = (b - a) / np.linalg.norm(b - a)
            return p_obj, np.array([-e[1], e[0]]), None  # counter-clockwise footprint: left is inward
    # an object corner on the block's face: the face's normal, from the block towards the object
    _, _, k, _ = _segments_nearest(p_obj, block)
    a, b = block[k], block[(k + 1) % 4]
    e = (b - a) / np.linalg.norm(b - a)
    return p_obj, np.array([e[1], -e[0]]), None  # the block is counter-clockwise: right is outward


def _face_contact(obj: np.ndarray, block: np.ndarray):
    """A face of the block lying flat (within :data:`FLAT_RAD`) against a face of the object, within
    :data:`TOUCH_M`: the middle of their overlap on the object's face and its inward normal, else None."""
    best = None
    for i in range(len(obj)):
        a, b = obj[i], obj[(i + 1) % len(obj)]
        length = float(np.linalg.norm(b - a))
        e = (b - a) / length
        inward = np.array([-e[1], e[0]])
        for j in range(4):
            c, d = block[j], block[(j + 1) % 4]
            f = (d - c) / np.linalg.norm(d - c)
            if float(e @ f) > -math.cos(FLAT_RAD):  # faces that touch run opposite ways round
                continue
            depth = float(((c + d) / 2 - a) @ inward)  # how far the block's face is inside the object's
            if not -TOUCH_M <= depth <= PRESSED_M:  # (a rollout's fingers may have pressed in within a frame)
                continue
            lo = max(0.0, min(float((c - a) @ e), float((d - a) @ e)))
            hi = min(length, max(float((c - a) @ e), float((d - a) @ e)))
            if hi - lo > 1e-4 and (best is None or hi - lo > best[0]):
                best = (hi - lo, a + e * (lo + hi) / 2, inward, np.array([a + e * lo, a + e * hi]))
    return None if best is None else (best[1], best[2], best[3])


def _inside(p: np.ndarray, poly: np.ndarray) -> bool:
    x, y = p
    inside = False
    for (x0, y0), (x1, y1) in zip(poly, np.roll(poly, -1, axis=0)):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def _overlap(obj: np.ndarray, block: np.ndarray) -> bool:
    return any(_inside(v, obj) for v in block) or any(_inside(v, block) for v in obj)


def contact_features(footprint_m: np.ndarray, point_m: np.ndarray, block_theta_rad: np.ndarray, *,
                     disc: bool = False) -> np.ndarray:
    """(N, 3) what a contact's point and normal leave out: the fingers' block's turn in the object's frame
    (sin 4φ, cos 4φ: the square block looks the same every quarter turn) and the contact's distance to the
    footprint's nearest corner (m; a disc has none: :data:`NO_CORNER_M`, as far as a corner of the shipped
    shapes' faces gets)."""
    p = np.atleast_2d(np.asarray(point_m, np.float64))
    phi = np.asarray(block_theta_rad, np.float64).reshape(-1)
    if disc:
        corner = np.full(len(p), NO_CORNER_M)
    else:
        corner = np.linalg.norm(p[:, None, :] - np.asarray(footprint_m)[None, :, :], axis=2).min(axis=1)
    return np.column_stack([np.sin(4 * phi), np.cos(4 * phi), corner])
