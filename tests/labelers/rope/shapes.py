"""Synthetic rope masks with known centrelines, shared by the labelling tests."""

import numpy as np


def wave(n: int, x0: float, length: float, y0: float, amplitude: float, cycles: float) -> np.ndarray:
    """(n, 2) pixel points of a sine-shaped centreline from x0 over ``length`` px around row y0."""
    t = np.linspace(0, 1, n)
    return np.column_stack([x0 + length * t, y0 + amplitude * np.sin(cycles * t)])


def capsule_mask(centre: np.ndarray, radius: float, shape=(480, 640), *, ends_on_centreline: bool = False) -> np.ndarray:
    """bool mask of the pixels whose centre lies within ``radius`` of the polyline (a chain of capsules).

    With ``ends_on_centreline`` the end points are first pulled in by the radius, so that
    the mask ends exactly at the centreline's ends (as a rope's capsules do).
    """
    pts = np.asarray(centre, dtype=float).copy()
    if ends_on_centreline:
        for i, j in ((0, 1), (-1, -2)):
            d = pts[j] - pts[i]
            pts[i] += d / np.linalg.norm(d) * radius
    v, u = np.mgrid[: shape[0], : shape[1]].astype(float)
    best = np.full(shape, np.inf)
    for a, b in zip(pts[:-1], pts[1:]):
        d = b - a
        t = np.clip(((u - a[0]) * d[0] + (v - a[1]) * d[1]) / (d @ d), 0, 1)
        best = np.minimum(best, np.hypot(u - a[0] - t * d[0], v - a[1] - t * d[1]))
    return best <= radius
