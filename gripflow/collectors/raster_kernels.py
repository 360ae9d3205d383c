"""Compiled anti-aliased drawing of the rope as a chain of capsules (numba).

Every pixel's coverage comes from its exact distance to the chain: a capsule of
radius ``r`` covers a pixel centre at distance ``d`` from its axis by
``clip(r + 0.5 - d, 0, 1)``, so the half-contrast edge lies exactly at ``r``,
on the sides and on the round ends alike. The rope is drawn as a dark outline
(full width, anti-aliased) and a lit core (``core_share`` of the width, hard
edged), and the taped tip likewise in its colours over it. Pixel centres lie
at integer coordinates (OpenCV's convention). ``tests/collectors/test_render.py``
checks the kernel against a dense NumPy definition.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["draw_rope"]


@njit(cache=True)
def _pull_in(px, reach, at_end):
    """Move the first (or, ``at_end``, the last) point of a (K, 2) polyline along it by ``reach`` of arc
    (at most half its length), in place; points it passes collapse onto its new place."""
    k = px.shape[0]
    total = 0.0
    for i in range(k - 1):
        total += math.hypot(px[i + 1, 0] - px[i, 0], px[i + 1, 1] - px[i, 1])
    reach = min(reach, 0.5 * total)
    arc = 0.0
    for step in range(k - 1):
        i, j = (k - 1 - step, k - 2 - step) if at_end else (step, step + 1)
        seg = math.hypot(px[j, 0] - px[i, 0], px[j, 1] - px[i, 1])
        if arc + seg > reach or step == k - 2:
            f = (reach - arc) / seg if seg > 0 else 0.0
            qx = px[i, 0] + (px[j, 0] - px[i, 0]) * f
            qy = px[i, 1] + (px[j, 1] - px[i, 1]) * f
            for m in range(step + 1):
                p = k - 1 - m if at_end else m
                px[p, 0], px[p, 1] = qx, qy
            return
        arc += seg


@njit(cache=True)
def _cover_span(cover, c0, c1, ax, ay, dx, dy, inv_length2, y, r):
    """One segment's coverage over columns ``c0..c1`` of row ``y``, kept as the max.

    Branch-free over a view indexed from 0, so that it vectorises (indexing ``cover[x]`` from
    ``c0`` does not); a zero-length segment (``inv_length2 = 0``) is a disc.
    """
    py = y - ay
    span = cover[c0:c1 + 1]
    for i in range(c1 + 1 - c0):
        qx = (c0 + i) - ax
        t = min(max((qx * dx + py * dy) * inv_length2, 0.0), 1.0)
        ex, ey = qx - t * dx, py - t * dy
        span[i] = max(span[i], min(max(r + 0.5 - math.sqrt(ex * ex + ey * ey), 0.0), 1.0))


@njit(cache=True)
def _fill(row, c0, c1, value):
    span = row[c0:c1 + 1]
    for i in range(c1 + 1 - c0):
        span[i] = value


@njit(cache=True)
def _row_interval(ax, ay, dx, dy, length2, y, reach):
    """The columns (lo, hi) of row ``y`` within ``reach`` of the segment from (ax, ay) by (dx, dy)
    (a capsule, so one interval); ``lo > hi`` when the row misses it."""
    lo, hi = math.inf, -math.inf
    for cx, cy in ((ax, ay), (ax + dx, ay + dy)):  # the round ends
        e = y - cy
        if abs(e) <= reach:
            h = math.sqrt(reach * reach - e * e)
            lo, hi = min(lo, cx - h), max(hi, cx + h)
    if length2 > 1e-18:  # the straight part: 0 <= t <= 1 along it, |s| <= reach across it
        length, py = math.sqrt(length2), y - ay
        m0, m1 = -math.inf, math.inf
        if dx != 0.0:
            xa, xb = ax - py * dy / dx, ax + (length2 - py * dy) / dx
            m0, m1 = max(m0, min(xa, xb)), min(m1, max(xa, xb))
        elif not 0.0 <= py * dy / length2 <= 1.0:
            m0, m1 = math.inf, -math.inf
        if dy != 0.0:
            xa, xb = ax + (py * dx - reach * length) / dy, ax + (py * dx + reach * length) / dy
            m0, m1 = max(m0, min(xa, xb)), min(m1, max(xa, xb))
        elif abs(py * dx / length) > reach:
            m0, m1 = math.inf, -math.inf
        if m0 <= m1:
            lo, hi = min(lo, m0), max(hi, m1)
    return lo, hi


@njit(cache=True)
def _rows_index(pts, radius, y0, y1):
    """For each row ``y0..y1``, the segments of a chain that may cover it: (offsets (rows + 1,), segments)."""
    n = pts.shape[0] - 1
    first, last = np.empty(n, np.int64), np.empty(n, np.int64)
    counts = np.zeros(y1 - y0 + 2, np.int64)
    for s in range(n):
        reach = radius[s] + 1.0
        first[s] = max(int(math.ceil(min(pts[s, 1], pts[s + 1, 1]) - reach)), y0)
        last[s] = min(int(math.floor(max(pts[s, 1], pts[s + 1, 1]) + reach)), y1)
        for y in range(first[s], last[s] + 1):
            counts[y - y0 + 1] += 1
    offsets = np.cumsum(counts)
    segments = np.empty(offsets[-1], np.int64)
    fill = offsets[:-1].copy()
    for s in range(n):
        for y in range(first[s], last[s] + 1):
            segments[fill[y - y0]] = s
            fill[y - y0] += 1
    return offsets, segments


@njit(cache=True)
def _accumulate(pts, radius, y, segments, core_share, w, cover, core, spans, n_spans):
    """Add row ``y`` of the chain's ``segments`` into ``cover`` (max) and ``core``; appends each
    segment's column span to ``spans`` and returns the new span count.

    Per segment the row meets three nested capsules: within ``r + 0.5`` some coverage, within
    ``r - 0.5`` full coverage, within ``core_share * r`` the core. Their spans come in closed
    form; only the anti-aliased fringe between the first two is computed pixel by pixel.
    """
    for s in segments:
        ax, ay = pts[s, 0], pts[s, 1]
        dx, dy = pts[s + 1, 0] - ax, pts[s + 1, 1] - ay
        length2 = dx * dx + dy * dy
        r = radius[s]
        lo, hi = _row_interval(ax, ay, dx, dy, length2, y, r + 0.5)
        c0, c1 = max(int(math.ceil(lo)), 0), min(int(math.floor(hi)), w - 1)
        if c1 < c0:
            continue
        inv_length2 = 1.0 / length2 if length2 > 1e-18 else 0.0
        f0, f1 = c1 + 1, c1  # the fully covered columns (none yet)
        if r > 0.5:
            lo, hi = _row_interval(ax, ay, dx, dy, length2, y, r - 0.5)
            f0, f1 = max(int(math.ceil(lo)), c0), min(int(math.floor(hi)), c1)
        if f1 < f0:
            _cover_span(cover, c0, c1, ax, ay, dx, dy, inv_length2, y, r)
        else:
            _cover_span(cover, c0, f0 - 1, ax, ay, dx, dy, inv_length2, y, r)
            _fill(cover, f0, f1, 1.0)
            _cover_span(cover, f1 + 1, c1, ax, ay, dx, dy, inv_length2, y, r)
        lo, hi = _row_interval(ax, ay, dx, dy, length2, y, core_share * r)
        k0, k1 = max(int(math.ceil(lo)), c0), min(int(math.floor(hi)), c1)
        if k0 <= k1:
            _fill(core, k0, k1, 1)
        spans[n_spans, 0], spans[n_spans, 1] = c0, c1
        n_spans += 1
    return n_spans


@njit(cache=True)
def _merge_spans(spans, n):
    """Sort the first ``n`` column spans and merge those that overlap or touch, in place; returns their count."""
    for i in range(1, n):  # insertion sort: a row holds a handful
        a, b = spans[i, 0], spans[i, 1]
        j = i - 1
        while j >= 0 and spans[j, 0] > a:
            spans[j + 1, 0], spans[j + 1, 1] = spans[j, 0], spans[j, 1]
            j -= 1
        spans[j + 1, 0], spans[j + 1, 1] = a, b
    m = 0
    for i in range(n):
        if m > 0 and spans[i, 0] <= spans[m - 1, 1] + 1:
            spans[m - 1, 1] = max(spans[m - 1, 1], spans[i, 1])
        else:
            spans[m, 0], spans[m, 1] = spans[i, 0], spans[i, 1]
            m += 1
    return m


@njit(cache=True)
def draw_rope(img, px, width_px, tape, shade, colour, tape_shade, tape_colour, core_share, marks, tile_h, tile_w):
    """Draw the rope through (K, 2) pixel points with per-point widths (K,), the tape over the first ``tape``.

    Parameters
    ----------
    img : (H, W, 3) uint8
        Drawn on in place.
    px : (K, 2) float64
        The rope's axis from its true (taped) tip to its other end. The ends are pulled in by the
        end segments' radius, so that the round caps end where the rope does; the tape's last
        point likewise.
    width_px : (K,) float64
        Width at each point; segment ``i`` has the width of point ``i``.
    tape : int
        The first ``tape`` points carry the tape (at least 2).
    shade, colour, tape_shade, tape_colour : (3,) float64
        BGR of the outline and the core, for the rope and the tape.
    core_share : float
        The core's width as a share of the rope's.
    marks : (ceil(H / tile_h), ceil(W / tile_w)) bool
        Set where a tile holds a pixel the rope may have changed (every one it did change).
    """
    h, w = img.shape[0], img.shape[1]
    k = px.shape[0]
    radius = 0.5 * width_px[:k - 1]
    rope = px.copy()
    _pull_in(rope, radius[0], False)
    _pull_in(rope, radius[k - 2], True)
    tape_pts = rope[:tape].copy()
    _pull_in(tape_pts, radius[tape - 2], True)
    reach = radius.max() + 1.0
    y0 = max(int(math.floor(rope[:, 1].min() - reach)), 0)
    y1 = min(int(math.ceil(rope[:, 1].max() + reach)), h - 1)
    cover, tape_cover = np.zeros(w), np.zeros(w)
    core, tape_core = np.zeros(w, np.uint8), np.zeros(w, np.uint8)
    spans = np.empty((k + tape, 2), np.int64)
    rope_rows, rope_segs = _rows_index(rope, radius, y0, y1)
    tape_rows, tape_segs = _rows_index(tape_pts, radius, y0, y1)
    for y in range(y0, y1 + 1):
        i = y - y0
        n = _accumulate(rope, radius, y, rope_segs[rope_rows[i]:rope_rows[i + 1]], core_share, w, cover, core,
                        spans, 0)
        n = _accumulate(tape_pts, radius, y, tape_segs[tape_rows[i]:tape_rows[i + 1]], core_share, w, tape_cover,
                        tape_core, spans, n)
        for s in range(_merge_spans(spans, n)):
            c0, c1 = spans[s, 0], spans[s, 1] + 1
            for j in range(c0 // tile_w, (c1 - 1) // tile_w + 1):
                marks[y // tile_h, j] = True
            _composite(img[y, c0:c1], cover[c0:c1], core[c0:c1], tape_cover[c0:c1], tape_core[c0:c1], shade, colour,
                       tape_shade, tape_colour)


@njit(cache=True)
def _composite(row, cover, core, tape_cover, tape_core, shade, colour, tape_shade, tape_colour):
    """Blend a span of pixels (n, 3): outline by its coverage, core, tape outline, tape core; then clear the
    coverage. Pixels the rope does not reach are left as they are."""
    s0, s1, s2 = shade[0], shade[1], shade[2]
    k0, k1, k2 = np.uint8(colour[0] + 0.5), np.uint8(colour[1] + 0.5), np.uint8(colour[2] + 0.5)
    for i in range(row.shape[0]):
        a, at = cover[i], tape_cover[i]
        if at == 0.0:  # the rope alone: most pixels
            if core[i]:
                row[i, 0], row[i, 1], row[i, 2] = k0, k1, k2
            elif a > 0.0:
                p0, p1, p2 = float(row[i, 0]), float(row[i, 1]), float(row[i, 2])
                row[i, 0] = np.uint8(p0 + (s0 - p0) * a + 0.5)
                row[i, 1] = np.uint8(p1 + (s1 - p1) * a + 0.5)
                row[i, 2] = np.uint8(p2 + (s2 - p2) * a + 0.5)
        else:
            for c in range(3):
                if tape_core[i]:
                    v = tape_colour[c]
                else:
                    v = colour[c] if core[i] else row[i, c] + (shade[c] - row[i, c]) * a
                    v += (tape_shade[c] - v) * at
                row[i, c] = np.uint8(v + 0.5)
        cover[i] = tape_cover[i] = 0.0
        core[i] = tape_core[i] = 0
