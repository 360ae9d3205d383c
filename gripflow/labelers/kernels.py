"""Compiled per-point loops of the labeller (numba), each a plain function of arrays.

These replace chains of small NumPy calls whose overhead, not arithmetic,
dominated a frame. Each is checked against its NumPy definition in the tests.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["bilinear", "cross_sections"]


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


@njit(cache=True, inline="always")
def _ropeness(b, g, r, max_warm):
    warm = min(r - b, max_warm)
    return max(b, g, r) + 3 * warm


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
    vals = np.empty(2 * reach + 1)
    for k in range(k_n):
        u, v, nu, nv = uv[k, 0], uv[k, 1], normal[k, 0], normal[k, 1]
        for j in range(2 * reach + 1):
            s = j - reach
            vals[j] = _at(inside, u + s * nu, v + s * nv)
        if vals[reach] < 0.5:
            continue
        j = reach
        while j > 0 and vals[j - 1] >= 0.5:
            j -= 1
        if j > 0:  # vals[j - 1] < 0.5 <= vals[j]
            a, b = vals[j - 1], vals[j]
            lo[k] = (j - 1 - reach) + (0.5 - a) / max(b - a, 1e-6)
        j = reach
        while j < 2 * reach and vals[j + 1] >= 0.5:
            j += 1
        if j < 2 * reach:  # vals[j] >= 0.5 > vals[j + 1]
            a, b = vals[j], vals[j + 1]
            hi[k] = (j - reach) + (a - 0.5) / max(a - b, 1e-6)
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


@njit(cache=True, inline="always")
def _score_at(image_bgr, max_warm, u, v):
    """Bilinear sample of the rope score (see :func:`rope_scores`) at (u, v); 0 outside."""
    h, w = image_bgr.shape[:2]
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
            b, g, red = np.int32(image_bgr[r, c, 0]), np.int32(image_bgr[r, c, 1]), np.int32(image_bgr[r, c, 2])
            total += wr * (fu if dc else 1.0 - fu) * _ropeness(b, g, red, max_warm)
    return total


@njit(cache=True)
def end_profile(image_bgr, max_warm, u, v, du, dv, s0, step, n):
    """A rope end's profile: the rope score of a (H, W, 3) image sampled along (du, dv) from (u, v)
    at ``s0 + i * step``, averaged over three parallel lines 1 px apart (a 3 px wide band)."""
    prof = np.empty(n)
    su, sv = -dv, du
    mw = np.int32(int(max_warm))
    for i in range(n):
        s = s0 + i * step
        total = 0.0
        for o in (-1.0, 0.0, 1.0):
            total += _score_at(image_bgr, mw, u + s * du + o * su, v + s * dv + o * sv)
        prof[i] = total / 3.0
    return prof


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
def rope_scores(image_bgr, max_warm):
    """``max(B, G, R) + 3 min(R - B, max_warm)`` per pixel of a (H, W, 3) uint8 image, as int16."""
    h, w = image_bgr.shape[:2]
    out = np.empty((h, w), np.int16)
    mw = np.int32(int(max_warm))
    for i in range(h):
        for j in range(w):
            b, g, r = np.int32(image_bgr[i, j, 0]), np.int32(image_bgr[i, j, 1]), np.int32(image_bgr[i, j, 2])
            out[i, j] = _ropeness(b, g, r, mw)
    return out


@njit(cache=True)
def rope_pixels(image_bgr, max_warm, threshold):
    """``rope_scores(image_bgr, max_warm) >= threshold`` as a (H, W) uint8 0/1 mask, in one pass."""
    h, w = image_bgr.shape[:2]
    out = np.empty((h, w), np.uint8)
    mw = np.int32(int(max_warm))
    for i in range(h):
        for j in range(w):
            b, g, r = np.int32(image_bgr[i, j, 0]), np.int32(image_bgr[i, j, 1]), np.int32(image_bgr[i, j, 2])
            out[i, j] = 1 if _ropeness(b, g, r, mw) >= threshold else 0
    return out



_OFFSETS = np.array([(-1, 0), (0, -1), (0, 1), (1, 0), (-1, -1), (-1, 1), (1, -1), (1, 1)], np.int64)


@njit(cache=True)
def skeleton_graph(skel, offsets):
    """The graph of a one-pixel-wide skeleton as arrays (see :func:`gripflow.labelers.skeleton.build_graph`).

    Returns
    -------
    rc : (K, 2) int64 pixel (row, col), row-major
    node_rc : (N, 2) float node positions (junction clusters, numbered by first pixel, then ends)
    pixels : (T,) int64 indices into ``rc``, the branches one after another
    offsets_out : (B + 1,) int64 where each branch starts in ``pixels``
    a, b : (B,) int64 the nodes each branch joins (-1: none)
    """
    h, w = skel.shape
    k_n = 0
    for i in range(h):
        for j in range(w):
            if skel[i, j]:
                k_n += 1
    rc = np.empty((k_n, 2), np.int64)
    index = np.full((h + 2, w + 2), -1, np.int64)
    k = 0
    for i in range(h):
        for j in range(w):
            if skel[i, j]:
                rc[k, 0], rc[k, 1] = i, j
                index[i + 1, j + 1] = k
                k += 1
    nbrs = np.full((k_n, 8), -1, np.int64)
    degree = np.zeros(k_n, np.int64)
    for p in range(k_n):
        for t in range(8):
            q = index[rc[p, 0] + 1 + offsets[t, 0], rc[p, 1] + 1 + offsets[t, 1]]
            if q >= 0:
                nbrs[p, degree[p]] = q
                degree[p] += 1
    node_of = np.full(k_n, -1, np.int64)
    node_rc = np.zeros((k_n + 1, 2))
    n_nodes = 0
    stack = np.empty(k_n, np.int64)
    for start in range(k_n):  # touching junction pixels (>= 3 neighbours) form one node
        if degree[start] >= 3 and node_of[start] < 0:
            node_of[start] = n_nodes
            top = 0
            stack[top] = start
            top += 1
            su = 0.0
            sv = 0.0
            m = 0
            while top > 0:
                top -= 1
                p = stack[top]
                su += rc[p, 0]
                sv += rc[p, 1]
                m += 1
                for t in range(degree[p]):
                    q = nbrs[p, t]
                    if degree[q] >= 3 and node_of[q] < 0:
                        node_of[q] = n_nodes
                        stack[top] = q
                        top += 1
            node_rc[n_nodes, 0], node_rc[n_nodes, 1] = su / m, sv / m
            n_nodes += 1
    for p in range(k_n):
        if degree[p] <= 1 and node_of[p] < 0:
            node_of[p] = n_nodes
            node_rc[n_nodes, 0], node_rc[n_nodes, 1] = rc[p, 0], rc[p, 1]
            n_nodes += 1
    visited = np.zeros(k_n, np.bool_)
    pixels = np.empty(2 * k_n + 16, np.int64)
    starts = [0]
    a_list = [0]
    b_list = [0]
    a_list.pop()
    b_list.pop()
    path = np.empty(k_n + 2, np.int64)
    used = 0
    closed = n_nodes == 0 and k_n > 0
    if closed:
        node_of[0] = 0
        node_rc[0, 0], node_rc[0, 1] = rc[0, 0], rc[0, 1]
        n_nodes = 1
    for p0 in range(k_n):
        node = node_of[p0]
        if node < 0:
            continue
        n_first = degree[p0]
        if closed:
            n_first = min(n_first, 1)
        for t in range(n_first):
            q0 = nbrs[p0, t]
            if not closed and (node_of[q0] == node or visited[q0]):
                continue
            if node_of[q0] >= 0 and not closed:
                if node < node_of[q0]:
                    pixels[used], pixels[used + 1] = p0, q0
                    used += 2
                    starts.append(used)
                    a_list.append(node)
                    b_list.append(node_of[q0])
                continue
            # walk from node pixel p0 through q0 until a node pixel (or a dead end)
            length = 2
            path[0], path[1] = p0, q0
            p = q0
            end_node = -1
            while node_of[p] < 0:
                visited[p] = True
                nxt = -1
                for s in range(degree[p]):
                    q = nbrs[p, s]
                    if q == path[length - 2]:
                        continue
                    if visited[q] and node_of[q] < 0:
                        continue
                    recent = False
                    for r in range(max(length - 3, 0), length):
                        if path[r] == q:
                            recent = True
                    if recent:
                        continue
                    nxt = q
                    break
                if nxt < 0:
                    break
                p = nxt
                path[length] = p
                length += 1
            if node_of[p] >= 0:
                end_node = node_of[p]
            if used + length > len(pixels):
                grown = np.empty(2 * (used + length), np.int64)
                grown[:used] = pixels[:used]
                pixels = grown
            pixels[used:used + length] = path[:length]
            used += length
            starts.append(used)
            a_list.append(node)
            b_list.append(end_node)
        if closed:
            break
    offsets_out = np.array(starts, np.int64)
    return rc, node_rc[:n_nodes].copy(), pixels[:used].copy(), offsets_out, np.array(a_list, np.int64), \
        np.array(b_list, np.int64)


@njit(cache=True)
def rope_pixels_sampled(image_bgr, max_warm, threshold, every):
    """:func:`rope_pixels`, and how many of the pixels on an ``every``-px grid there are and pass."""
    h, w = image_bgr.shape[:2]
    out = np.empty((h, w), np.uint8)
    mw = np.int32(int(max_warm))
    n_grid = 0
    n_pass = 0
    for i in range(h):
        on_row = i % every == 0
        for j in range(w):
            b, g, r = np.int32(image_bgr[i, j, 0]), np.int32(image_bgr[i, j, 1]), np.int32(image_bgr[i, j, 2])
            hit = _ropeness(b, g, r, mw) >= threshold
            out[i, j] = 1 if hit else 0
            if on_row and j % every == 0:
                n_grid += 1
                n_pass += hit
    return out, n_grid, n_pass


@njit(cache=True)
def red_pixels(image_bgr, near, r0, c0, hue_tol, s_min, v_min):
    """uint8 0/1 mask over ``near``'s box (top-left ``r0, c0`` in the image): pixels where ``near`` is
    set whose OpenCV 8-bit HSV (hue 0-179) lies within ``hue_tol`` of red with saturation and
    value at least ``s_min`` and ``v_min`` (``cv2.cvtColor`` then ``cv2.inRange``, per pixel)."""
    h, w = near.shape
    out = np.zeros((h, w), np.uint8)
    for i in range(h):
        for j in range(w):
            if not near[i, j]:
                continue
            b = np.int32(image_bgr[r0 + i, c0 + j, 0])
            g = np.int32(image_bgr[r0 + i, c0 + j, 1])
            r = np.int32(image_bgr[r0 + i, c0 + j, 2])
            v = max(b, g, r)
            if v < v_min:
                continue
            diff = v - min(b, g, r)
            # OpenCV's fixed-point tables: sdiv = round(255·2^12 / v), hdiv = round(180·2^12 / (6·diff))
            sdiv = int(np.floor((255 << 12) / v + 0.5)) if v else 0
            s = (diff * sdiv + (1 << 11)) >> 12
            if s < s_min:
                continue
            if v == r:
                hh = g - b
            elif v == g:
                hh = b - r + 2 * diff
            else:
                hh = r - g + 4 * diff
            hdiv = int(np.floor((180 << 12) / (6 * diff) + 0.5)) if diff else 0
            hue = (hh * hdiv + (1 << 11)) >> 12
            if hue < 0:
                hue += 180
            if hue <= hue_tol or hue >= 180 - hue_tol:
                out[i, j] = 1
    return out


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
    """One pass of :func:`gripflow.labelers.centreline.centre_on_mask`, compiled: (moved points, median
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
