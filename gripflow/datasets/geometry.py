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
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    targets = np.linspace(0.0, arc[-1], n)
    return np.column_stack([np.interp(targets, arc, pts[:, d]) for d in range(pts.shape[1])])
