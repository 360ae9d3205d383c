"""The calibration's compiled look-up: bilinear interpolation in a regular table (numba)."""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["table_bilinear"]


@njit(cache=True)
def table_bilinear(grid, u0, v0, step, q):
    """Bilinear look-up of points (N, 2) = (u, v) in a (H, W, 2) table whose node (0, 0) sits at
    (u0, v0) with ``step`` px between nodes; NaN outside it or next to a NaN node."""
    h, w = grid.shape[0], grid.shape[1]
    out = np.full((len(q), 2), np.nan)
    for k in range(len(q)):
        fu = (q[k, 0] - u0) / step
        fv = (q[k, 1] - v0) / step
        if not (np.isfinite(fu) and np.isfinite(fv)):
            continue
        iu, iv = int(np.floor(fu)), int(np.floor(fv))
        if iu < 0 or iv < 0 or iu >= w - 1 or iv >= h - 1:
            continue
        tu, tv = fu - iu, fv - iv
        for d in range(2):
            out[k, d] = (grid[iv, iu, d] * (1 - tu) * (1 - tv) + grid[iv, iu + 1, d] * tu * (1 - tv)
                         + grid[iv + 1, iu, d] * (1 - tu) * tv + grid[iv + 1, iu + 1, d] * tu * tv)
    return out
