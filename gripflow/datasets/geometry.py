"""Pure geometry on point arrays shared by the simulator's truth and the labellers."""

from __future__ import annotations

import numpy as np

__all__ = ["polyline_length", "resample_polyline"]


def polyline_length(points: np.ndarray) -> float:
    """Total length of an (M, D) polyline."""
    pts = np.asarray(points, dtype=np.float64)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def resample_polyline(points: np.ndarray, n: int) -> np.ndarray:
    """Place ``n`` points evenly by arc length along a polyline, ends included.

    Parameters
    ----------
    points : (M, D) array_like
        Polyline vertices in order, ``M >= 2``.
    n : int
        Number of output points, ``n >= 2``.

    Returns
    -------
    (n, D) ndarray of float64

    Examples
    --------
    >>> resample_polyline([[0, 0], [2, 0], [2, 2]], 5).tolist()
    [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [2.0, 2.0]]
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or len(pts) < 2:
        raise ValueError(f"points must be (M, D) with M >= 2, got shape {pts.shape}")
    if n < 2:
        raise ValueError(f"n must be at least 2, got {n}")
    d = pts[1:] - pts[:-1]
    arc = np.concatenate([[0.0], np.cumsum(np.sqrt((d * d).sum(axis=1)))])
    targets = np.linspace(0.0, arc[-1], n)
    # the segment each target falls in, then a linear blend inside it (zero-length segments are skipped)
    j = np.minimum(np.maximum(np.searchsorted(arc, targets, side="right") - 1, 0), len(pts) - 2)
    span = arc[j + 1] - arc[j]
    f = np.divide(targets - arc[j], span, out=np.zeros_like(span), where=span > 0)
    return pts[j] + d[j] * np.minimum(np.maximum(f, 0.0), 1.0)[:, None]
