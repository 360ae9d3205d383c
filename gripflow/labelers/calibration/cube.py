"""Finding the red calibration cube in a base image (pure functions on arrays)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["CubeDetection", "CubeParams", "find_cube", "red_mask"]


@dataclass(frozen=True)
class CubeParams:
    """Thresholds for the red cube (OpenCV HSV: hue 0-179, saturation and value 0-255)."""

    hue_tolerance: int = 10  # red hue lies within this of 0/180
    min_saturation: int = 110
    min_value: int = 70
    min_area_px: int = 150
    max_area_px: int = 20000
    border_px: int = 2  # a blob this close to the border is cut by it


@dataclass(frozen=True)
class CubeDetection:
    """The cube's centroid (u, v) in px, or why none was accepted (``ok`` False, ``reason`` set)."""

    centroid_px: tuple[float, float] | None
    area_px: float
    ok: bool
    reason: str = ""


def red_mask(image_bgr: np.ndarray, params: CubeParams = CubeParams()) -> np.ndarray:
    """(H, W) bool mask of strongly red pixels."""
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    hue_ok = (h <= params.hue_tolerance) | (h >= 180 - params.hue_tolerance)
    return hue_ok & (s >= params.min_saturation) & (v >= params.min_value)


def find_cube(image_bgr: np.ndarray, params: CubeParams = CubeParams()) -> CubeDetection:
    """Sub-pixel centroid of the one red cube in the image.

    The centroid is the area centroid of the red blob, weighted by how red each
    pixel is near the edge (anti-aliased edges count in proportion), which gives
    sub-pixel precision.

    Parameters
    ----------
    image_bgr : (H, W, 3) uint8 ndarray

    Returns
    -------
    CubeDetection
        Rejected with a reason when no blob, more than one blob, or a blob cut by
        the image border is found.
    """
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        raise ValueError(f"image_bgr must be (H, W, 3), got shape {image_bgr.shape}")
    mask = red_mask(image_bgr, params)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    big = [i + 1 for i, a in enumerate(areas) if a >= params.min_area_px]
    if not big:
        return CubeDetection(None, float(areas.max(initial=0)), False, "cube not found (no red blob large enough)")
    if len(big) > 1:
        return CubeDetection(None, 0.0, False, f"ambiguous: {len(big)} red blobs")
    i = big[0]
    x, y, w, h, area = stats[i]
    if area > params.max_area_px:
        return CubeDetection(None, float(area), False, f"red blob of {area} px is too large for the cube")
    H, W = mask.shape
    b = params.border_px
    if x < b or y < b or x + w > W - b or y + h > H - b:
        return CubeDetection(None, float(area), False, "cube cut by the image border")
    pad = 3
    y0, y1, x0, x1 = max(y - pad, 0), min(y + h + pad, H), max(x - pad, 0), min(x + w + pad, W)
    crop = image_bgr[y0:y1, x0:x1].astype(np.float64)
    # redness: how far red exceeds the other channels; saturates inside the cube, fades at AA edges
    redness = crop[..., 2] - np.maximum(crop[..., 0], crop[..., 1])
    inside = redness[labels[y0:y1, x0:x1] == i]
    full = np.median(inside) if inside.size else 1.0
    weight = np.clip(redness / max(full, 1e-6), 0.0, 1.0)
    weight[weight < 0.2] = 0.0  # background noise never counts
    yy, xx = np.mgrid[y0:y1, x0:x1]
    total = weight.sum()
    return CubeDetection((float((weight * xx).sum() / total), float((weight * yy).sum() / total)), float(area), True)
