"""``np.percentile`` and ``np.median`` of float32 values, value for value, by compiled selection.

The labeller reads the mask's distance transform twice a frame from scratch (the rope's half-width,
its width along the skeleton). NumPy's two calls cost more in their own set-up than in the work;
these take the same order statistics (:func:`gripflow.labelers.rope.kernels.select_pair`) and do
NumPy's arithmetic on them in float32, as NumPy 2 does for a float32 array and a Python number (NumPy
1.x gave ``np.percentile`` in float64 there; the test compares with the NumPy installed).
"""

from __future__ import annotations

import math

import numpy as np

from gripflow.labelers.rope.kernels import select_pair

__all__ = ["median_f32", "percentile_f32"]


def percentile_f32(values: np.ndarray, q: float) -> np.float32:
    """``np.percentile(values, q)`` (linear method) of a non-empty 1-D float32 array without NaN, for a
    Python ``q`` in [0, 100]."""
    if not 0 <= q <= 100:
        raise ValueError(f"percentiles must be in the range [0, 100], got {q}")
    n = len(values)
    virtual = (n - 1) * float(np.true_divide(q, 100))
    if virtual >= n - 1:
        return np.float32(values.max())
    below = max(int(math.floor(virtual)), 0)
    gamma = virtual - below
    a, b = select_pair(values, below)
    diff = np.float32(b - a)
    t = np.float32(gamma)
    if gamma >= 0.5:
        return np.float32(b - diff * np.float32(1 - gamma))
    return np.float32(a + diff * t)


def median_f32(values: np.ndarray) -> np.float32:
    """``np.median(values)`` of a non-empty 1-D float32 array without NaN: the middle value, or the float32
    mean of the two middle ones."""
    n = len(values)
    if n % 2:
        return np.float32(select_pair(values, (n - 1) // 2)[0])
    a, b = select_pair(values, n // 2 - 1)
    return np.float32(np.float32(a + b) / np.float32(2))
