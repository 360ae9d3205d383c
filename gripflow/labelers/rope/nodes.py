"""Rope labelling as pure functions: image → mask → ordered nodes, with quality flags.

Outside code depends on these names: :func:`segment`, :func:`find_tip`,
:func:`mask_to_nodes`, :func:`label_frame`, :class:`RopeNodes`, :class:`RopeLabel`, and
:class:`RopeParams` (kept in :mod:`gripflow.labelers.rope.params`).
Coordinates are (u, v) = (column, row) pixels, sub-pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from gripflow.labelers.rope.cleanup import components, draw_bridge, skeleton_gap_bridges, u8_view
from gripflow.labelers.rope.centreline import centre_on_mask, close_ends, refine_ends
from gripflow.labelers.rope.kernels import arc_lengths, end_distances, resample
from gripflow.labelers.rope.order_stats import median_f32, percentile_f32
from gripflow.labelers.rope.params import RopeParams
from gripflow.labelers.rope.pixel_kernels import red_pixels
from gripflow.labelers.rope.segmentation import rope_mask, rope_mask_box
from gripflow.labelers.rope.skeleton import build_graph, prune_spurs
from gripflow.labelers.rope.thin_kernel import skeletonize
from gripflow.labelers.rope.trace import trace_path, trace_touching
from gripflow.labelers.rope.touching import carry_touching_ends
from gripflow.labelers.rope.track import track_path
from gripflow.labelers.rope.world import respace_in_world

__all__ = ["RopeLabel", "RopeNodes", "RopeParams", "anchor_of", "find_tip", "label_frame", "mask_to_nodes", "segment"]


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
    touching : (bool, bool)
        Whether the first and the last end touch another stretch of the rope (where they stop is
        then not seen: :func:`label_frame` places them by the rope's length).
    """

    nodes_px: np.ndarray
    length_px: float
    ok: bool
    reason: str = ""
    width_px: float = 0.0
    path_px: np.ndarray | None = None
    touching: tuple[bool, bool] = (False, False)

    def reversed(self) -> "RopeNodes":
        """The same nodes the other way round (node 0 at the other end)."""
        path = None if self.path_px is None else self.path_px[::-1].copy()
        return RopeNodes(self.nodes_px[::-1].copy(), self.length_px, self.ok, self.reason, self.width_px, path,
                         self.touching[::-1])


@dataclass(frozen=True)
class RopeLabel:
    """The label of one frame: nodes, length, the tip, and the quality verdict.

    ``path_px`` (the dense (K, 2) centreline, tip first) and ``width_px`` are kept on
    labels that pass: the next frame follows that centreline (see :func:`label_frame`).
    """

    nodes_px: np.ndarray
    length_px: float
    ok: bool
    reason: str
    tip_px: tuple[float, float] | None
    mask_area_px: int
    path_px: np.ndarray | None = None
    width_px: float = 0.0
    anchor_nodes_px: np.ndarray | None = None  # the latest passing label's nodes before this frame ...
    anchor_age: int = 0  # ... and how many frames before it
    touching: tuple[bool, bool] = (False, False)  # whether the first / last end touches the rope (RopeNodes)


def anchor_of(prev: "RopeLabel | None") -> tuple[np.ndarray | None, int]:
    """The nodes of the latest passing label before this frame, and how many frames back it lies."""
    if prev is None:
        return None, 0
    if prev.ok:
        return prev.nodes_px, 1
    if prev.anchor_nodes_px is None:
        return None, 0
    return prev.anchor_nodes_px, prev.anchor_age + 1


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
    return rope_mask(image_bgr, params)[0]


def find_tip(image_bgr: np.ndarray, mask: np.ndarray, params: RopeParams, *,
             box: tuple[int, int, int, int] | None = None) -> tuple[float, float] | None:
    """Centroid (u, v) of the red tape on the rope, or None when no tape is visible.

    ``box``, the mask's bounding box ``(x, y, w, h)`` when the caller knows it, saves a scan.
    """
    c0, r0, w, h = box if box is not None else cv2.boundingRect(u8_view(mask))
    if w == 0:
        return None
    r0, c0, r1, c1 = max(r0 - 3, 0), max(c0 - 3, 0), r0 + h + 3, c0 + w + 3  # only look around the rope
    near = cv2.dilate(u8_view(mask[r0:r1, c0:c1]), np.ones((5, 5), np.uint8))
    # red in OpenCV's 8-bit HSV (hue within the tolerance of 0/180), tested only next to the rope
    tape = red_pixels(np.ascontiguousarray(image_bgr), near, r0, c0, params.tape_hue_tolerance,
                      params.tape_min_saturation, params.tape_min_value)
    # the tape is a few hundred pixels of a box a hundred times larger: label only its points' box
    pts = cv2.findNonZero(tape)
    if pts is None or len(pts) < params.min_tape_area_px:
        return None
    bx, by, bw, bh = cv2.boundingRect(pts)
    # the largest piece's centroid (OpenCV's: its pixels' integer coordinate sums over its area, exactly)
    n, _, stats, centroids = components(tape[by:by + bh, bx:bx + bw])
    if n < 2:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[best, cv2.CC_STAT_AREA] < params.min_tape_area_px:
        return None
    return float(centroids[best, 0] + c0 + bx), float(centroids[best, 1] + r0 + by)


def _length(uv: np.ndarray) -> float:
    return float(arc_lengths(np.ascontiguousarray(uv, dtype=np.float64))[-1])


def mask_to_nodes(mask: np.ndarray, n_nodes: int, *, tip_px: tuple[float, float] | None = None,
                  box: tuple[int, int, int, int] | None = None, prior_px: np.ndarray | None = None,
                  length_band_px: tuple[float, float] | None = None, _bridge: bool = True) -> RopeNodes:
    """Ordered, evenly spaced nodes along a binary mask of one linear object.

    Skeletonises the mask, builds the skeleton graph, prunes spurs shorter than
    1.2 rope widths, joins ends that face each other across a short gap when the
    skeleton has more than two (:func:`~gripflow.labelers.rope.cleanup.skeleton_gap_bridges`;
    the mask is bridged there and labelled again, the unbridged answer kept if that
    fails), passes self-crossings straight through (least bending), centres the path on the mask's cross-sections (sub-pixel), carries the ends
    that skeletonisation shortens out to the mask's edge and onto their round
    caps, and places ``n_nodes`` nodes evenly by arc length. Works on any such
    mask, whatever made it.

    Parameters
    ----------
    mask : (H, W) bool ndarray
    n_nodes : int
        At least 2.
    tip_px : (u, v), optional
        The tip; node 0 is then the end nearest to it.
    box : (x, y, w, h), optional
        The mask's bounding box, when the caller knows it (saves a scan of the whole mask).
    prior_px : (M, 2) ndarray, optional
        The last passing label's nodes (u, v): where two stretches of the rope lie one on the other,
        the reading nearer them is taken, and at a crossing the least-bending pairing turns too sharply
        through, the pairing nearer them (:func:`~gripflow.labelers.rope.trace.trace_path`).
    length_band_px : (lowest, highest), optional
        The rope's length in the image: rules out readings of an overlap that would make it too long or
        too short.

    An end that butts against another stretch of the rope (a T in the skeleton) is read as such
    (:func:`~gripflow.labelers.rope.trace.trace_touching`), and ``touching`` says which.

    Returns
    -------
    RopeNodes
        ``ok`` False with a reason for an empty mask, an unresolvable crossing,
        an ambiguous crossing or end, more or fewer than two ends, or branches off the
        path; ``nodes_px`` is then NaN.
    """
    if n_nodes < 2:
        raise ValueError(f"n_nodes must be at least 2, got {n_nodes}")
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be (H, W), got shape {mask.shape}")
    bad = lambda reason, w=0.0: RopeNodes(np.full((n_nodes, 2), np.nan), 0.0, False, reason, w)  # noqa: E731
    c0, r0, w, h = box if box is not None else cv2.boundingRect(u8_view(mask))
    if w == 0:
        return bad("empty mask")
    pad = 2
    r0, c0 = max(r0 - pad, 0), max(c0 - pad, 0)
    crop = mask[r0:r0 + h + 2 * pad, c0:c0 + w + 2 * pad]
    crop8 = crop.astype(np.uint8)
    dist = cv2.distanceTransform(crop8, cv2.DIST_L2, 5)
    half = float(percentile_f32(dist[crop], 90))  # about the half-width of the rope's wider stretches
    # The skeleton only gives the topology and a first path (the path is then centred on the
    # full-size mask), so a wide rope is thinned at half size: a quarter of the pixels and half
    # the passes. Thinning costs a pass per pixel of half-width, so a quarter of the width is
    # peeled off first with a cheap erosion (never enough to cut the rope).
    f = 2 if half >= 9.0 else 1
    work = crop8 if f == 1 else (cv2.resize(crop8 * 255, (crop8.shape[1] // f, crop8.shape[0] // f),
                                            interpolation=cv2.INTER_AREA) >= 128).astype(np.uint8)
    peel = int(0.5 * half / f) - 1
    if f > 1 and peel >= 2:  # (on a thin rope the peel changes how crossings skeletonise)
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * peel + 1, 2 * peel + 1))
        work = cv2.erode(work, k)
    skel = skeletonize(work)
    if not skel.any():
        return bad("empty skeleton")
    rc_full = np.minimum(np.argwhere(skel) * f + (f - 1) // 2, np.array(crop.shape) - 1)
    width = float(2 * median_f32(dist[rc_full[:, 0], rc_full[:, 1]]))
    graph = prune_spurs(build_graph(skel), min_length_px=max(3.0, 1.2 * width / f))
    if _bridge:
        bridges = skeleton_gap_bridges(graph, width / f)
        if bridges:
            # the rope is cut short (glare, a finger) where two of its ends face each other across a
            # short gap: bridge the mask there and label it again
            whole = mask.copy()
            for a_rc, b_rc in bridges:
                draw_bridge(whole, a_rc * f + 0.5 * (f - 1) + [r0, c0], b_rc * f + 0.5 * (f - 1) + [r0, c0], width)
            bridged = mask_to_nodes(whole, n_nodes, tip_px=tip_px, prior_px=prior_px, length_band_px=length_band_px,
                                    _bridge=False)
            if bridged.ok:
                return bridged
    start = None if tip_px is None else np.array([tip_px[1] - r0, tip_px[0] - c0]) / f
    limit = np.array(crop.shape) - 1

    def section_at(rc: np.ndarray) -> np.ndarray:  # the mask's local width at skeleton pixels, in the graph's px
        full = np.minimum(np.round(rc * f + 0.5 * (f - 1)).astype(int), limit)
        return 2.0 * dist[full[:, 0], full[:, 1]] / f

    prior = None if prior_px is None else (np.asarray(prior_px, float)[:, ::-1] - [r0, c0] - 0.5 * (f - 1)) / f
    band = None if length_band_px is None else (length_band_px[0] / f, length_band_px[1] / f)
    spur_px = max(3.0, 1.2 * width / f)
    path_rc, reason = trace_path(graph, width_px=width / f, start_rc=start, section_px=section_at, prior_rc=prior,
                                 length_band=band,
                                 regraph=lambda keep: prune_spurs(build_graph(skel), spur_px, keep_loops=keep))
    touching = (False, False)
    if reason.startswith("unresolvable crossing (a junction of 3") or (not reason and graph.loops_read_as_ends):
        # an end of the rope may butt against another stretch of it (a T, not a crossing); a loop read as
        # a P-shaped end was walked round whichever way its pixels ran: read which way from the T
        again, why, ends_touch = trace_touching(lambda keep: prune_spurs(build_graph(skel), spur_px, keep_loops=keep),
                                                width_px=width / f, start_rc=start, prior_rc=prior, length_band=band,
                                                waist_px=section_at)
        if not why:
            path_rc, reason, touching = again, "", ends_touch
        elif why.startswith("ambiguous"):
            reason = why
    if reason:
        return bad(reason, width)
    path_rc = path_rc * f + 0.5 * (f - 1)
    uv = np.ascontiguousarray(path_rc[:, ::-1], dtype=np.float64)
    if len(uv) < 3:
        return bad("rope too short to label", width)
    # even 1 px spacing, then smooth away the skeleton's pixel staircase
    uv = resample(uv, max(3, int(round(_length(uv))) + 1))
    sigma = max(1.0, width / 4)
    uv = ndimage.gaussian_filter1d(uv, sigma, axis=0, mode="nearest")
    # centre the line on the mask's cross-sections (the skeleton wanders off it at bends and ends)
    inside = crop8.astype(np.float32)
    for _ in range(2):  # on points 2 px apart, then back to 1 px
        uv = resample(uv, max(3, int(round(_length(uv) / 2)) + 1))
        uv, section = centre_on_mask(uv, inside, width)
    uv = resample(uv, max(3, int(round(_length(uv))) + 1))
    width = section
    uv = close_ends(uv, inside, crop8, width, ends=(not touching[0], not touching[1]))
    uv = uv + [c0, r0]
    if tip_px is not None and _tip_is_at_far_end(uv, np.asarray(tip_px, float), width):
        uv, touching = uv[::-1].copy(), touching[::-1]
    return RopeNodes(resample(uv, n_nodes), _length(uv), True, "", width, uv, tuple(touching))


def _tip_is_at_far_end(path: np.ndarray, tip: np.ndarray, width: float) -> bool:
    """Whether the tape lies on the path's last stretch rather than its first.

    The nearest *end* can be the wrong one when the rope's far end lies close to
    the tape; the tape's centroid lies on the rope one or two widths in from its
    end, so compare it with the path a couple of widths in from each end.
    """
    head, tail = _tip_distances(path, tip, width)
    return tail < head


def _tip_distances(path: np.ndarray, tip: np.ndarray, width: float) -> tuple[float, float]:
    """Distance (px) from the tape's centroid to the path's first and to its last stretch (3 widths)."""
    path = np.ascontiguousarray(path, dtype=np.float64)
    stretch = min(3.0 * width, arc_lengths(path)[-1] / 4)
    head, tail = end_distances(path, float(tip[0]), float(tip[1]), stretch)
    return float(head), float(tail)


def _follow(mask: np.ndarray, prev: RopeLabel, n_nodes: int, tip_px, box) -> RopeNodes | None:
    """This frame's nodes from the previous label's centreline (:func:`track_path`), or None."""
    c0, r0, w, h = box
    pad = 2
    r0, c0 = max(r0 - pad, 0), max(c0 - pad, 0)
    crop8 = np.ascontiguousarray(mask[r0:r0 + h + 2 * pad, c0:c0 + w + 2 * pad], dtype=np.uint8)
    uv, width, _ = track_path(crop8, prev.path_px - [c0, r0], prev.width_px)
    if uv is None:
        return None
    uv = uv + [c0, r0]
    if tip_px is not None and _tip_is_at_far_end(uv, np.asarray(tip_px, float), width):
        return None  # the tape says the order changed: label from scratch
    return RopeNodes(resample(uv, n_nodes), float(arc_lengths(uv)[-1]), True, "", width, uv)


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
    unresolvable crossing, the tape away from both ends of the traced line (nodes NaN then:
    its order is unknown), a length outside ``params.length_band_px`` (and, with a
    calibration, a world length outside ``params.world_length_band`` of the rope's),
    nodes that jump more than ``params.max_jump_px`` from the previous good frame, a node that
    moved more than ``params.max_node_step_px`` a frame since the last passing label (up to
    ``params.anchor_frames`` back, across flagged frames: a crossing taken the wrong way round).
    """
    mask, areas, box = rope_mask_box(image_bgr, params)
    has_mask = box[2] > 0
    reasons = []
    world_length_m = None
    large = [a for a in areas if a >= 0.2 * max(areas, default=0)]
    if len(large) > 1:
        reasons.append(f"{len(large)} large components")
    tip = find_tip(image_bgr, mask, params, box=box) if has_mask else None
    nodes = None
    if prev is not None and prev.ok and prev.path_px is not None and has_mask and not any(prev.touching):
        # (a rope end touching the rope is found again from scratch: following cannot tell when it frees)
        nodes = _follow(mask, prev, params.n_nodes, tip, box)
    anchor, age = anchor_of(prev)
    if anchor is not None and age > params.anchor_frames:
        anchor, age = None, 0
    if nodes is None:
        nodes = mask_to_nodes(mask, params.n_nodes, tip_px=tip, box=box, prior_px=anchor,
                              length_band_px=params.length_band_px)
    if nodes.ok:
        touching = nodes.touching
        path = refine_ends(nodes.path_px, image_bgr, params.max_warm, nodes.width_px,
                           ends=(not touching[0], not touching[1]))
        hidden = None
        if any(touching) and calibration is not None and params.length_m:
            path, hidden = _place_touching_ends(path, touching, nodes.width_px, params.length_m, calibration)
        if hidden:
            nodes = RopeNodes(np.full_like(nodes.nodes_px, np.nan), nodes.length_px, False, hidden, nodes.width_px)
        else:
            nodes = RopeNodes(resample(path, params.n_nodes), float(arc_lengths(path)[-1]), True, "", nodes.width_px,
                              path, touching)
    if not nodes.ok:
        reasons.append(nodes.reason)
    elif calibration is not None:
        spaced = respace_in_world(nodes.path_px, params.n_nodes, calibration)
        if spaced is None:
            reasons.append("rope outside the calibrated region")
        else:
            nodes = RopeNodes(spaced[0], nodes.length_px, True, "", nodes.width_px, nodes.path_px, nodes.touching)
            world_length_m = spaced[1]
    if tip is not None and nodes.ok and nodes.path_px is not None:
        head, tail = _tip_distances(nodes.path_px, np.asarray(tip, float), nodes.width_px)
        if min(head, tail) > 1.5 * nodes.width_px:
            # the taped end is buried (it lies on another part of the rope): the traced line is not
            # the rope from end to end, so it gets no nodes rather than nodes in an unknown order
            reasons.append("tape not at an end of the traced rope")
            nodes = RopeNodes(np.full_like(nodes.nodes_px, np.nan), nodes.length_px, False, reasons[-1],
                              nodes.width_px)
        elif max(head, tail) < 1.5 * nodes.width_px:
            order = _order_by_anchor(nodes, anchor)
            if order is None:
                reasons.append("both rope ends lie at the tape: the order is a guess")
            else:
                nodes = order  # the last passing label, a few frames back, says which end is the tip
    if tip is None:
        reasons.append("no visible tip")
        if nodes.ok and prev is not None and np.all(np.isfinite(prev.nodes_px)):
            keep = np.linalg.norm(nodes.nodes_px - prev.nodes_px, axis=1).sum()
            flip = np.linalg.norm(nodes.nodes_px[::-1] - prev.nodes_px, axis=1).sum()
            if flip < keep:
                nodes = nodes.reversed()
    if nodes.ok and calibration is not None and params.length_m and world_length_m is not None:
        ratio = world_length_m / params.length_m
        lo_w, hi_w = params.world_length_band
        if not lo_w <= ratio <= hi_w:
            reasons.append(f"world length {ratio:.2f} of the rope's, outside [{lo_w:.2f}, {hi_w:.2f}]")
    if nodes.ok and prev is not None and prev.ok:  # prev is the previous frame's label
        jump = float(np.linalg.norm(nodes.nodes_px - prev.nodes_px, axis=1).mean())
        if jump > params.max_jump_px:
            reasons.append(f"nodes jumped {jump:.0f} px from the previous frame")
    if nodes.ok and anchor is not None and not reasons:
        # a label from scratch after flagged frames (a crossing resolved the wrong way round, an end
        # found on another strand) moves some node farther than the rope can move in that time
        step = float(np.linalg.norm(nodes.nodes_px - anchor, axis=1).max())
        if step > params.max_node_step_px * age:
            reasons.append(f"a node moved {step:.0f} px in {age} frame{'s' * (age > 1)} since the last passing "
                           f"label, more than {params.max_node_step_px:.0f} px a frame")
    b = params.border_px
    x, y, w, h = box
    if has_mask and (x < b or y < b or x + w > mask.shape[1] - b or y + h > mask.shape[0] - b):
        reasons.append("rope touches the image border")
    lo, hi = params.length_band_px
    if nodes.ok and not lo <= nodes.length_px <= hi:
        reasons.append(f"length {nodes.length_px:.0f} px outside [{lo:.0f}, {hi:.0f}]")
    ok = not reasons
    return RopeLabel(nodes.nodes_px, nodes.length_px, ok, "; ".join(reasons), tip,
                     int(np.count_nonzero(mask[y:y + h, x:x + w])),
                     nodes.path_px if ok else None, nodes.width_px if ok else 0.0,
                     None if ok else anchor, 0 if ok else age, nodes.touching if ok else (False, False))


def _order_by_anchor(nodes: RopeNodes, anchor: np.ndarray | None) -> RopeNodes | None:
    """``nodes`` in the order of the last passing label's nodes ``anchor``, where that order is clearly
    the nearer (mean node distance at most half the other's); None when there is no such label."""
    if anchor is None or not np.all(np.isfinite(anchor)):
        return None
    keep = float(np.linalg.norm(nodes.nodes_px - anchor, axis=1).mean())
    flip = float(np.linalg.norm(nodes.nodes_px[::-1] - anchor, axis=1).mean())
    if min(keep, flip) > 0.5 * max(keep, flip):
        return None
    if keep <= flip:
        return nodes
    return nodes.reversed()


MAX_TOUCHING_CARRY_WIDTHS = 1.5  # the farthest a touching end is carried on over the rope it touches


def _place_touching_ends(path: np.ndarray, touching: tuple[bool, bool], width_px: float, length_m: float,
                         calibration) -> tuple[np.ndarray, str]:
    """Carry the path's touching ends on over the stretch they touch until the rope has its length.

    An end that touches another stretch of the rope often lies over it, where the mask cannot show
    it stop; the calibrated length of the rest says how far it runs. Returns the path and "", or the
    path unchanged and why, when the rope is more than ``MAX_TOUCHING_CARRY_WIDTHS`` widths too short
    or too long (the end lies hidden along the rope, not across it: where, the mask does not show).
    """
    got = respace_in_world(path, 2, calibration)
    if got is None or got[1] <= 0:
        return path, ""
    length_px = float(arc_lengths(np.ascontiguousarray(path))[-1])
    extra_px = (length_m - got[1]) * length_px / got[1]
    if not np.isfinite(extra_px):
        return path, ""
    if abs(extra_px) > MAX_TOUCHING_CARRY_WIDTHS * width_px:
        return path, (f"a rope end touching the rope is hidden along it: the rest is {abs(extra_px):.0f} px too "
                      f"{'short' if extra_px > 0 else 'long'}")
    return carry_touching_ends(path, touching, extra_px, width_px), ""
