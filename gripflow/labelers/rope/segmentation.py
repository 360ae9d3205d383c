"""The rope's mask from an image: colour score, threshold, cleanup, the largest component (pure functions).

:func:`gripflow.labelers.rope.segment` is the public face; ``params`` is a
:class:`gripflow.labelers.rope.RopeParams`.
"""

from __future__ import annotations

import cv2
import numpy as np

from gripflow.labelers.rope.cleanup import MAX_GAP_WIDTHS, clean_mask, components, u8_view
from gripflow.labelers.rope.pixel_kernels import (grid_pass_count, grid_score_percentiles, rope_pixels, rope_pixels_box,
                                                  select_components, shrink4)

__all__ = ["rope_mask", "rope_mask_box"]

_REACH = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))


def _rope_pixels(image_bgr: np.ndarray, params) -> tuple[np.ndarray, float | None]:
    """``max(B, G, R) + 3 min(R - B, max_warm) >= threshold`` as an (H, W) uint8 0/1 mask (one compiled pass),
    and the score above which a pixel is surely rope (``params.core_ropeness``; None when there is none,
    or when the threshold already lies above it).

    The threshold is ``min_ropeness``; when a tenth of the image passes it (a warm,
    bright background), it moves halfway between the median (the background) and
    the top of the image's scores (the rope), both read on every 4th pixel.
    That is decided on every 8th pixel before the image is scored, so the image is scored once.

    Clipping the warmth keeps the anti-aliased edge of the far redder tape from
    passing at a lower coverage than the rope's own edge.
    """
    image_bgr = np.ascontiguousarray(image_bgr)
    core = params.core_ropeness
    threshold = float(params.min_ropeness)
    if params.rope_ropeness is not None:
        n_grid, n_pass = grid_pass_count(image_bgr, params.max_warm, threshold, 8)
        if n_pass >= 0.1 * n_grid:
            # The background fills most of the view (the rope a few per cent): when a tenth of it already
            # passes, it is warm and bright, and the threshold moves halfway between it and the rope.
            p50, p99 = grid_score_percentiles(image_bgr, params.max_warm, 4, (50, 99.5))
            threshold = float((p50 + max(params.rope_ropeness, p99)) / 2)
            if core is not None and threshold >= core:
                core = None  # the adapted threshold already lies above the fingers
    return rope_pixels(image_bgr, params.max_warm, threshold), None if core is None else float(core)


def rope_mask(image_bgr: np.ndarray, params) -> tuple[np.ndarray, list[int]]:
    """The rope mask and the areas of every large candidate component (for the quality flags)."""
    mask, large, _ = rope_mask_box(image_bgr, params)
    return mask, large


def rope_mask_box(image_bgr: np.ndarray, params) -> tuple[np.ndarray, list[int], tuple[int, int, int, int]]:
    """:func:`rope_mask` and the mask's bounding box ``(x, y, w, h)`` (w = 0: empty), found in its region
    only: the labeller's later steps crop by it instead of scanning the whole image again."""
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        raise ValueError(f"image_bgr must be (H, W, 3), got shape {image_bgr.shape}")
    if image_bgr.dtype != np.uint8:
        raise ValueError(f"image_bgr must be 8-bit (uint8) BGR, got {image_bgr.dtype}: the rope's colour thresholds "
                         "are on 0-255 (scale and convert it, e.g. with cv2.convertScaleAbs)")
    image_bgr = np.ascontiguousarray(image_bgr)  # (the compiled passes read its flat bytes)
    raw, core = _rope_pixels(image_bgr, params)
    if params.open_px > 1:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (params.open_px, params.open_px))
        raw = cv2.morphologyEx(raw, cv2.MORPH_OPEN, k)
    # Find the components on a 4x smaller copy (cheap: the 0/1 mask's block means round to 1 where
    # more than half of a block is rope); the largest one, grown by a small pixel (its half-covered
    # edge) and scaled back up, selects the rope's own full-size pixels.
    if raw.shape[0] % 4 == 0 and raw.shape[1] % 4 == 0:
        small = shrink4(raw)  # what INTER_AREA gives, without its general-scale machinery
    else:
        small = cv2.resize(raw, (raw.shape[1] // 4, raw.shape[0] // 4), interpolation=cv2.INTER_AREA)
    n, labels_s, stats, _ = components(small)
    areas = stats[1:, cv2.CC_STAT_AREA] * 16
    large = [int(a) for a in areas if a >= params.min_area_px]
    if not large:
        return np.zeros(raw.shape, bool), [], (0, 0, 0, 0)
    best = 1 + int(np.argmax(areas))
    width = params.width_px if params.width_px is not None and np.isfinite(params.width_px) and params.width_px > 0 \
        else None
    # pieces of the rope cut off by a short gap (glare, a finger) come along, to be bridged or counted
    reach = 1 + int(np.ceil(MAX_GAP_WIDTHS * (width or 0.0) / 4))
    bx0, by0 = stats[best, 0] - reach, stats[best, 1] - reach
    bx1, by1 = stats[best, 0] + stats[best, 2] + reach, stats[best, 1] + stats[best, 3] + reach
    ids = [best]
    if width:
        for k in range(1, n):
            sx, sy, sw, sh = stats[k, :4]
            if k != best and sx < bx1 and sx + sw > bx0 and sy < by1 and sy + sh > by0:
                ids.append(k)
    x = int(min(stats[k, 0] for k in ids))
    y = int(min(stats[k, 1] for k in ids))
    w = int(max(stats[k, 0] + stats[k, 2] for k in ids)) - x
    h = int(max(stats[k, 1] + stats[k, 3] for k in ids)) - y
    ys0, ys1, xs0, xs1 = max(y - 1, 0), min(y + h + 1, small.shape[0]), max(x - 1, 0), min(x + w + 1, small.shape[1])
    y0, x0 = ys0 * 4, xs0 * 4
    y1, x1 = raw.shape[0] if ys1 == small.shape[0] else ys1 * 4, raw.shape[1] if xs1 == small.shape[1] else xs1 * 4
    keep = select_components(raw, labels_s, np.array(ids, labels_s.dtype), ys0, ys1, xs0, xs1, y0, y1, x0, x1)
    mask = np.zeros(raw.shape, bool)
    if core is not None:
        # Hysteresis with a short reach: a pixel above the threshold but below the brightest finger's
        # score is rope only within 2 px of one above it (the rope's soft edge); the fingers' pixels
        # that pass the threshold on their own (a thin rope's threshold lies below them) go. Only the
        # box is scored: the dilation reaches nothing beyond it.
        strong = rope_pixels_box(image_bgr, params.max_warm, core, y0, y1, x0, x1)
        keep &= cv2.dilate(strong, _REACH) > 0
    mask[y0:y1, x0:x1] = keep
    if params.refiner is not None:
        mask = np.asarray(params.refiner(image_bgr, mask), dtype=bool)
    others = [int(areas[k - 1]) for k in range(1, n) if k not in ids and areas[k - 1] >= params.min_area_px]
    if params.refiner is not None:
        box = cv2.boundingRect(u8_view(mask))  # a refiner may have drawn anywhere
    else:
        bx, by, bw, bh = cv2.boundingRect(u8_view(mask[y0:y1, x0:x1]))
        box = (bx + x0, by + y0, bw, bh) if bw else (0, 0, 0, 0)
    if width and box[2]:
        cleaned = clean_mask(mask, width, box=box)
        if cleaned.mask is not mask:  # repaired: only smaller or within the box (bridges join its pixels)
            mask = cleaned.mask
            bx, by, bw, bh = box
            cx, cy, cw, ch = cv2.boundingRect(u8_view(mask[by:by + bh, bx:bx + bw]))
            box = (cx + bx, cy + by, cw, ch) if cw else (0, 0, 0, 0)
        x, y, w, h = box
        large = [int(np.count_nonzero(mask[y:y + h, x:x + w]))] + \
            [a for a in cleaned.pieces_px + cleaned.blobs_px if a >= params.min_area_px] + others
    elif len(ids) > 1:
        large = [int(areas[k - 1]) for k in ids if areas[k - 1] >= params.min_area_px] + others
    return mask, large, box
