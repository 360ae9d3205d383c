"""Compiled per-pixel colour tests of the labeller (numba): the rope score and the red tape.

Each is checked against its OpenCV or NumPy definition in the tests.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from gripflow.labelers.rope.kernels import _at

__all__ = ["end_profile", "red_pixels", "rope_and_core_pixels", "rope_pixels", "rope_pixels_sampled", "rope_scores"]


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
    """``rope_scores(image_bgr, max_warm) >= threshold`` as a (H, W) uint8 0/1 mask, in one pass."""
    return rope_pixels_sampled(image_bgr, max_warm, threshold, 8)[0]


@njit(cache=True)
def rope_pixels_sampled(image_bgr, max_warm, threshold, every):
    """:func:`rope_pixels`, and how many of the pixels on an ``every``-px grid there are and pass.

    ``image_bgr`` must be C-contiguous.
    """
    h, w = image_bgr.shape[:2]
    flat = image_bgr.reshape(h * w * 3)  # flat bytes: the loop vectorises
    out = np.empty(h * w, np.uint8)
    mw = np.int32(int(max_warm))
    least = np.int32(np.ceil(threshold))  # the scores are integers
    for k in range(h * w):
        out[k] = _score(flat, k, mw) >= least
    n_grid = 0
    n_pass = 0
    for i in range(0, h, every):
        for j in range(0, w, every):
            n_grid += 1
            n_pass += out[i * w + j]
    return out.reshape(h, w), n_grid, n_pass


@njit(cache=True)
def rope_and_core_pixels(image_bgr, max_warm, threshold, core):
    """:func:`rope_pixels` at ``threshold`` and at ``core`` (two (H, W) uint8 0/1 masks), in one pass,
    and how many pixels of the every-8th-px grid there are and pass ``threshold``.

    ``image_bgr`` must be C-contiguous.
    """
    h, w = image_bgr.shape[:2]
    flat = image_bgr.reshape(h * w * 3)  # flat bytes: the loop vectorises
    out = np.empty(h * w, np.uint8)
    strong = np.empty(h * w, np.uint8)
    mw = np.int32(int(max_warm))
    least = np.int32(np.ceil(threshold))  # the scores are integers
    most = np.int32(np.ceil(core))
    for k in range(h * w):
        score = _score(flat, k, mw)
        out[k] = score >= least
        strong[k] = score >= most
    n_grid = 0
    n_pass = 0
    for i in range(0, h, 8):
        for j in range(0, w, 8):
            n_grid += 1
            n_pass += out[i * w + j]
    return out.reshape(h, w), strong.reshape(h, w), n_grid, n_pass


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
