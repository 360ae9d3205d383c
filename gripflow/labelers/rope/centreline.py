"""Sub-pixel geometry of a rope's centreline on its mask and image (pure functions).

The skeleton gives a rope's topology and a first path; these put that path where
the rope is: on the middle of the mask's cross-sections, its ends on their round
caps and at half contrast in the image. Coordinates are (u, v) = (column, row).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from gripflow.labelers.rope.kernels import (arc_lengths, centre_step, circle_span_middle, end_tangent, fit_cap,
                                           march_to_edge)
from gripflow.labelers.rope.pixel_kernels import end_edge_offset

# refine_ends' profile: 0.1 px steps across a rope end, the rope's stretch past the blurred edge, the
# background's beyond it, and the last step the edge may lie at
_STEPS = np.arange(-4.0, 5.0 + 1e-9, 0.1)
_INSIDE_AT = np.flatnonzero((_STEPS >= -3.5) & (_STEPS <= -2.5))
_OUTSIDE_AT = np.flatnonzero(_STEPS >= 3.5)
_LAST_AT = int(np.flatnonzero(_STEPS <= 1.0).max())

__all__ = ["cap_end", "centre_on_mask", "close_ends", "extend_end", "refine_ends", "sample"]


def sample(image: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Bilinear samples of a float32 image at (..., 2) (u, v) points; 0 outside."""
    shape = pts.shape[:-1]
    grid = pts.reshape(-1 if len(shape) < 2 else shape[0], 1 if len(shape) < 2 else -1, 2).astype(np.float32)
    vals = cv2.remap(image, grid[..., 0], grid[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return vals.reshape(shape)


def centre_on_mask(uv: np.ndarray, inside: np.ndarray, width: float) -> tuple[np.ndarray, float]:
    """Move each point of a dense centreline (K, 2) to the middle of the mask's cross-section through it.

    Each point's cross-section is sampled along its normal (bilinear on the 0/1 mask, so the
    edges are found to a fraction of a pixel where the mask crosses 0.5). Where the section is
    not one clean run of about the rope's width (a crossing, where the other strand widens it;
    the image border) the point takes its neighbours' offset instead.

    Returns the moved points and the median cross-section width (px). The tangent is
    smoothed over a quarter width, the offsets over 1.5 points (compiled:
    :func:`gripflow.labelers.rope.kernels.centre_step`).
    """
    moved, section, ok = centre_step(inside, np.ascontiguousarray(uv, dtype=np.float64), float(width))
    return (moved, float(section)) if ok else (uv, width)


def cap_end(end: np.ndarray, direction: np.ndarray, boundary: np.ndarray, radius: float) -> np.ndarray:
    """The tip of a rope end's round cap: a circle fitted to the mask's outline around ``end``.

    The cap's centre lies on the rope's axis one radius in from the end. The axis leaves it
    through the middle of the outline's stretch that keeps to the circle (on a narrow rope,
    whose outline is too coarse for that, through the arc's centroid), so the fit gives the
    end and its direction without the path's last, bent stretch. Keeps ``end`` when the fit
    is not a plausible cap.

    Parameters
    ----------
    end : (2,) first guess (u, v); direction : (2,) outward, roughly
    boundary : (M, 2) outline pixel centres (u, v)
    radius : float
        Half the rope's width, px.
    """
    n = math.hypot(*direction)
    if n == 0 or radius < 2:
        return end
    d0 = direction / n
    c0 = end - radius * d0
    ok, cu, cv, r, au, av = fit_cap(boundary, c0[0], c0[1], d0[0], d0[1], radius)
    if not ok or not (0.6 * radius < r < 1.5 * radius) or math.hypot(cu - c0[0], cv - c0[1]) > 0.8 * radius:
        return end
    arc = np.array([au, av])
    # A round cap has no apex of its own: the end is where the rope's axis leaves it, in the
    # middle of the outline's stretch that keeps to the circle (the last link's straight sides
    # leave it symmetrically about that link's axis, however the rope bends further in).
    if r >= 10.0:  # (a narrow cap's outline is too coarse to say where it leaves the circle)
        mid = circle_span_middle(boundary, cu, cv, r, math.atan2(av, au), 0.8)
        if np.isfinite(mid):
            arc = np.array([math.cos(mid), math.sin(mid)])
    m = math.hypot(*arc)
    if m == 0:
        return end
    return np.array([cu, cv]) + (r + 0.5) * arc / m  # outline pixel centres lie half a pixel inside the mask's edge


def _extension(path: np.ndarray, inside: np.ndarray, reach: float, first: bool) -> tuple[float, float] | None:
    """Where :func:`extend_end` puts the new end point (``first``: of the path read backwards), or None."""
    du, dv = end_tangent(path, reach, first)
    n = math.hypot(du, dv)  # (Python's correctly rounded norm, as ever: the labels stay bit for bit)
    if n == 0:
        return None
    du, dv = du / n, dv / n
    u, v = (path[0, 0], path[0, 1]) if first else (path[-1, 0], path[-1, 1])
    end = march_to_edge(inside, u, v, du, dv, 4.0 * reach, 0.25)
    return (u + du * end, v + dv * end) if end > 0.25 else None


def extend_end(path: np.ndarray, inside: np.ndarray, reach: float) -> np.ndarray:
    """Carry the path's last point along its end direction to the mask's edge (ends skeletonise short).

    The direction is the path's over its last ``reach`` pixels; the edge is where the
    bilinear 0/1 mask crosses 0.5, to a fraction of a pixel.
    """
    new = _extension(np.ascontiguousarray(path, dtype=np.float64), inside, reach, False)
    return path if new is None else np.vstack([path, [new]])


def close_ends(uv: np.ndarray, inside: np.ndarray, mask_u8: np.ndarray, width: float,
               ends: tuple[bool, bool] = (True, True)) -> np.ndarray:
    """Carry a centred centreline's (K, 2) ends out to the mask's edge (:func:`extend_end`) and
    onto their round caps (:func:`cap_end`), whose last stretch the path bends with.

    ``inside`` is the mask as float32 0/1, ``mask_u8`` as uint8; ``width`` the rope's, px.
    ``ends`` says which of the first and last ends to close: an end touching another stretch of the
    rope has no edge or cap of its own there (the mask runs on into that stretch).
    """
    reach = max(3.0, 0.75 * width)
    uv = np.ascontiguousarray(uv, dtype=np.float64)
    if ends[0]:  # (extend_end on the path read backwards, without reversing it)
        new = _extension(uv, inside, reach, True)
        if new is not None:
            uv = np.vstack([[new], uv])
    if ends[1]:
        new = _extension(uv, inside, reach, False)
        if new is not None:
            uv = np.vstack([uv, [new]])
    contours, _ = cv2.findContours(mask_u8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if contours:
        boundary = np.vstack([c.reshape(-1, 2) for c in contours]).astype(np.float64)
        if ends[0]:
            uv[0] = cap_end(uv[0], uv[0] - uv[min(int(reach), len(uv) - 1)], boundary, 0.5 * width)
        if ends[1]:
            uv[-1] = cap_end(uv[-1], uv[-1] - uv[max(len(uv) - 1 - int(reach), 0)], boundary, 0.5 * width)
    return uv


def refine_ends(path: np.ndarray, image_bgr: np.ndarray, max_warm: float, width: float,
                ends: tuple[bool, bool] = (True, True)) -> np.ndarray:
    """Move both ends of a centreline (K, 2) to where the image itself says the rope ends.

    A colour threshold set for every shade of a rope cuts its edge below half contrast, so a
    mask ends a pixel or so past the rope. Along the end direction the rope score
    (``max(B, G, R) + 3 min(R - B, max_warm)`` of ``image_bgr``) is sampled (a
    3 px wide band, 0.1 px steps) and the end put where it crosses halfway between the rope
    just inside the mask's end and the background just beyond it; the move is bounded to
    [-2.5, +1] px, and an end with no clear edge (contrast below a quarter of the
    rope's own) keeps the mask's answer. ``ends`` says which of the first and last ends to move (an
    end touching another stretch of the rope has no edge of its own).
    """
    out = path.copy()
    for end in (0, -1):
        if not ends[end]:
            continue
        p = path if end == -1 else path[::-1]
        tail = np.ascontiguousarray(p[-4 * int(width + 4):])
        arc = arc_lengths(tail)
        j = min(max(int(np.searchsorted(arc, arc[-1] - max(3.0, 0.75 * width))), 0), len(arc) - 2)
        d = tail[-1] - tail[j]
        n = math.hypot(*d)
        if n == 0:
            continue
        d = d / n
        t = end_edge_offset(image_bgr, max_warm, tail[-1, 0], tail[-1, 1], d[0], d[1], _STEPS, _INSIDE_AT,
                            _OUTSIDE_AT, _LAST_AT)
        if not np.isfinite(t):
            continue
        out[end] = p[-1] + t * d
    return out
