"""Compiling the collector's kernels once, before the workers start.

The renderer's rope drawing and tile finishing and the JPEG splicing are numba
kernels (:mod:`gripflow.collectors.raster_kernels`, :mod:`gripflow.collectors.tile_kernels`). numba compiles them on first use
(about 3 s) and caches the result beside the module; :func:`warm_up` does that
in the parent process, so that workers load them from the cache.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["kernels_cached", "warm_up"]


def warm_up() -> float:
    """Compile (or load from numba's cache) every collector kernel; returns the seconds it took."""
    from gripflow.collectors import raster_kernels
    from gripflow.collectors.jpeg import JpegBase, TiledImage, encode_jpeg, tile_grid, tile_major
    from gripflow.collectors.tile_kernels import TILE_H, TILE_W

    t0 = time.perf_counter()
    h, w = 2 * TILE_H, 2 * TILE_W
    base = np.zeros((h, w, 3), np.uint8)
    canvas = base.copy()
    canvas[:TILE_H, TILE_W:] = 200
    marks = np.ones(tile_grid(h, w), bool)
    noise = tile_major(np.zeros((h, w, 3), np.int16))
    tiled = TiledImage.from_canvas(JpegBase(base, 90), canvas, base, noise, marks)  # finding, finishing tiles
    encode_jpeg(tiled, 90)  # restart offsets and splicing
    tiled.to_array()  # unpacking
    raster_kernels.draw_rope(canvas, np.array([[3.0, 3.0], [20.0, 9.0], [40.0, 12.0]]), np.full(3, 4.0), 2,
                             *[np.full(3, 99.0)] * 4, 0.55, marks, TILE_H, TILE_W)
    return time.perf_counter() - t0


def kernels_cached() -> bool:
    """Whether numba's cache already holds every collector kernel."""
    from gripflow.collectors import raster_kernels, tile_kernels
    from gripflow.runtime import numba_cached

    return numba_cached((tile_kernels, raster_kernels))
