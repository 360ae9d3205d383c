"""Compiling the labeller's kernels once, before the workers start.

numba compiles each kernel on its first call (about 15 s for all of them on the
2-core development machine) and caches the result beside the module; later
processes load it in a fraction of a second. :func:`warm_up` labels two small
synthetic frames so that the compiling happens once, in the parent, with a
message, rather than silently in every worker at the start of a run.
"""

from __future__ import annotations

import time
import cv2
import numpy as np

__all__ = ["kernels_cached", "warm_up"]


def warm_up() -> float:
    """Compile (or load from numba's cache) every labelling kernel; returns the seconds it took."""
    from gripflow.labelers.calibration.lookup_kernel import table_bilinear
    from gripflow.labelers.rope.kernels import circle_span_middle
    from gripflow.labelers.rope.pixel_kernels import (grid_pass_count, grid_score_percentiles, rope_pixels,
                                                      rope_pixels_box)
    from gripflow.labelers.rope.nodes import RopeParams, label_frame

    t0 = time.perf_counter()
    img = np.full((120, 200, 3), 50, np.uint8)
    t = np.linspace(0, 1, 12)
    pts = np.round(np.column_stack([20 + 160 * t, 60 + 20 * np.sin(4 * t)]) * 16).astype(np.int32)
    cv2.polylines(img, [pts], False, (150, 190, 215), 8, cv2.LINE_AA, 4)
    cv2.polylines(img, [pts[:2]], False, (36, 32, 205), 8, cv2.LINE_AA, 4)
    params = RopeParams(min_ropeness=200, n_nodes=8, min_area_px=50, min_tape_area_px=4)
    first = label_frame(img, params)  # from scratch: skeleton, graph, centring, ends, tape
    label_frame(np.roll(img, 1, axis=1), params, prev=first)  # following the previous centreline
    # what these frames do not reach: the calibration's look-up, a warm background's threshold, a wide cap
    table_bilinear(np.zeros((2, 2, 2)), 0.0, 0.0, 1.0, np.zeros((1, 2)))
    grid_pass_count(img, 255.0, 200.0, 8)  # a card's frames: is the background warm?
    grid_score_percentiles(img, 255.0, 4, (50, 99.5))
    rope_pixels(img, 255.0, 200.0)
    rope_pixels_box(img, 255.0, 200.0, 0, 8, 0, 8)  # a thin rope's core, within the rope's box
    circle_span_middle(np.zeros((1, 2)), 0.0, 0.0, 1.0, 0.0, 0.5)
    return time.perf_counter() - t0


def kernels_cached() -> bool:
    """Whether numba's cache beside the kernel modules already holds every kernel (then no compiling)."""
    from gripflow.labelers.calibration import lookup_kernel
    from gripflow.labelers.rope import graph_kernel, kernels, pixel_kernels, thin_kernel
    from gripflow.runtime import numba_cached

    return numba_cached((kernels, pixel_kernels, graph_kernel, thin_kernel, lookup_kernel))
