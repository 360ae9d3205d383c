"""Compiled per-tile loops of the renderer and the JPEG encoder (numba).

A tile is one JPEG restart segment of a frame: ``TILE_H`` rows by ``TILE_W``
columns (4 MCUs of 16 × 16 px at 4:2:0 chroma subsampling). Each kernel is
checked against its NumPy definition in ``tests/collectors/test_jpeg.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["TILE_H", "TILE_W", "changed_tiles", "fill_tiles", "restart_offsets", "splice_segments", "unpack_tiles"]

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
def changed_tiles(canvas, background, marks, changed):
    """Mark the tiles where ``canvas`` differs from ``background``, looking only where ``marks`` says
    something was drawn; clears ``marks`` and returns the count.

    Images are (H, W * 3) views of (H, W, 3) uint8 arrays (rows of interleaved channels); edge
    tiles may be partial.
    """
    h, w3 = canvas.shape
    n = 0
    for i in range(marks.shape[0]):
        y0, y1 = i * TILE_H, min((i + 1) * TILE_H, h)
        for j in range(marks.shape[1]):
            changed[i, j] = False
            if marks[i, j]:
                marks[i, j] = False
                x0, x1 = j * TILE_W * 3, min((j + 1) * TILE_W * 3, w3)
                if _tile_differs(canvas, background, y0, y1, x0, x1):
                    changed[i, j] = True
                    n += 1
    return n


@njit(cache=True)
def fill_tiles(canvas, background, noise, changed, mosaic):
    """Finish the ``changed`` tiles of ``canvas`` into consecutive slots of ``mosaic`` and clean them.

    Parameters
    ----------
    canvas, background : (H, W * 3) uint8
        The frame drawn on the clean background, and the background. Each changed tile of
        ``canvas`` is reset to ``background``.
    noise : (rows, cols, TILE_H, TILE_W * 3) int16
        The frame's sensor noise, tile by tile (edge tiles padded), added with saturation.
    changed : (rows, cols) bool
    mosaic : (R * TILE_H, C * TILE_W * 3) uint8
        Receives the finished tiles in raster order, ``C`` to a row; slots past the last tile,
        and the part of an edge tile outside the frame, are zeroed.
    """
    h, w3 = canvas.shape
    per_row = mosaic.shape[1] // (TILE_W * 3)
    slots = (mosaic.shape[0] // TILE_H) * per_row
    k = 0
    for i in range(changed.shape[0]):
        for j in range(changed.shape[1]):
            if not changed[i, j]:
                continue
            my, mx = (k // per_row) * TILE_H, (k % per_row) * TILE_W * 3
            y0, x0 = i * TILE_H, j * TILE_W * 3
            ny, nx = min(TILE_H, h - y0), min(TILE_W * 3, w3 - x0)
            for y in range(ny):
                # 1-D views indexed from 0 and plain loops (numba's slice assignment is slow): it vectorises
                rc, rb = canvas[y0 + y, x0:x0 + nx], background[y0 + y, x0:x0 + nx]
                rn, ro = noise[i, j, y], mosaic[my + y, mx:mx + TILE_W * 3]
                for x in range(nx):  # int16 throughout
                    v = np.int16(np.int16(rc[x]) + rn[x])
                    ro[x] = np.uint8(np.minimum(np.maximum(v, np.int16(0)), np.int16(255)))
                    rc[x] = rb[x]
                for x in range(nx, TILE_W * 3):
                    ro[x] = 0
            for y in range(ny, TILE_H):
                _zero(mosaic[my + y, mx:mx + TILE_W * 3])
            k += 1
    for s in range(k, slots):
        my, mx = (s // per_row) * TILE_H, (s % per_row) * TILE_W * 3
        for y in range(TILE_H):
            _zero(mosaic[my + y, mx:mx + TILE_W * 3])


@njit(cache=True)
def _zero(row):
    for x in range(row.size):
        row[x] = 0


@njit(cache=True)
def _copy(dst, src):
    for x in range(dst.size):
        dst[x] = src[x]


@njit(cache=True)
def unpack_tiles(mosaic, changed, image):
    """Copy consecutive slots of ``mosaic`` (as :func:`fill_tiles` packs them) into the ``changed`` tiles of ``image``.

    ``mosaic`` and ``image`` are (rows, columns * 3) views; edge tiles are clipped to the image.
    """
    h, w3 = image.shape
    per_row = mosaic.shape[1] // (TILE_W * 3)
    k = 0
    for i in range(changed.shape[0]):
        for j in range(changed.shape[1]):
            if changed[i, j]:
                my, mx = (k // per_row) * TILE_H, (k % per_row) * TILE_W * 3
                y0, x0 = i * TILE_H, j * TILE_W * 3
                ny, nx = min(TILE_H, h - y0), min(TILE_W * 3, w3 - x0)
                for y in range(ny):
                    _copy(image[y0 + y, x0:x0 + nx], mosaic[my + y, mx:mx + nx])
                k += 1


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
