"""Compiled per-tile loops of the renderer and the JPEG encoder (numba).

A tile is one JPEG restart segment of a frame: ``TILE_H`` rows by ``TILE_W``
columns (4 MCUs of 16 × 16 px at 4:2:0 chroma subsampling). Each kernel is
checked against its NumPy definition in ``tests/collectors/test_jpeg.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["TILE_H", "TILE_W", "finish_tiles", "pack_tiles", "restart_offsets", "splice_segments"]

TILE_H = 16
TILE_W = 64


@njit(cache=True)
def _tile_differs(a, b, y0, y1, x0, x1):
    for y in range(y0, y1):
        ra, rb = a[y, x0:x1], b[y, x0:x1]  # 1-D row views and no early exit inside a row: it vectorises
        acc = 0
        for x in range(ra.size):
            acc |= ra[x] ^ rb[x]
        if acc != 0:
            return True
    return False


@njit(cache=True)
def finish_tiles(canvas, background, noise, out, noisy, r0, r1, c0, c1, prev, changed):
    """Finish a frame drawn on ``canvas`` into ``out``, tile by tile; returns the changed tiles' count.

    Images are passed as (H, W * 3) views of (H, W, 3) arrays (rows of interleaved channels).

    Parameters
    ----------
    canvas : (H, W * 3) uint8
        The clean background with this frame drawn on it, only inside tile rows ``r0:r1`` and
        columns ``c0:c1`` (edge tiles may be partial). Left clean again: every tile drawn on
        is reset to ``background``.
    background : (H, W * 3) uint8
        The clean background.
    noise : (H, W * 3) int16
        This frame's sensor noise, added with saturation to every tile drawn on.
    out : (H, W * 3) uint8
        The frame buffer, holding ``noisy`` except in the tiles ``prev`` marks.
    noisy : (H, W * 3) uint8
        The background with this frame's noise (what ``out`` holds where nothing is drawn).
    prev : (ceil(H / TILE_H), ceil(W / TILE_W)) bool
        The tiles ``out`` got from the last frame drawn into it; they are restored from ``noisy``.
    changed : same shape as ``prev``, bool
        Set here: the tiles this frame drew on (the only ones where ``out`` may differ from ``noisy``).
    """
    rows, cols = prev.shape
    h, w3 = canvas.shape
    n = 0
    for i in range(rows):
        y0, y1 = i * TILE_H, min((i + 1) * TILE_H, h)
        for j in range(cols):
            x0, x1 = j * TILE_W * 3, min((j + 1) * TILE_W * 3, w3)
            changed[i, j] = False
            if r0 <= i < r1 and c0 <= j < c1 and _tile_differs(canvas, background, y0, y1, x0, x1):
                changed[i, j] = True
                n += 1
                for y in range(y0, y1):
                    rc, rn, ro = canvas[y, x0:x1], noise[y, x0:x1], out[y, x0:x1]
                    for x in range(rc.size):  # int16 throughout: it vectorises
                        v = np.int16(np.int16(rc[x]) + rn[x])
                        ro[x] = np.uint8(np.minimum(np.maximum(v, np.int16(0)), np.int16(255)))
                    rc[:] = background[y, x0:x1]
            elif prev[i, j]:
                for y in range(y0, y1):
                    out[y, x0:x1] = noisy[y, x0:x1]
    return n


@njit(cache=True)
def pack_tiles(image, changed, mosaic):
    """Copy the tiles ``changed`` marks, in raster order, into consecutive tiles of ``mosaic``; returns their count.

    ``mosaic`` is (R * TILE_H, C * TILE_W, 3) with ``R * C`` at least the count.
    """
    per_row = mosaic.shape[1] // TILE_W
    k = 0
    for i in range(changed.shape[0]):
        for j in range(changed.shape[1]):
            if changed[i, j]:
                my, mx = (k // per_row) * TILE_H, (k % per_row) * TILE_W
                for y in range(TILE_H):
                    for x in range(TILE_W):
                        for c in range(3):
                            mosaic[my + y, mx + x, c] = image[i * TILE_H + y, j * TILE_W + x, c]
                k += 1
    return k


@njit(cache=True)
def restart_offsets(stream, scan_start, count):
    """Where each of ``count`` restart segments of a JPEG scan starts and ends (byte offsets, end exclusive).

    The scan starts at ``scan_start`` and its segments are separated by RST0-RST7 markers
    (``FF D0``-``FF D7``); the last one ends at the EOI marker. Inside entropy-coded data a
    ``FF`` byte is always followed by a stuffed ``00`` or a marker, so the scan is unambiguous.
    Returns (starts, ends); ``ends[-1] == -1`` when fewer segments were found.
    """
    starts = np.empty(count, np.int64)
    ends = np.full(count, -1, np.int64)
    starts[0] = scan_start
    k = 0
    i = scan_start
    n = len(stream) - 1
    while i < n:
        if stream[i] == 0xFF:
            m = stream[i + 1]
            if 0xD0 <= m <= 0xD7 or m == 0xD9:
                ends[k] = i
                k += 1
                if m == 0xD9 or k == count:
                    break
                starts[k] = i + 2
            i += 2
        else:
            i += 1
    return starts, ends


@njit(cache=True)
def splice_segments(head, base, base_starts, base_ends, tiles, tile_starts, tile_ends, changed, out):
    """Write a JPEG: ``head`` (SOI to the scan header), then per segment in raster order the base
    image's bytes, or the next of the re-encoded ``tiles`` where ``changed`` marks it, with the
    RSTn markers renumbered, then EOI. Returns the length written into ``out``."""
    p = 0
    for i in range(len(head)):
        out[p] = head[i]
        p += 1
    flat = changed.ravel()
    n = len(flat)
    k = 0
    for s in range(n):
        if flat[s]:
            for i in range(tile_starts[k], tile_ends[k]):
                out[p] = tiles[i]
                p += 1
            k += 1
        else:
            for i in range(base_starts[s], base_ends[s]):
                out[p] = base[i]
                p += 1
        out[p] = 0xFF
        out[p + 1] = 0xD0 + (s % 8) if s < n - 1 else 0xD9
        p += 2
    return p
