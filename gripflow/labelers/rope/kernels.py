"""Compiled per-point loops of the labeller along a centreline (numba), each a plain function of arrays.

These replace chains of small NumPy calls whose overhead, not arithmetic,
dominated a frame. Each is checked against its NumPy definition in the tests.
Colour tests per pixel live in :mod:`gripflow.labelers.rope.pixel_kernels`, the
skeleton walk in :mod:`gripflow.labelers.rope.graph_kernel`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["arc_lengths", "bilinear", "centre_step", "circle_span_middle", "cross_sections", "end_distances",
           "end_tangent", "fit_cap", "gaussian_smooth", "gaussian_smooth2", "march_to_edge", "resample",
           "respace_kernel", "select_pair"]


@njit(cache=True, inline="always")
def _at(image, u, v):
    """Bilinear sample of a float32 image at (u, v) = (column, row) pixel centres; 0 outside."""
    h, w = image.shape
    c0 = int(np.floor(u))
    r0 = int(np.floor(v))
    fu = u - c0
    fv = v - r0
    total = 0.0
    for dr in range(2):
        r = r0 + dr
        if r < 0 or r >= h:
            continue
        wr = fv if dr else 1.0 - fv
        for dc in range(2):
            c = c0 + dc
            if c < 0 or c >= w:
                continue
            total += wr * (fu if dc else 1.0 - fu) * image[r, c]
    return total


@njit(cache=True)
def bilinear(image, uv):
    """Bilinear samples (K,) of a float32 image at points (K, 2) = (u, v); 0 outside."""
    out = np.empty(len(uv))
    for k in range(len(uv)):
        out[k] = _at(image, uv[k, 0], uv[k, 1])
    return out


@njit(cache=True)
def cross_sections(inside, uv, normal, reach):
    """The mask's cross-section through each point of a centreline, along its normal.

    Parameters
    ----------
    inside : (H, W) float32 0/1 mask
    uv : (K, 2) points (u, v); normal : (K, 2) unit normals
    reach : int
        Samples run from ``-reach`` to ``+reach`` px in 1 px steps.

    Returns
    -------
    lo, hi : (K,) float
        Where the section's edges cross 0.5 (px along the normal, sub-pixel); NaN where the
        point is off the mask or an edge lies beyond the reach.
    """
    k_n = len(uv)
    lo = np.full(k_n, np.nan)
    hi = np.full(k_n, np.nan)
    for k in range(k_n):
        # walk out from the point each way, sampling only up to the first sample off the mask
        u, v, nu, nv = uv[k, 0], uv[k, 1], normal[k, 0], normal[k, 1]
        here = _at(inside, u + 0 * nu, v + 0 * nv)  # (as the other samples: NaN for a NaN normal)
        if here < 0.5:
            continue
        s, b = 0, here
        while s > -reach:
            a = _at(inside, u + (s - 1) * nu, v + (s - 1) * nv)
            if a < 0.5:  # a < 0.5 <= b
                lo[k] = (s - 1) + (0.5 - a) / max(b - a, 1e-6)
                break
            s, b = s - 1, a
        s, a = 0, here
        while s < reach:
            b = _at(inside, u + (s + 1) * nu, v + (s + 1) * nv)
            if b < 0.5:  # a >= 0.5 > b
                hi[k] = s + (a - 0.5) / max(a - b, 1e-6)
                break
            s, a = s + 1, b
    return lo, hi


@njit(cache=True)
def arc_lengths(path):
    """Cumulative arc length (K,) of a polyline (K, 2), from 0."""
    arc = np.empty(len(path))
    arc[0] = 0.0
    for k in range(1, len(path)):
        arc[k] = arc[k - 1] + np.hypot(path[k, 0] - path[k - 1, 0], path[k, 1] - path[k - 1, 1])
    return arc


@njit(cache=True)
def resample(path, n):
    """``n`` points evenly by arc length along a polyline (K, 2), ends included
    (:func:`gripflow.datasets.geometry.resample_polyline`, compiled)."""
    arc = arc_lengths(path)
    out = np.empty((n, 2))
    total = arc[-1]
    j = 0
    last = len(path) - 2
    for i in range(n):
        t = total * i / (n - 1) if n > 1 else 0.0
        while j < last and arc[j + 1] <= t:
            j += 1
        span = arc[j + 1] - arc[j]
        f = (t - arc[j]) / span if span > 0 else 0.0
        f = min(max(f, 0.0), 1.0)
        out[i, 0] = path[j, 0] + (path[j + 1, 0] - path[j, 0]) * f
        out[i, 1] = path[j, 1] + (path[j + 1, 1] - path[j, 1]) * f
    return out


@njit(cache=True)
def march_to_edge(inside, u, v, du, dv, t_max, step):
    """Distance from (u, v) along the unit direction (du, dv) to where the mask falls below 0.5
    (sub-pixel); -1 when it is below at the start or stays above up to ``t_max``."""
    prev = _at(inside, u, v)
    if prev < 0.5:
        return -1.0
    t = step
    while t <= t_max + 1e-9:
        val = _at(inside, u + t * du, v + t * dv)
        if val < 0.5:
            return t - step + step * (prev - 0.5) / max(prev - val, 1e-6)
        prev = val
        t += step
    return -1.0


@njit(cache=True)
def fit_cap(boundary, cu, cv, du, dv, radius):
    """A circle fitted to the outline points (M, 2) near a rope end's cap.

    The points within 1.6 radii of the guessed cap centre (cu, cv) and not more than a
    quarter radius behind it along the outward direction (du, dv) are fitted
    (algebraic least squares). Returns (ok, centre u, centre v, radius, arc u, arc v):
    the arc vector runs from the centre to those points' centroid.
    """
    sxx = sxy = sx = syy = sy = s1 = 0.0
    bx = by = b1 = 0.0
    mx = my = 0.0
    for k in range(len(boundary)):
        x, y = boundary[k, 0], boundary[k, 1]
        rx, ry = x - cu, y - cv
        if np.hypot(rx, ry) < 1.6 * radius and rx * du + ry * dv > -0.25 * radius:
            q = x * x + y * y
            sxx += x * x
            sxy += x * y
            sx += x
            syy += y * y
            sy += y
            s1 += 1.0
            bx += x * q
            by += y * q
            b1 += q
            mx += x
            my += y
    if s1 < 8:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    a = np.array([[sxx, sxy, sx], [sxy, syy, sy], [sx, sy, s1]])
    rhs = np.array([bx, by, b1])
    if abs(np.linalg.det(a)) < 1e-9:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    sol = np.linalg.solve(a, rhs)
    c_u, c_v = sol[0] / 2, sol[1] / 2
    r = np.sqrt(max(sol[2] + c_u * c_u + c_v * c_v, 0.0))
    return True, c_u, c_v, r, mx / s1 - c_u, my / s1 - c_v


@njit(cache=True)
def circle_span_middle(boundary, c_u, c_v, r, base, tol):
    """The middle angle (rad) of the outline points lying on the circle (within ``tol`` px) within
    135 degrees of the angle ``base``; NaN when fewer than 8 do."""
    lo, hi, count = np.inf, -np.inf, 0
    for k in range(len(boundary)):
        rx, ry = boundary[k, 0] - c_u, boundary[k, 1] - c_v
        if abs(np.hypot(rx, ry) - r) >= tol:
            continue
        a = (np.arctan2(ry, rx) - base + np.pi) % (2 * np.pi) - np.pi
        if abs(a) < 0.75 * np.pi:
            lo, hi, count = min(lo, a), max(hi, a), count + 1
    if count < 8:
        return np.nan
    return base + 0.5 * (lo + hi)


@njit(cache=True)
def end_distances(path, tu, tv, stretch):
    """Distance (px) from the point (tu, tv) to a polyline's first and to its last ``stretch`` of arc."""
    arc = arc_lengths(path)
    head = tail = np.inf
    for k in range(len(path)):
        d = np.hypot(path[k, 0] - tu, path[k, 1] - tv)
        if arc[k] <= stretch:
            head = min(head, d)
        if arc[k] >= arc[-1] - stretch:
            tail = min(tail, d)
    return head, tail


@njit(cache=True)
def _gaussian_weights(sigma):
    radius = int(4.0 * sigma + 0.5)
    weights = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    return weights / weights.sum(), radius


@njit(cache=True)
def gaussian_smooth(x, sigma):
    """``scipy.ndimage.gaussian_filter1d(x, sigma, mode="nearest")`` of a (K,) array."""
    weights, radius = _gaussian_weights(sigma)
    n = len(x)
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for t in range(2 * radius + 1):
            acc += weights[t] * x[min(max(i + t - radius, 0), n - 1)]
        out[i] = acc
    return out


@njit(cache=True)
def gaussian_smooth2(x, sigma):
    """``scipy.ndimage.gaussian_filter1d(x, sigma, axis=0, mode="nearest")`` of a (K, 2) array."""
    weights, radius = _gaussian_weights(sigma)
    n = len(x)
    out = np.zeros((n, 2))
    for i in range(n):
        a0 = 0.0
        a1 = 0.0
        for t in range(2 * radius + 1):
            j = min(max(i + t - radius, 0), n - 1)
            a0 += weights[t] * x[j, 0]
            a1 += weights[t] * x[j, 1]
        out[i, 0], out[i, 1] = a0, a1
    return out


@njit(cache=True)
def centre_step(inside, uv, width):
    """One pass of :func:`gripflow.labelers.rope.centreline.centre_on_mask`, compiled: (moved points, median
    section width, whether any section was clean)."""
    k_n = len(uv)
    grad = np.empty((k_n, 2))
    for i in range(k_n):
        lo, hi = max(i - 1, 0), min(i + 1, k_n - 1)
        span = hi - lo
        grad[i, 0] = (uv[hi, 0] - uv[lo, 0]) / span if span else 0.0
        grad[i, 1] = (uv[hi, 1] - uv[lo, 1]) / span if span else 0.0
    t = gaussian_smooth2(grad, max(width / 4, 1.0))
    normal = np.empty((k_n, 2))
    for i in range(k_n):
        m = max(np.hypot(t[i, 0], t[i, 1]), 1e-12)
        normal[i, 0], normal[i, 1] = -t[i, 1] / m, t[i, 0] / m
    reach = int(np.ceil(0.8 * width + 2.0))
    lo_s, hi_s = cross_sections(inside, uv, normal, reach)
    good = np.zeros(k_n, np.bool_)
    n_good = 0
    for i in range(k_n):
        sec = hi_s[i] - lo_s[i]
        if np.isfinite(sec) and 0.3 * width < sec < 1.3 * width:
            good[i] = True
            n_good += 1
    if n_good == 0:
        return uv.copy(), width, False
    rows = np.empty(n_good, np.int64)
    mids = np.empty(n_good)
    secs = np.empty(n_good)
    m = 0
    for i in range(k_n):
        if good[i]:
            rows[m], mids[m], secs[m] = i, 0.5 * (lo_s[i] + hi_s[i]), hi_s[i] - lo_s[i]
            m += 1
    offset = np.interp(np.arange(k_n).astype(np.float64), rows.astype(np.float64), mids)
    offset = gaussian_smooth(offset, 1.5)
    out = np.empty((k_n, 2))
    for i in range(k_n):
        out[i, 0] = uv[i, 0] + offset[i] * normal[i, 0]
        out[i, 1] = uv[i, 1] + offset[i] * normal[i, 1]
    return out, np.median(secs), True


@njit(cache=True)
def respace_kernel(dense, sub, world, n_nodes):
    """:func:`gripflow.labelers.rope.world.respace_in_world`'s arithmetic: ``n_nodes`` points (n_nodes, 2)
    evenly spaced in world arc length along the dense path (K, 2), given the world points (S, 2) of its
    points ``sub`` (S,: 0 first, K - 1 last), that length (m), and whether any step is calibrated (when
    none is: NaN nodes and length, False).

    Each step between looked-up points has a scale (m per px); an uncalibrated step (NaN) takes the
    nearest calibrated one's, the world arc length is carried onto the dense path by its own arc length.
    """
    dense_arc = arc_lengths(dense)
    n_sub = len(sub)
    step_px = np.empty(n_sub - 1)
    good_idx = np.empty(n_sub - 1)
    good_val = np.empty(n_sub - 1)
    n_good = 0
    for k in range(n_sub - 1):
        a, b = sub[k], sub[k + 1]
        dx, dy = dense[b, 0] - dense[a, 0], dense[b, 1] - dense[a, 1]
        step_px[k] = np.sqrt(dx * dx + dy * dy)
        wx, wy = world[k + 1, 0] - world[k, 0], world[k + 1, 1] - world[k, 1]
        step_m = np.sqrt(wx * wx + wy * wy)
        if np.isfinite(step_m) and step_px[k] > 0:
            good_idx[n_good] = k
            good_val[n_good] = step_m / step_px[k]
            n_good += 1
    out = np.full((n_nodes, 2), np.nan)
    if n_good == 0:
        return out, np.nan, False
    idx = np.arange(n_sub - 1).astype(np.float64)
    scale = np.interp(idx, good_idx[:n_good], good_val[:n_good])  # nearest calibrated scale beyond the ends
    arc_sub = np.empty(n_sub)
    arc_sub[0] = 0.0
    for k in range(n_sub - 1):
        arc_sub[k + 1] = arc_sub[k] + step_px[k] * scale[k]
    sub_arc = np.empty(n_sub)
    for k in range(n_sub):
        sub_arc[k] = dense_arc[sub[k]]
    arc = np.interp(dense_arc, sub_arc, arc_sub)
    targets = np.linspace(0.0, arc[-1], n_nodes)
    out[:, 0] = np.interp(targets, arc, dense[:, 0].copy())
    out[:, 1] = np.interp(targets, arc, dense[:, 1].copy())
    return out, arc[-1], True


@njit(cache=True)
def end_tangent(path, reach, first):
    """A path's end direction over its last ``reach`` px of arc, unnormalised: its last point less the point
    where that stretch begins (``first``: the same for its first point, the path read backwards, with
    the arc lengths summed from that end). (0, 0) for a path of fewer than 2 points.
    (:func:`gripflow.labelers.rope.centreline.extend_end`'s direction, without reversing the path.)"""
    k_n = len(path)
    if k_n < 2:
        return 0.0, 0.0
    arc = np.empty(k_n)
    arc[0] = 0.0
    for k in range(1, k_n):
        a = k_n - k if first else k - 1
        b = k_n - 1 - k if first else k
        arc[k] = arc[k - 1] + np.hypot(path[b, 0] - path[a, 0], path[b, 1] - path[a, 1])
    j = np.searchsorted(arc, arc[-1] - reach)
    j = min(max(j, 0), k_n - 2)
    last = 0 if first else k_n - 1
    pj = k_n - 1 - j if first else j
    return path[last, 0] - path[pj, 0], path[last, 1] - path[pj, 1]


@njit(cache=True)
def select_pair(values, k):
    """``np.sort(values)[k]`` and ``[k + 1]`` (the last value again where k is the last index) of a 1-D array,
    by selection on a copy (three-way partitions: distances repeat a lot), in linear time."""
    a = values.copy()
    n = len(a)
    lo, hi = 0, n - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        lt, i, gt = lo, lo, hi
        while i <= gt:  # a[lo:lt] < pivot, a[lt:i] == pivot, a[gt + 1:hi + 1] > pivot
            x = a[i]
            if x < pivot:
                a[i], a[lt] = a[lt], x
                lt += 1
                i += 1
            elif x > pivot:
                a[i], a[gt] = a[gt], x
                gt -= 1
            else:
                i += 1
        if k < lt:
            hi = lt - 1
        elif k > gt:
            lo = gt + 1
        else:
            lo = hi = k
            a[k] = pivot
            break
    first = a[k]
    if k + 1 >= n:
        return first, first
    second = a[k + 1]
    for j in range(k + 1, n):  # everything past k is at least a[k]: the next order statistic is their least
        if a[j] < second:
            second = a[j]
    return first, second
