"""Rope labelling as pure functions: image → mask → ordered nodes, with quality flags.

Outside code depends on these names: :func:`segment`, :func:`find_tip`,
:func:`mask_to_nodes`, :func:`label_frame`, :class:`RopeNodes`, :class:`RopeLabel`.
Coordinates are (u, v) = (column, row) pixels, sub-pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from gripflow.datasets.geometry import polyline_length, resample_polyline
from gripflow.labelers.skeleton import build_graph, prune_spurs, trace_path

__all__ = ["RopeLabel", "RopeNodes", "RopeParams", "find_tip", "label_frame", "mask_to_nodes", "segment"]


@dataclass(frozen=True)
class RopeParams:
    """Thresholds of one rope and camera (see :meth:`from_card`).

    ``ropeness = max(B, G, R) + 3 (R - B)`` separates a warm, light rope from a
    dark background and the grey fingers; the tape is strongly red.
    """

    min_ropeness: float
    rope_ropeness: float | None = None  # the darkest rope's score; with it the threshold adapts to a warm background
    max_warm: float = 255.0  # R - B clips here: the red tape then scores like the rope, and its edges fall alike
    n_nodes: int = 16
    min_area_px: int = 300
    open_px: int = 3
    tape_hue_tolerance: int = 12
    tape_min_saturation: int = 120
    tape_min_value: int = 60
    min_tape_area_px: int = 12
    length_band_px: tuple[float, float] = (0.0, math.inf)
    length_m: float | None = None  # the rope's length as the calibration measures it (see from_card)
    world_length_band: tuple[float, float] = (0.95, 1.02)  # measured / expected length in the world
    max_jump_px: float = 25.0  # mean node displacement from the previous frame that is not a real motion
    border_px: int = 2
    refiner: object = None  # optional callable(image_bgr, mask) -> mask, e.g. a SAM 2-like segmenter

    @classmethod
    def from_card(cls, card) -> "RopeParams":
        """Thresholds halfway between the card's darkest rope shade and brightest background, and the
        length band from the rope's length at the lens's smallest and largest scale."""
        from gripflow.datasets.camera import CameraModel

        ap, rope = card.appearance, card.rope

        def ropeness(rgb, gain):
            r, g, b = (np.asarray(rgb, float) * gain)
            return max(r, g, b) + 3 * (r - b)

        rope_min = ropeness(rope.color_rgb, 0.72 * ap.light[0]) - 3 * ap.rope_color_jitter
        bg_mean = ropeness(np.add(ap.background_rgb_low, ap.background_rgb_high) / 2, 1.0)
        cam = CameraModel.from_spec(card.camera)
        ws = card.workspace
        xs = np.linspace(*ws.enclosure_x_m, 12)
        ys = np.linspace(*ws.enclosure_y_m, 9)
        pts = np.array([[x, y, rope.radius_m] for x in xs for y in ys])
        scale = cam.px_per_m(pts)
        band = (0.93 * rope.length_m * scale.min(), 1.05 * rope.length_m * scale.max())
        # the calibration maps pixels onto the plate (z = 0); the rope's axis lies one radius above it,
        # so it measures shorter by the parallax factor h / (h + r)
        height = abs(card.camera.position_m[2])
        r, _, b = rope.color_rgb
        warm = max(r - b, 0) * ap.light[1] + ap.rope_color_jitter * 2
        return cls(min_ropeness=(rope_min + bg_mean) / 2, rope_ropeness=rope_min, max_warm=warm, n_nodes=card.gt_nodes, length_band_px=band,
                   length_m=rope.length_m * height / (height + rope.radius_m))


@dataclass(frozen=True)
class RopeNodes:
    """Ordered nodes of one rope mask.

    Attributes
    ----------
    nodes_px : (n_nodes, 2) float ndarray
        (u, v) nodes evenly spaced by arc length, from the tip end when a tip was given.
    length_px : float
    ok : bool
    reason : str
        Why the nodes are not trustworthy ("" when ``ok``).
    width_px : float
        The rope's width estimated from the distance transform.
    path_px : (K, 2) float ndarray
        The dense sub-pixel centreline the nodes were placed on (1 px spacing).
    """

    nodes_px: np.ndarray
    length_px: float
    ok: bool
    reason: str = ""
    width_px: float = 0.0
    path_px: np.ndarray | None = None


@dataclass(frozen=True)
class RopeLabel:
    """The label of one frame: nodes, length, the tip, and the quality verdict."""

    nodes_px: np.ndarray
    length_px: float
    ok: bool
    reason: str
    tip_px: tuple[float, float] | None
    mask_area_px: int


def _rope_pixels(image_bgr: np.ndarray, params: RopeParams) -> np.ndarray:
    """``max(B, G, R) + 3 min(R - B, max_warm) >= threshold`` as an (H, W) bool mask (OpenCV SIMD kernels).

    The threshold is ``min_ropeness``; when a tenth of the image passes it (a warm,
    bright background), it moves halfway between the median (the background) and
    the top of the image's scores (the rope).

    Clipping the warmth keeps the anti-aliased edge of the far redder tape from
    passing at a lower coverage than the rope's own edge.
    """
    b, g, r = cv2.split(image_bgr)
    brightest = cv2.max(cv2.max(b, g), r)
    warm = cv2.min(cv2.subtract(r, b, dtype=cv2.CV_16S), np.full(r.shape, int(params.max_warm), np.int16))
    score = cv2.scaleAdd(warm, 3.0, brightest.astype(np.int16))
    threshold = params.min_ropeness
    if params.rope_ropeness is not None:
        # The background fills most of the view (the rope a few per cent): when a tenth of it already
        # passes, it is warm and bright, and the threshold moves halfway between it and the rope.
        sample = score[::8, ::8].ravel()
        if np.count_nonzero(sample >= threshold) >= 0.1 * sample.size:
            p50, p99 = np.percentile(score[::4, ::4], (50, 99.5))
            threshold = (p50 + max(params.rope_ropeness, p99)) / 2
    return score >= threshold


def _components(raw: np.ndarray, min_area: int) -> tuple[np.ndarray, list[int]]:
    n, labels, stats, _ = cv2.connectedComponentsWithStats(raw.astype(np.uint8), connectivity=8)
    areas = [int(a) for a in stats[1:, cv2.CC_STAT_AREA]]
    return labels, areas


def _segment(image_bgr: np.ndarray, params: RopeParams) -> tuple[np.ndarray, list[int]]:
    """The rope mask and the areas of every large candidate component (for the quality flags)."""
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        raise ValueError(f"image_bgr must be (H, W, 3), got shape {image_bgr.shape}")
    raw = _rope_pixels(image_bgr, params).astype(np.uint8)
    if params.open_px > 1:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (params.open_px, params.open_px))
        raw = cv2.morphologyEx(raw, cv2.MORPH_OPEN, k)
    # Find the components on a 4x smaller copy (cheap), then label only the largest one's box at full size.
    small = cv2.resize(raw, (raw.shape[1] // 4, raw.shape[0] // 4), interpolation=cv2.INTER_AREA)
    n, labels_s, stats, _ = cv2.connectedComponentsWithStats((small > 0).astype(np.uint8), connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA] * 16
    large = [int(a) for a in areas if a >= params.min_area_px]
    if not large:
        return np.zeros(raw.shape, bool), []
    x, y, w, h = (int(v) * 4 for v in stats[1 + int(np.argmax(areas)), :4])
    pad = 8
    y0, y1, x0, x1 = max(y - pad, 0), min(y + h + pad, raw.shape[0]), max(x - pad, 0), min(x + w + pad, raw.shape[1])
    labels, roi_areas = _components(raw[y0:y1, x0:x1], params.min_area_px)
    mask = np.zeros(raw.shape, bool)
    if roi_areas:
        mask[y0:y1, x0:x1] = labels == (int(np.argmax(roi_areas)) + 1)
    if params.refiner is not None:
        mask = np.asarray(params.refiner(image_bgr, mask), dtype=bool)
    return mask, large


def segment(image_bgr: np.ndarray, params: RopeParams) -> np.ndarray:
    """The rope's mask: colour threshold, cleanup, the largest plausible component.

    Parameters
    ----------
    image_bgr : (H, W, 3) uint8 ndarray
    params : RopeParams

    Returns
    -------
    (H, W) bool ndarray
        Empty when no component reaches ``params.min_area_px``.
    """
    return _segment(image_bgr, params)[0]


def find_tip(image_bgr: np.ndarray, mask: np.ndarray, params: RopeParams) -> tuple[float, float] | None:
    """Centroid (u, v) of the red tape on the rope, or None when no tape is visible."""
    c0, r0, w, h = cv2.boundingRect(mask.astype(np.uint8))
    if w == 0:
        return None
    r0, c0, r1, c1 = max(r0 - 3, 0), max(c0 - 3, 0), r0 + h + 3, c0 + w + 3  # only look around the rope
    hsv = cv2.cvtColor(image_bgr[r0:r1, c0:c1], cv2.COLOR_BGR2HSV)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    red = ((h <= params.tape_hue_tolerance) | (h >= 180 - params.tape_hue_tolerance)) & \
          (s >= params.tape_min_saturation) & (v >= params.tape_min_value)
    near = cv2.dilate(mask[r0:r1, c0:c1].astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    labels, areas = _components(red & near, params.min_tape_area_px)
    if not areas or max(areas) < params.min_tape_area_px:
        return None
    rc = np.argwhere(labels == int(np.argmax(areas)) + 1)
    return float(rc[:, 1].mean() + c0), float(rc[:, 0].mean() + r0)


def _extend_end(path: np.ndarray, mask: np.ndarray, reach: int) -> np.ndarray:
    """March from the path's last point along its end direction to the mask's edge (ends skeletonise short)."""
    k = min(reach, len(path) - 1)
    d = path[-1] - path[-1 - k]
    n = math.hypot(*d)
    if n == 0:
        return path
    d = d / n
    H, W = mask.shape
    step, t = 0.25, 0.0
    while True:
        u, v = path[-1] + d * (t + step)
        iu, iv = int(round(u)), int(round(v))
        if not (0 <= iu < W and 0 <= iv < H) or not mask[iv, iu]:
            break
        t += step
        if t > 4 * reach:
            break
    return np.vstack([path, path[-1] + d * t]) if t > 0 else path


def mask_to_nodes(mask: np.ndarray, n_nodes: int, *, tip_px: tuple[float, float] | None = None) -> RopeNodes:
    """Ordered, evenly spaced nodes along a binary mask of one linear object.

    Skeletonises the mask, builds the skeleton graph, prunes spurs shorter than
    1.2 rope widths, passes self-crossings straight through (least bending),
    recovers the ends that skeletonisation shortens, smooths to sub-pixel and
    places ``n_nodes`` nodes evenly by arc length. Works on any such mask,
    whatever made it.

    Parameters
    ----------
    mask : (H, W) bool ndarray
    n_nodes : int
        At least 2.
    tip_px : (u, v), optional
        The tip; node 0 is then the end nearest to it.

    Returns
    -------
    RopeNodes
        ``ok`` False with a reason for an empty mask, an unresolvable crossing,
        more or fewer than two ends, or branches off the path; ``nodes_px`` is
        then NaN.
    """
    from skimage.morphology import skeletonize

    if n_nodes < 2:
        raise ValueError(f"n_nodes must be at least 2, got {n_nodes}")
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be (H, W), got shape {mask.shape}")
    bad = lambda reason, w=0.0: RopeNodes(np.full((n_nodes, 2), np.nan), 0.0, False, reason, w)  # noqa: E731
    if not mask.any():
        return bad("empty mask")
    c0, r0, w, h = cv2.boundingRect(mask.astype(np.uint8))
    pad = 2
    r0, c0 = max(r0 - pad, 0), max(c0 - pad, 0)
    crop = mask[r0:r0 + h + 2 * pad, c0:c0 + w + 2 * pad]
    dist = cv2.distanceTransform(crop.astype(np.uint8), cv2.DIST_L2, 5)
    skel = skeletonize(crop)
    if not skel.any():
        return bad("empty skeleton")
    width = float(2 * np.median(dist[skel]))
    graph = prune_spurs(build_graph(skel), min_length_px=max(3.0, 1.2 * width))
    start = None if tip_px is None else np.array([tip_px[1] - r0, tip_px[0] - c0])
    path_rc, reason = trace_path(graph, width_px=width, start_rc=start)
    if reason:
        return bad(reason, width)
    uv = path_rc[:, ::-1].astype(np.float64)
    if len(uv) < 3:
        return bad("rope too short to label", width)
    # even 1 px spacing, then smooth away the skeleton's pixel staircase
    uv = resample_polyline(uv, max(3, int(round(polyline_length(uv))) + 1))
    sigma = max(1.0, width / 4)
    uv = ndimage.gaussian_filter1d(uv, sigma, axis=0, mode="nearest")
    reach = max(3, int(round(width)))
    uv = _extend_end(_extend_end(uv[::-1], crop, reach)[::-1], crop, reach)
    uv = uv + [c0, r0]
    if tip_px is not None and _tip_is_at_far_end(uv, np.asarray(tip_px, float), width):
        uv = uv[::-1].copy()
    return RopeNodes(resample_polyline(uv, n_nodes), polyline_length(uv), True, "", width, uv)


def _tip_is_at_far_end(path: np.ndarray, tip: np.ndarray, width: float) -> bool:
    """Whether the tape lies on the path's last stretch rather than its first.

    The nearest *end* can be the wrong one when the rope's far end lies close to
    the tape; the tape's centroid lies on the rope one or two widths in from its
    end, so compare it with the path a couple of widths in from each end.
    """
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    stretch = min(3.0 * width, arc[-1] / 4)
    head = path[arc <= stretch]
    tail = path[arc >= arc[-1] - stretch]
    return float(np.linalg.norm(tail - tip, axis=1).min()) < float(np.linalg.norm(head - tip, axis=1).min())


EXTRAPOLATE_CELLS = 2.0  # nodes up to two calibration-grid spacings past the grid still get world coordinates


def to_world(calibration, uv_px: np.ndarray):
    """``calibration.pixel_to_world`` reaching ``EXTRAPOLATE_CELLS`` grid spacings past the calibrated region.

    The cube cannot go as close to a wall as the rope can; this bounded, counted
    reach (``Lookup.n_extrapolated``) keeps a rope lying along a wall labelled.
    """
    return calibration.pixel_to_world(uv_px, extrapolate_px=EXTRAPOLATE_CELLS * calibration.spacing_px)


def _respace_in_world(path_px: np.ndarray, n_nodes: int, calibration) -> np.ndarray | None:
    """Nodes evenly spaced in world arc length (what the rope's physical nodes are).

    Where the path leaves the calibrated region (against the walls) the local
    scale of the nearest calibrated stretch is carried on; None when no part
    of the path is calibrated.
    """
    world = np.asarray(to_world(calibration, path_px))
    step_px = np.linalg.norm(np.diff(path_px, axis=0), axis=1)
    step_m = np.linalg.norm(np.diff(world, axis=0), axis=1)
    good = np.isfinite(step_m) & (step_px > 0)
    if not good.any():
        return None
    scale = np.full(len(step_px), np.nan)
    scale[good] = step_m[good] / step_px[good]
    idx = np.arange(len(scale))
    scale = np.interp(idx, idx[good], scale[good])  # nearest calibrated scale beyond the ends
    arc = np.concatenate([[0.0], np.cumsum(step_px * scale)])
    targets = np.linspace(0.0, arc[-1], n_nodes)
    return np.column_stack([np.interp(targets, arc, path_px[:, d]) for d in range(2)])


def label_frame(image_bgr: np.ndarray, params: RopeParams, *, prev: RopeLabel | None = None,
                calibration=None) -> RopeLabel:
    """The whole chain for one frame, keeping node order consistent with ``prev``.

    ``prev`` is the previous frame's label, flagged or not: its nodes keep the
    order when the tip is hidden, and a jump from a good previous label is flagged.

    With a ``calibration`` the nodes are spaced evenly along the rope in the
    world (as the physical nodes are) rather than in the distorted image.

    Node 0 is the taped tip when the tape is visible; when it is hidden the
    order that best matches the previous frame's nodes is kept, so the order
    never flips between frames. Flags (``ok`` False, all reasons joined): no
    visible tip, several large components, touching the image border, an
    unresolvable crossing, a length outside ``params.length_band_px`` (and, with a
    calibration, a world length outside ``params.world_length_band`` of the rope's),
    nodes that jump more than ``params.max_jump_px`` from the previous good frame.
    """
    mask, areas = _segment(image_bgr, params)
    reasons = []
    large = [a for a in areas if a >= 0.2 * max(areas, default=0)]
    if len(large) > 1:
        reasons.append(f"{len(large)} large components")
    tip = find_tip(image_bgr, mask, params) if mask.any() else None
    nodes = mask_to_nodes(mask, params.n_nodes, tip_px=tip)
    if not nodes.ok:
        reasons.append(nodes.reason)
    elif calibration is not None:
        spaced = _respace_in_world(nodes.path_px, params.n_nodes, calibration)
        if spaced is None:
            reasons.append("rope outside the calibrated region")
        else:
            nodes = RopeNodes(spaced, nodes.length_px, True, "", nodes.width_px, nodes.path_px)
    if tip is None:
        reasons.append("no visible tip")
        if nodes.ok and prev is not None and np.all(np.isfinite(prev.nodes_px)):
            keep = np.linalg.norm(nodes.nodes_px - prev.nodes_px, axis=1).sum()
            flip = np.linalg.norm(nodes.nodes_px[::-1] - prev.nodes_px, axis=1).sum()
            if flip < keep:
                nodes = RopeNodes(nodes.nodes_px[::-1].copy(), nodes.length_px, nodes.ok, nodes.reason,
                                  nodes.width_px, nodes.path_px[::-1].copy())
    if nodes.ok and calibration is not None and params.length_m:
        world = np.asarray(to_world(calibration, nodes.nodes_px))
        if np.all(np.isfinite(world)):
            ratio = polyline_length(world) / params.length_m
            lo_w, hi_w = params.world_length_band
            if not lo_w <= ratio <= hi_w:
                reasons.append(f"world length {ratio:.2f} of the rope's, outside [{lo_w:.2f}, {hi_w:.2f}]")
    if nodes.ok and prev is not None and prev.ok:  # prev is the previous frame's label
        jump = float(np.linalg.norm(nodes.nodes_px - prev.nodes_px, axis=1).mean())
        if jump > params.max_jump_px:
            reasons.append(f"nodes jumped {jump:.0f} px from the previous frame")
    b = params.border_px
    if mask.any() and (mask[:b].any() or mask[-b:].any() or mask[:, :b].any() or mask[:, -b:].any()):
        reasons.append("rope touches the image border")
    lo, hi = params.length_band_px
    if nodes.ok and not lo <= nodes.length_px <= hi:
        reasons.append(f"length {nodes.length_px:.0f} px outside [{lo:.0f}, {hi:.0f}]")
    return RopeLabel(nodes.nodes_px, nodes.length_px, not reasons, "; ".join(reasons), tip, int(mask.sum()))
