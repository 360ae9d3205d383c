"""Compiled per-pixel colour tests of the labeller (numba): the rope score and the red tape.

Each is checked against its OpenCV or NumPy definition in the tests.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from gripflow.labelers.rope.kernels import _at

__all__ = ["end_edge_offset", "end_profile", "grid_pass_count", "grid_score_counts", "grid_score_percentiles",
           "red_pixels", "rope_pixels", "rope_pixels_box", "rope_scores", "select_components", "shrink4"]


@njit(cache=True, inline="always")
def _ropeness(b, g, r, max_warm):
    warm = min(r - b, max_warm)
    return max(b, g, r) + 3 * warm


@njit(cache=True, inline="always")
def _score(flat, k, mw):
    """The rope score of pixel ``k`` of a flat BGR byte array (branch-free: the loop vectorises)."""
    b = np.int32(flat[3 * k])
    g = np.int32(flat[3 * k + 1])
    r = np.int32(flat[3 * k + 2])
    m = b if b > g else g
    m = m if m > r else r
    d = r - b
    d = d if d < mw else mw
    return m + 3 * d


@njit(cache=True)
def end_profile(image_bgr, max_warm, u, v, du, dv, s0, step, n):
    """A rope end's profile: the rope score of a (H, W, 3) image sampled along (du, dv) from (u, v)
    at ``s0 + i * step``, averaged over three parallel lines 1 px apart (a 3 px wide band); 0 outside
    the image. The score is computed only in the band's box."""
    su, sv = -dv, du
    ends_u = (u + s0 * du, u + (s0 + (n - 1) * step) * du)
    ends_v = (v + s0 * dv, v + (s0 + (n - 1) * step) * dv)
    h, w = image_bgr.shape[:2]
    c0 = max(int(np.floor(min(ends_u))) - 2, 0)
    r0 = max(int(np.floor(min(ends_v))) - 2, 0)
    c1 = min(int(np.ceil(max(ends_u))) + 3, w)
    r1 = min(int(np.ceil(max(ends_v))) + 3, h)
    prof = np.zeros(n)
    if c1 <= c0 or r1 <= r0:
        return prof
    window = rope_scores(image_bgr[r0:r1, c0:c1], max_warm).astype(np.float64)
    for i in range(n):
        s = s0 + i * step
        total = 0.0
        for o in (-1.0, 0.0, 1.0):
            total += _at(window, u + s * du + o * su - c0, v + s * dv + o * sv - r0)
        prof[i] = total / 3.0
    return prof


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
    """``rope_scores(image_bgr, max_warm) >= threshold`` as a (H, W) uint8 0/1 mask, in one pass.

    ``image_bgr`` must be C-contiguous.
    """
    h, w = image_bgr.shape[:2]
    flat = image_bgr.reshape(h * w * 3)  # flat bytes: the loop vectorises
    out = np.empty(h * w, np.uint8)
    mw = np.int32(int(max_warm))
    least = np.int32(np.ceil(threshold))  # the scores are integers
    for k in range(h * w):
        out[k] = _score(flat, k, mw) >= least
    return out.reshape(h, w)


@njit(cache=True)
def rope_pixels_box(image_bgr, max_warm, threshold, y0, y1, x0, x1):
    """:func:`rope_pixels` of the box ``y0:y1, x0:x1`` of a (H, W, 3) image only: a (y1 - y0, x1 - x0) uint8
    0/1 mask, without the rest of the image. ``image_bgr`` must be C-contiguous."""
    w = image_bgr.shape[1]
    out = np.empty((y1 - y0, x1 - x0), np.uint8)
    mw = np.int32(int(max_warm))
    least = np.int32(np.ceil(threshold))
    for i in range(y1 - y0):
        flat = image_bgr[y0 + i].reshape(w * 3)  # one row's flat bytes: the loop vectorises
        for j in range(x1 - x0):
            out[i, j] = _score(flat, x0 + j, mw) >= least
    return out


@njit(cache=True)
def grid_pass_count(image_bgr, max_warm, threshold, every):
    """How many pixels the ``every``-px grid of a (H, W, 3) image holds (rows and columns 0, every, 2 every, ...)
    and how many of them score at least ``threshold`` (without scoring the rest of the image)."""
    h, w = image_bgr.shape[:2]
    mw = np.int32(int(max_warm))
    least = np.int32(np.ceil(threshold))
    n_grid = 0
    n_pass = 0
    for i in range(0, h, every):
        for j in range(0, w, every):
            b = np.int32(image_bgr[i, j, 0])
            g = np.int32(image_bgr[i, j, 1])
            r = np.int32(image_bgr[i, j, 2])
            n_grid += 1
            n_pass += _ropeness(b, g, r, mw) >= least
    return n_grid, n_pass


@njit(cache=True)
def grid_score_counts(image_bgr, max_warm, every):
    """The rope scores of the ``every``-px grid of a (H, W, 3) image as a histogram: ``counts[k]`` pixels
    score ``lowest + k`` (the scores are integers; the histogram spans the grid's own lowest to highest);
    returns ``(counts, lowest)``."""
    h, w = image_bgr.shape[:2]
    mw = np.int32(int(max_warm))
    lo = np.int64(2 ** 62)
    hi = np.int64(-(2 ** 62))
    for i in range(0, h, every):
        for j in range(0, w, every):
            s = _ropeness(np.int32(image_bgr[i, j, 0]), np.int32(image_bgr[i, j, 1]), np.int32(image_bgr[i, j, 2]), mw)
            lo = min(lo, np.int64(s))
            hi = max(hi, np.int64(s))
    counts = np.zeros(max(hi - lo + 1, 0), np.int64)
    for i in range(0, h, every):
        for j in range(0, w, every):
            s = _ropeness(np.int32(image_bgr[i, j, 0]), np.int32(image_bgr[i, j, 1]), np.int32(image_bgr[i, j, 2]), mw)
            counts[s - lo] += 1
    return counts, lo


def grid_score_percentiles(image_bgr: np.ndarray, max_warm: float, every: int, percentiles) -> np.ndarray:
    """``np.percentile(rope_scores(image_bgr[::every, ::every], max_warm), percentiles)``, exactly (its linear
    method, value for value), from :func:`grid_score_counts`: no copy of the strided grid, no partition."""
    counts, lowest = grid_score_counts(image_bgr, max_warm, every)
    n = int(counts.sum())
    if n == 0:
        raise ValueError("no pixels to take percentiles of")
    cum = np.cumsum(counts)
    q = np.true_divide(np.asanyarray(percentiles), 100)  # as np.percentile
    virtual = (n - 1) * q
    prev = np.floor(virtual)
    nxt = prev + 1
    above = virtual >= n - 1  # (q lies in [0, 1]: never below the first)
    prev[above], nxt[above] = n - 1, n - 1
    prev_i, next_i = prev.astype(np.intp), nxt.astype(np.intp)
    gamma = virtual - np.where(above, -1, prev_i)  # np.percentile's gamma (its index -1 past the end)
    # the k-th smallest score: the first histogram bin whose running count passes k
    a = (lowest + np.searchsorted(cum, prev_i, side="right")).astype(np.float64)
    b = (lowest + np.searchsorted(cum, next_i, side="right")).astype(np.float64)
    diff = b - a
    return np.where(gamma >= 0.5, b - diff * (1 - gamma), a + diff * gamma)


def _hsv_divisors(scale: int) -> np.ndarray:
    """OpenCV's fixed-point division tables for 8-bit HSV: ``round(scale * 2^12 / d)`` for d = 0..255 (0 at 0)."""
    d = np.arange(256, dtype=np.float64)
    with np.errstate(divide="ignore"):
        out = np.floor((scale << 12) / d + 0.5)
    out[0] = 0
    return out.astype(np.int64)


_SDIV = _hsv_divisors(255)  # saturation: 255 * 2^12 / v
_HDIV = _hsv_divisors(30)  # hue: 180 * 2^12 / (6 diff)


@njit(cache=True)
def red_pixels(image_bgr, near, r0, c0, hue_tol, s_min, v_min):
    """uint8 0/1 mask over ``near``'s box (top-left ``r0, c0`` in the image): pixels where ``near`` is
    set whose OpenCV 8-bit HSV (hue 0-179) lies within ``hue_tol`` of red with saturation and
    value at least ``s_min`` and ``v_min`` (``cv2.cvtColor`` then ``cv2.inRange``, per pixel)."""
    h, w = near.shape
    out = np.zeros((h, w), np.uint8)
    sdiv_of, hdiv_of = _SDIV, _HDIV
    for i in range(h):
        for j in range(w):
            if not near[i, j]:
                continue
            b = np.int64(image_bgr[r0 + i, c0 + j, 0])
            g = np.int64(image_bgr[r0 + i, c0 + j, 1])
            r = np.int64(image_bgr[r0 + i, c0 + j, 2])
            v = max(b, g, r)
            if v < v_min:
                continue
            diff = v - min(b, g, r)
            # OpenCV's fixed-point tables: sdiv = round(255·2^12 / v), hdiv = round(180·2^12 / (6·diff))
            s = (diff * sdiv_of[v] + (1 << 11)) >> 12
            if s < s_min:
                continue
            if v == r:
                hh = g - b
            elif v == g:
                hh = b - r + 2 * diff
            else:
                hh = r - g + 4 * diff
            hue = (hh * hdiv_of[diff] + (1 << 11)) >> 12
            if hue < 0:
                hue += 180
            if hue <= hue_tol or hue >= 180 - hue_tol:
                out[i, j] = 1
    return out


@njit(cache=True)
def select_components(raw, labels_small, ids, ys0, ys1, xs0, xs1, y0, y1, x0, x1):
    """The full-size pixels of ``raw`` (uint8 0/1) in rows ``y0:y1``, columns ``x0:x1`` that lie in the chosen
    components of its 4x smaller copy: as a bool (y1 - y0, x1 - x0) crop.

    The components are ``labels_small``'s ``ids`` in its box ``ys0:ys1, xs0:xs1``, grown by one small pixel
    (a 3x3 dilation, nothing beyond the box) and scaled back up by 4 (nearest; the last small row and column
    carry on to ``y1`` and ``x1``): ``cv2.dilate``, ``cv2.resize(INTER_NEAREST)`` and an edge pad, in one pass.
    """
    sh, sw = ys1 - ys0, xs1 - xs0
    chosen = np.zeros((sh, sw), np.uint8)
    for i in range(sh):
        for j in range(sw):
            lab = labels_small[ys0 + i, xs0 + j]
            for k in range(len(ids)):
                if lab == ids[k]:
                    chosen[i, j] = 1
                    break
    sel = np.zeros((sh, sw), np.uint8)
    for i in range(sh):
        for j in range(sw):
            if chosen[i, j]:
                for a in range(max(i - 1, 0), min(i + 2, sh)):
                    for b in range(max(j - 1, 0), min(j + 2, sw)):
                        sel[a, b] = 1
    out = np.zeros((y1 - y0, x1 - x0), np.bool_)
    for i in range(y1 - y0):
        si = min(i // 4, sh - 1)
        for sj in range(sw):
            if not sel[si, sj]:
                continue  # (most of the box is not the rope)
            j_end = x1 - x0 if sj == sw - 1 else 4 * sj + 4
            for j in range(4 * sj, j_end):
                out[i, j] = raw[y0 + i, x0 + j] != 0
    return out


@njit(cache=True)
def end_edge_offset(image_bgr, max_warm, u, v, du, dv, s, inside_at, outside_at, last_at):
    """Where a rope end's profile (:func:`end_profile` at the steps ``s``, 0.1 px apart, from (u, v) along
    (du, dv)) crosses halfway between the rope (the median at the steps ``inside_at``) and the background
    (the median at ``outside_at``): the last step up to ``last_at`` still at or above half, interpolated
    to the next, and bounded to [-2.5, +1]. NaN where there is no clear edge (contrast below a quarter of
    the rope's own) or no crossing. (:func:`gripflow.labelers.rope.centreline.refine_ends`' inner loop.)"""
    prof = end_profile(image_bgr, max_warm, u, v, du, dv, s[0], 0.1, len(s))
    inside = np.median(prof[inside_at])
    outside = np.median(prof[outside_at])
    if inside - outside < 0.25 * max(abs(inside), 1.0):
        return np.nan
    half = 0.5 * (inside + outside)
    k = -1
    for i in range(last_at + 1):
        if prof[i] >= half:
            k = i
    if k < 0 or k + 1 >= len(s):
        return np.nan
    a, b = prof[k], prof[k + 1]
    t = s[k] + 0.1 * (a - half) / max(a - b, 1e-6)
    return min(max(t, -2.5), 1.0)


@njit(cache=True)
def shrink4(raw):
    """A (H, W) uint8 0/1 mask, H and W multiples of 4, at a quarter size: 1 where more than half of a
    4x4 block is set (``cv2.resize(raw, (W // 4, H // 4), interpolation=cv2.INTER_AREA)``, exactly)."""
    h, w = raw.shape[0] // 4, raw.shape[1] // 4
    out = np.zeros((h, w), np.uint8)
    for i in range(h):
        for r in range(4 * i, 4 * i + 4):
            for j in range(w):
                c = 4 * j
                out[i, j] += raw[r, c] + raw[r, c + 1] + raw[r, c + 2] + raw[r, c + 3]
    for i in range(h):
        for j in range(w):
            out[i, j] = out[i, j] >= 9
    return out
