"""Compiled contact search: :func:`gripflow.datasets.push.contact.find_contact` for many poses at once.

The same geometry, step for step and in the same floating-point order, as the
Python reference in :mod:`~gripflow.datasets.push.contact` (a test holds them equal);
a push model's rollout asks it for every candidate window at every step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from gripflow.datasets.push.contact import CORNER_M, PRESSED_M, FLAT_RAD, TOUCH_M

__all__ = ["find_contacts", "inside_outline", "nearest_on_outline"]

_COS_FLAT = math.cos(FLAT_RAD)


@njit(cache=True)
def nearest_on_outline(px, py, poly, n):
    """The nearest point of the closed polygon's outline (n corners) to (px, py): foot, distance, edge."""
    best_d, best_k, fx, fy = np.inf, 0, 0.0, 0.0
    for k in range(n):
        ax, ay = poly[k, 0], poly[k, 1]
        j = k + 1 if k + 1 < n else 0
        dx, dy = poly[j, 0] - ax, poly[j, 1] - ay
        t = ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)
        t = min(max(t, 0.0), 1.0)
        ux, uy = ax + t * dx, ay + t * dy
        ex, ey = ux - px, uy - py
        d = math.sqrt(ex * ex + ey * ey)
        if d < best_d:
            best_d, best_k, fx, fy = d, k, ux, uy
    return fx, fy, best_d, best_k


@njit(cache=True)
def inside_outline(px, py, poly, n):
    """Whether (px, py) lies inside the closed polygon (n corners), by crossings."""
    inside = False
    for k in range(n):
        x0, y0 = poly[k, 0], poly[k, 1]
        j = k + 1 if k + 1 < n else 0
        x1, y1 = poly[j, 0], poly[j, 1]
        if (y0 > py) != (y1 > py) and px < x0 + (py - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


@njit(cache=True)
def _one(obj, n, disc_r, pose, block_world, out):
    """Fill ``out`` (9,): found, point (2), normal (2), segment (2 x 2, NaN for none)."""
    for i in range(9):
        out[i] = np.nan
    out[0] = 0.0
    theta = pose[2] if math.isfinite(pose[2]) else 0.0
    c, s = math.cos(-theta), math.sin(-theta)
    block = np.empty((4, 2))
    for i in range(4):
        vx, vy = block_world[i, 0] - pose[0], block_world[i, 1] - pose[1]
        block[i, 0] = c * vx - s * vy
        block[i, 1] = s * vx + c * vy
    if disc_r > 0.0:
        fx, fy, dist, _ = nearest_on_outline(0.0, 0.0, block, 4)
        inside = inside_outline(0.0, 0.0, block, 4)
        gap = (-1.0 if inside else 1.0) * dist - disc_r
        if gap > TOUCH_M or inside:
            return
        norm = max(math.sqrt(fx * fx + fy * fy), 1e-12)
        nx, ny = -fx / norm, -fy / norm
        out[0], out[1], out[2], out[3], out[4] = 1.0, -nx * disc_r, -ny * disc_r, nx, ny
        return
    # the closest pair: an object corner against the block's edges, then a block corner against the object's
    best, pox, poy, kind, kk = np.inf, 0.0, 0.0, 0, 0
    for i in range(n):
        fx, fy, d, k = nearest_on_outline(obj[i, 0], obj[i, 1], block, 4)
        if d < best:
            best, pox, poy, kind, kk = d, obj[i, 0], obj[i, 1], 0, k
    for i in range(4):
        fx, fy, d, k = nearest_on_outline(block[i, 0], block[i, 1], obj, n)
        if d < best:
            best, pox, poy, kind, kk = d, fx, fy, 1, k
    if best > TOUCH_M:
        overlap = False
        for i in range(4):
            if inside_outline(block[i, 0], block[i, 1], obj, n):
                overlap = True
                break
        if not overlap:
            for i in range(n):
                if inside_outline(obj[i, 0], obj[i, 1], block, 4):
                    overlap = True
                    break
        if not overlap:
            return
    # a face of the block flat on a face of the object: the middle of their overlap
    flat_len = -1.0
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        ax, ay = obj[i, 0], obj[i, 1]
        bx, by = obj[j, 0] - ax, obj[j, 1] - ay
        length = math.sqrt(bx * bx + by * by)
        ex, ey = bx / length, by / length
        ix, iy = -ey, ex
        for q in range(4):
            r = q + 1 if q + 1 < 4 else 0
            cx, cy = block[q, 0], block[q, 1]
            gx, gy = block[r, 0] - cx, block[r, 1] - cy
            gl = math.sqrt(gx * gx + gy * gy)
            if ex * (gx / gl) + ey * (gy / gl) > -_COS_FLAT:
                continue
            dx, dy = block[r, 0], block[r, 1]
            depth = ((cx + dx) / 2 - ax) * ix + ((cy + dy) / 2 - ay) * iy
            if not (-TOUCH_M <= depth <= PRESSED_M):
                continue
            pc = (cx - ax) * ex + (cy - ay) * ey
            pd = (dx - ax) * ex + (dy - ay) * ey
            lo = max(0.0, min(pc, pd))
            hi = min(length, max(pc, pd))
            if hi - lo > 1e-4 and (flat_len < 0.0 or hi - lo > flat_len):
                flat_len = hi - lo
                out[0], out[1], out[2] = 1.0, ax + ex * (lo + hi) / 2, ay + ey * (lo + hi) / 2
                out[3], out[4] = ix, iy
                out[5], out[6], out[7], out[8] = ax + ex * lo, ay + ey * lo, ax + ex * hi, ay + ey * hi
    if flat_len >= 0.0:
        return
    if kind == 1:
        j = kk + 1 if kk + 1 < n else 0
        ax, ay, bx, by = obj[kk, 0], obj[kk, 1], obj[j, 0], obj[j, 1]
        da = math.sqrt((pox - ax) ** 2 + (poy - ay) ** 2)
        db = math.sqrt((pox - bx) ** 2 + (poy - by) ** 2)
        if min(da, db) >= CORNER_M:
            ex, ey = bx - ax, by - ay
            el = math.sqrt(ex * ex + ey * ey)
            out[0], out[1], out[2], out[3], out[4] = 1.0, pox, poy, -ey / el, ex / el
            return
    # an object corner on the block's face: the face's normal, from the block towards the object
    _, _, _, k = nearest_on_outline(pox, poy, block, 4)
    j = k + 1 if k + 1 < 4 else 0
    ex, ey = block[j, 0] - block[k, 0], block[j, 1] - block[k, 1]
    el = math.sqrt(ex * ex + ey * ey)
    out[0], out[1], out[2], out[3], out[4] = 1.0, pox, poy, ey / el, -ex / el


@njit(cache=True)
def _many(obj, n, disc_r, poses, blocks, out):
    for w in range(poses.shape[0]):
        _one(obj, n, disc_r, poses[w], blocks[w], out[w])


def find_contacts(footprint_m: np.ndarray, poses: np.ndarray, blocks_m: np.ndarray, *,
                  disc_radius_m: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The contact of one object, at each of W poses, with the fingers' block there.

    Parameters
    ----------
    footprint_m : (V, 2) ndarray
        The object's footprint (counter-clockwise), its own frame, metres (ignored for a disc).
    poses : (W, 3) ndarray
        The object's poses (x, y, θ); a NaN θ reads as 0.
    blocks_m : (W, 4, 2) ndarray
        The fingers' block at each, on the plate (counter-clockwise).
    disc_radius_m : float, optional
        A disc's radius instead of a footprint.

    Returns
    -------
    found : (W,) bool
    point_m, normal : (W, 2) ndarrays
        The contact point on the object and the unit normal into it, the object's frame (NaN where none).
    segment_m : (W, 2, 2) ndarray
        A line contact's ends on the object's face (a block face flat on it), NaN otherwise.
    """
    obj = np.ascontiguousarray(footprint_m, np.float64)
    poses = np.ascontiguousarray(poses, np.float64).reshape(-1, 3)
    blocks = np.ascontiguousarray(blocks_m, np.float64).reshape(-1, 4, 2)
    out = np.empty((len(poses), 9))
    r = float(disc_radius_m) if disc_radius_m is not None else -1.0
    _many(obj if r < 0 else np.zeros((1, 2)), len(obj) if r < 0 else 1, r, poses, blocks, out)
    found = out[:, 0] > 0.5
    return found, out[:, 1:3], out[:, 3:5], out[:, 5:9].reshape(-1, 2, 2)
