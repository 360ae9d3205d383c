"""Following a rope's centreline from the previous frame onto this frame's mask (pure functions).

Between two frames of an episode a rope moves a few pixels. Its previous centreline,
centred again on the new mask's cross-sections, is its new centreline: no skeleton,
no graph, and no guess at a crossing, since each point only slides across the rope
it was on. The result is checked against the mask and refused (``None`` and a
reason) when the rope moved too far, left part of the mask uncovered, or ran off it;
the caller then labels the frame from scratch.
"""

from __future__ import annotations

import cv2
import numpy as np

from gripflow.labelers.rope.centreline import centre_on_mask, close_ends
from gripflow.labelers.rope.kernels import arc_lengths, bilinear, resample

__all__ = ["track_path"]

MAX_SHIFT_WIDTHS = 0.75  # a point moving more than this many rope widths across the rope is not tracked
MAX_UNCOVERED_SHARE = 0.003  # mask pixels farther than half a width (+2 px) from the path
MAX_OUTSIDE_SHARE = 0.01  # path points off the mask
MAX_ITERATIONS = 4  # centring passes
MAX_GAP_WIDTHS = 1.5  # a stretch of the followed centreline off the mask up to this long is a gap in it


def track_path(mask_u8: np.ndarray, prev_uv: np.ndarray, width_px: float) -> tuple[np.ndarray | None, float, str]:
    """The rope's centreline on ``mask_u8`` from the previous frame's ``prev_uv``, both in this crop.

    Parameters
    ----------
    mask_u8 : (H, W) uint8 ndarray
        The rope's mask (0/1), cropped with a margin of a few pixels.
    prev_uv : (K, 2) float ndarray
        The previous frame's dense centreline (u, v) in the crop's coordinates, tip first.
    width_px : float
        The rope's width in the previous frame.

    Returns
    -------
    uv : (M, 2) ndarray or None
        The centreline at 1 px spacing in the same order, or None when tracking fails.
    width_px : float
        The rope's width measured on this mask.
    reason : str
        Why tracking failed ("" when it did not).
    """
    if len(prev_uv) < 3 or width_px <= 0:
        return None, width_px, "no previous centreline"
    inside = mask_u8.astype(np.float32)
    # the ends' last stretch sits on the old caps: drop it, they are found again on this mask
    prev_uv = np.ascontiguousarray(prev_uv, dtype=np.float64)
    arc = arc_lengths(prev_uv)
    cut = max(3.0, 0.5 * width_px)
    keep = (arc >= cut) & (arc <= arc[-1] - cut)
    if keep.sum() < 3:
        return None, width_px, "the previous centreline is too short to follow"
    prev_uv = np.ascontiguousarray(prev_uv[keep])
    uv = resample(prev_uv, max(3, int(round((arc[keep][-1] - arc[keep][0]) / 2)) + 1))
    start = uv
    width = width_px
    for _ in range(MAX_ITERATIONS):  # until the points settle (a dragged stretch takes a few)
        moved = uv
        uv, width = centre_on_mask(uv, inside, width)
        if np.abs(uv - moved).max() < 0.5:
            break
    shift = np.hypot(*(uv - start).T)
    if shift.max() > MAX_SHIFT_WIDTHS * width:
        return None, width, f"the rope moved {shift.max():.1f} px across itself"
    # the ends may have drawn back: drop the stretch past the mask, then carry them to its edge
    on = bilinear(inside, uv) >= 0.5
    if on.sum() < 3:
        return None, width, "the previous centreline is off the mask"
    first, last = int(np.argmax(on)), len(on) - int(np.argmax(on[::-1]))
    uv = np.ascontiguousarray(uv[first:last])
    uv = resample(uv, max(3, int(round(arc_lengths(uv)[-1])) + 1))
    off = bilinear(inside, uv) < 0.5
    if off.any():
        # a short stretch off the mask between two on it is a gap the rope is cut by (glare, a finger):
        # the previous centreline bridges it; only longer stretches count
        edges = np.flatnonzero(np.diff(np.r_[0, off.astype(np.int8), 0]))
        forgiven = 0
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a <= MAX_GAP_WIDTHS * width and forgiven + (b - a) <= 2 * MAX_GAP_WIDTHS * width:
                off[a:b] = False  # at most two gaps' worth in all
                forgiven += b - a
    outside = float(np.mean(off))
    if outside > MAX_OUTSIDE_SHARE:
        return None, width, f"{outside:.1%} of the followed centreline is off the mask"
    uv = close_ends(uv, inside, mask_u8, width)
    # every rope pixel must lie near the path: a part the path misses means the rope changed shape
    covered = np.zeros_like(mask_u8)
    step = max(1, int(width / 3))  # a smooth line: vertices a third of a width apart draw the same band
    band = np.vstack([uv[::step], uv[-1:]])
    cv2.polylines(covered, [np.round(band * 16).astype(np.int32)], False, 1, int(np.ceil(width)) + 4, cv2.LINE_8, 4)
    missed = int(np.count_nonzero(mask_u8 > covered))
    area = int(np.count_nonzero(mask_u8))
    if missed > MAX_UNCOVERED_SHARE * area + 4:
        return None, width, f"{missed} rope pixels are away from the followed centreline"
    return uv, width, ""
