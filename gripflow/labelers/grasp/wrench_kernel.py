"""Compiled Ferrari–Canny L1 for two soft contacts with k-sided friction pyramids, without Qhull.

The wrench set of two soft contacts is two planar k-gons (each contact's pyramid edges
``e`` map linearly to wrenches ``(e, s (p - c) x e)``, and the edges all lie on the
plane ``n . e = 1``) plus four torsion points ``±τ n1``, ``±τ n2``. A supporting
hyperplane meets a planar polygon in a face of it: nothing, a vertex, an edge or the
whole polygon. So every facet of the hull is spanned by 6 points drawn as: from each
k-gon nothing, a vertex, an edge's two ends or three fixed vertices spanning its plane,
and up to two torsion points. A few hundred candidate hyperplanes instead of a general
6-D hull: about ten times faster than Qhull on these degenerate sets (each k-gon is
coplanar, which makes Qhull merge facets), and exact (tested against Qhull and against
brute force over every 6-subset).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["two_contact_wrenches", "ferrari_canny_two", "robust_two"]


@njit(cache=True)
def _tangents(n):
    # as contacts.tangent_basis: helper x unless n is near x, then y
    if abs(n[0]) < 0.9:
        h = np.array([1.0, 0.0, 0.0])
    else:
        h = np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, h)
    t1 /= np.sqrt(t1 @ t1)
    t2 = np.cross(n, t1)
    return t1, t2


@njit(cache=True)
def two_contact_wrenches(points_m, normals, mu, k, soft_radius_m, center_m, torque_scale):
    """(2k + 4, 6) wrenches: contact 1's k edges, contact 2's k edges, then +τn1, -τn1, +τn2, -τn2."""
    w = np.zeros((2 * k + 4, 6))
    for c in range(2):
        n = normals[c] / np.sqrt(normals[c] @ normals[c])
        t1, t2 = _tangents(n)
        r = points_m[c] - center_m
        for j in range(k):
            th = 2.0 * np.pi * j / k
            e = n + mu * (np.cos(th) * t1 + np.sin(th) * t2)
            w[c * k + j, :3] = e
            w[c * k + j, 3:] = np.cross(r, e) * torque_scale
        tau = np.pi * soft_radius_m ** 2 * mu * torque_scale
        w[2 * k + 2 * c, 3:] = tau * n
        w[2 * k + 2 * c + 1, 3:] = -tau * n
    return w


@njit(cache=True)
def _facet_margin(w, idx, a, piv, u, tol, best):
    """Lower ``best`` to the origin's signed distance to the hyperplane through the 6 points ``w[idx]`` when
    it supports the set (every point on one side). ``a`` (5, 6), ``piv`` (5,), ``u`` (6,) are scratch."""
    for r in range(5):
        for j in range(6):
            a[r, j] = w[idx[r + 1], j] - w[idx[0], j]
    row = 0
    for col in range(6):
        if row == 5:
            break
        big, arg = 0.0, -1
        for r in range(row, 5):
            v = abs(a[r, col])
            if v > big:
                big, arg = v, r
        if big <= 1e-12:
            continue
        if arg != row:
            for j in range(6):
                a[row, j], a[arg, j] = a[arg, j], a[row, j]
        inv = 1.0 / a[row, col]
        for j in range(6):
            a[row, j] *= inv
        for r in range(5):
            f = a[r, col]
            if r != row and f != 0.0:
                for j in range(6):
                    a[r, j] -= f * a[row, j]
        piv[row] = col
        row += 1
    if row < 5:  # affinely dependent: no hyperplane
        return best
    free = 15 - (piv[0] + piv[1] + piv[2] + piv[3] + piv[4])  # the one column without a pivot
    for j in range(6):
        u[j] = 0.0
    u[free] = 1.0
    for r in range(5):
        u[piv[r]] = -a[r, free]
    norm = np.sqrt(u @ u)
    b = 0.0
    for j in range(6):
        u[j] /= norm
        b += u[j] * w[idx[0], j]
    lo, hi = 0.0, 0.0
    for i in range(w.shape[0]):
        s = -b
        for j in range(6):
            s += w[i, j] * u[j]
        if s < lo:
            lo = s
        if s > hi:
            hi = s
        if lo < -tol and hi > tol:
            return best  # points on both sides: not a facet
    if hi <= tol:  # every point on the side of -u: the origin lies at signed distance b inside
        return min(best, b)
    return min(best, -b)


@njit(cache=True)
def _full_rank(w, tol):
    centred = w - w.sum(axis=0) / w.shape[0]
    ev = np.linalg.eigvalsh(centred.T @ centred)  # squared singular values, ascending
    return np.sqrt(max(ev[0], 0.0)) > tol * max(np.sqrt(ev[-1]), 1e-300)


@njit(cache=True)
def ferrari_canny_two(w, k):
    """Ferrari–Canny L1 (>= 0) of a :func:`two_contact_wrenches` set: the origin's distance to the hull's
    nearest facet, 0 unless it lies strictly inside or where the set spans less than 6-D."""
    if not np.isfinite(w).all() or not _full_rank(w, 1e-9):
        return 0.0
    scale = np.abs(w).max()
    tol = 1e-10 * scale
    # each k-gon's faces: (size, first index, second, third)
    faces = np.empty((2 * k + 2, 4), dtype=np.int64)
    m = 0
    faces[m] = (0, 0, 0, 0)
    m += 1
    for j in range(k):
        faces[m] = (1, j, 0, 0)
        m += 1
    for j in range(k):
        faces[m] = (2, j, (j + 1) % k, 0)
        m += 1
    faces[m] = (3, 0, k // 3, (2 * k) // 3)
    m += 1
    # torsion subsets of size <= 3 (size, a, b, c); those of 3 hold the origin's line, for the facets through it
    tors = np.empty((15, 4), dtype=np.int64)
    t = 0
    for mask in range(16):
        size = 0
        for bit in range(4):
            if mask >> bit & 1:
                size += 1
        if size > 3:
            continue
        tors[t, 0] = size
        c = 1
        for bit in range(4):
            if mask >> bit & 1:
                tors[t, c] = 2 * k + bit
                c += 1
        t += 1
    best = np.inf
    idx = np.empty(6, dtype=np.int64)
    a = np.empty((5, 6))
    piv = np.empty(5, dtype=np.int64)
    u = np.empty(6)
    for f1 in range(m):
        for f2 in range(m):
            for q in range(t):
                if faces[f1, 0] + faces[f2, 0] + tors[q, 0] != 6:
                    continue
                c = 0
                for s in range(faces[f1, 0]):
                    idx[c] = faces[f1, 1 + s]
                    c += 1
                for s in range(faces[f2, 0]):
                    idx[c] = k + faces[f2, 1 + s]
                    c += 1
                for s in range(tors[q, 0]):
                    idx[c] = tors[q, 1 + s]
                    c += 1
                best = _facet_margin(w, idx, a, piv, u, tol, best)
    if not np.isfinite(best) or best <= tol:
        return 0.0
    return best


@njit(cache=True)
def _closure(p, n, mu):
    """Nguyen's two-contact test with the exact cone: necessary for the pyramid's closure, so a draw failing it
    scores 0 without the facet search."""
    axis = p[1] - p[0]
    length = np.sqrt(axis @ axis)
    if length < 1e-12 or mu <= 0:
        return False
    axis /= length
    cos_half = 1.0 / np.sqrt(1.0 + mu * mu)
    c1 = axis @ n[0] / np.sqrt(n[0] @ n[0])
    c2 = -(axis @ n[1]) / np.sqrt(n[1] @ n[1])
    return c1 > cos_half and c2 > cos_half


@njit(cache=True)
def robust_two(contacts_m, normals, ok, mu, k, soft_radius_m, center_m, torque_scale):
    """Mean Ferrari–Canny L1 over draws: ``contacts_m`` (S, 2, 3), ``normals`` (S, 2, 3), ``mu`` (S,);
    a draw with ``ok`` False scores 0."""
    total = 0.0
    for s in range(contacts_m.shape[0]):
        if ok[s] and _closure(contacts_m[s], normals[s], mu[s]):
            w = two_contact_wrenches(contacts_m[s], normals[s], mu[s], k, soft_radius_m, center_m, torque_scale)
            total += ferrari_canny_two(w, k)
    return total / contacts_m.shape[0]
