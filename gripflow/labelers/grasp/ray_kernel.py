"""Compiled ray casting against a triangle mesh: Möller–Trumbore, every ray against every face.

The meshes grasped here have a few hundred to a few thousand faces; a compiled double loop
with no temporaries beats the vectorised form (which builds (rays, faces, 3) arrays) by several
times and needs no spatial index.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["first_hits"]


@njit(cache=True)
def first_hits(v0, e1, e2, origins, directions, t_min, eps):
    """For each ray the smallest ``t > t_min`` where it meets a face, and that face (inf and -1 if none).

    ``v0``, ``e1``, ``e2`` (F, 3): each face's first corner and its two edges from it.
    """
    n_rays, n_faces = origins.shape[0], v0.shape[0]
    best_t = np.full(n_rays, np.inf)
    best_f = np.full(n_rays, -1, dtype=np.int64)
    for r in range(n_rays):
        ox, oy, oz = origins[r, 0], origins[r, 1], origins[r, 2]
        dx, dy, dz = directions[r, 0], directions[r, 1], directions[r, 2]
        for f in range(n_faces):
            ax, ay, az = e1[f, 0], e1[f, 1], e1[f, 2]
            bx, by, bz = e2[f, 0], e2[f, 1], e2[f, 2]
            px, py, pz = dy * bz - dz * by, dz * bx - dx * bz, dx * by - dy * bx  # d x e2
            det = ax * px + ay * py + az * pz
            if abs(det) <= eps:
                continue
            inv = 1.0 / det
            tx, ty, tz = ox - v0[f, 0], oy - v0[f, 1], oz - v0[f, 2]
            u = (tx * px + ty * py + tz * pz) * inv
            if u < 0.0 or u > 1.0:
                continue
            qx, qy, qz = ty * az - tz * ay, tz * ax - tx * az, tx * ay - ty * ax  # tvec x e1
            v = (dx * qx + dy * qy + dz * qz) * inv
            if v < 0.0 or u + v > 1.0:
                continue
            t = (bx * qx + by * qy + bz * qz) * inv
            if t > t_min and t < best_t[r]:
                best_t[r] = t
                best_f[r] = f
    return best_t, best_f
