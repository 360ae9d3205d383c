"""A rope mask as a real camera gives it, made whole: holes filled, specks dropped, gaps bridged (pure functions).

A segmentation of a real frame has pin holes (glare, the plate's reflections),
specks and blobs off the rope, and short gaps where glare or a finger cuts it. Left
alone, each hole becomes a loop in the skeleton and each loop a false junction; each
gap leaves two ropes. :func:`clean_mask` repairs what it can tell apart from the
rope's own shape, by sizes measured in rope widths:

- a hole is background enclosed by the rope and small against its width (a loop of
  the rope itself encloses far more);
- a speck is a piece off the rope too small, or too thick for its length, to be rope;
- a gap is bridged where a piece of rope's end lies close to the main rope's end and
  both point at each other; other pieces are left for the caller to count.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["MAX_GAP_WIDTHS", "CleanedMask", "clean_mask", "components", "draw_bridge", "graph_ends", "pair_ends",
           "skeleton_gap_bridges", "u8_view"]

HOLE_AREA_WIDTHS2 = 0.35  # enclosed background up to this many squared rope widths is a hole
PIECE_AREA_WIDTHS2 = 1.5  # a piece off the rope smaller than this is a speck
BLOB_WIDTHS = 1.1  # a piece reaching farther than this from its edge is no rope (two touching strands: ~1.0)
MAX_GAP_WIDTHS = 1.5  # the longest gap bridged
MAX_TURN_DEG = 45.0  # the two ends' directions: the rope turns at most this much across a gap
MAX_OFFSET_WIDTHS = 1.25  # and each end lies ahead of the other, at most this far off its line (a face's
# middle is found to about half a width on a thick rope)


def u8_view(mask: np.ndarray) -> np.ndarray:
    """A bool mask as uint8 0/1 for OpenCV, without a copy where it can (a bool is one byte)."""
    mask = np.asarray(mask)
    return mask.view(np.uint8) if mask.dtype == bool else mask.astype(np.uint8)


def components(mask_u8: np.ndarray):
    """``cv2.connectedComponentsWithStats(mask_u8, connectivity=8)``: the same labels, stats and centroids
    (OpenCV numbers the components alike whatever the algorithm), by block-based decision trees
    (Grana's BBDT), several times quicker with statistics than the default on the labeller's masks."""
    return cv2.connectedComponentsWithStatsWithAlgorithm(mask_u8, 8, cv2.CV_32S, cv2.CCL_BBDT)


@dataclass(frozen=True)
class CleanedMask:
    """The repaired mask and what was done to it.

    Attributes
    ----------
    mask : (H, W) bool ndarray
        The main rope (bridged pieces included).
    holes_filled, specks_dropped, gaps_bridged : int
    pieces_px : tuple of int
        Areas of the rope-like pieces left over (not bridged): a second rope, or a part
        the rope's own mask lost.
    blobs_px : tuple of int
        Areas of the pieces dropped for being thicker than the rope (an object, a hand): the
        caller counts the large ones.
    """

    mask: np.ndarray
    holes_filled: int = 0
    specks_dropped: int = 0
    gaps_bridged: int = 0
    pieces_px: tuple[int, ...] = ()
    blobs_px: tuple[int, ...] = ()


def _skeleton_ends(piece: np.ndarray, width_px: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """A piece's ends: where its skeleton stops (row, col), and the unit direction it runs out in there.

    The skeleton's spurs (shorter than 1.2 widths: a cut face's corners) are pruned first, as the
    labeller prunes them; the direction is :func:`graph_ends`'.
    """
    from gripflow.labelers.rope.skeleton import build_graph, prune_spurs
    from gripflow.labelers.rope.thin_kernel import skeletonize

    y, x, h, w = _box(piece)
    box = np.pad(piece[y:y + h, x:x + w], 1)
    sk = skeletonize(box)
    rc = np.argwhere(box).astype(float)
    if sk.sum() < 3:
        return []
    g = prune_spurs(build_graph(sk), min_length_px=max(3.0, 1.2 * width_px))
    out = []
    for e, v, _ in graph_ends(g, width_px):
        # the skeleton stops at a corner of a flat (cut) face: the end's centre is the middle of
        # the piece's last half width along the rope
        local = rc[np.hypot(*(rc - e).T) <= 2 * width_px]
        along = (local - e) @ v
        face = local[along >= along.max() - 0.5 * width_px]
        out.append((face.mean(axis=0) + [y - 1, x - 1], v))
    return out


def graph_ends(graph, width_px: float) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """A skeleton graph's ends: each end node's (row, col), the unit direction the rope runs out in
    there, and the node.

    The direction is the end branch's from half a width to two widths in: past where a flat cut
    face pulls the skeleton to one of its corners, short of where the rope bends away.
    """
    degree: dict[int, int] = {}
    for br in graph.branches:
        degree[br.a] = degree.get(br.a, 0) + 1
        if br.b >= 0:
            degree[br.b] = degree.get(br.b, 0) + 1
    out = []
    for br in graph.branches:
        for end, node in ((0, br.a), (1, br.b)):
            if node < 0 or degree.get(node) != 1:
                continue
            pts = br.pixels if end == 0 else br.pixels[::-1]
            arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
            k0 = min(int(np.searchsorted(arc, min(0.5 * width_px, arc[-1] / 3))), len(pts) - 1)
            k1 = min(int(np.searchsorted(arc, min(2 * width_px, arc[-1]))), len(pts) - 1)
            v = pts[k0] - pts[k1]
            n = float(np.hypot(*v))
            if n > 1e-9:
                out.append((pts[0], v / n, node))
    return out


def skeleton_gap_bridges(graph, width_px: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Pairs of a skeleton's ends (row, col) to join across a gap, when it has more than two ends.

    A gap inside a loop leaves the rope in one piece, so :func:`clean_mask` cannot see it; the
    skeleton's ends pair as the pieces' do (:func:`pair_ends`), each connected part of the
    skeleton keeping its own two ends (a ring's own ends never close it).
    """
    ends = graph_ends(graph, width_px)
    if len(ends) <= 2:
        return []
    parent = list(range(len(graph.node_rc)))

    def find(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for br in graph.branches:
        if br.b >= 0:
            parent[find(br.a)] = find(br.b)
    pairs, _ = pair_ends(np.array([e for e, _, _ in ends]), np.array([d for _, d, _ in ends]),
                         [find(node) for _, _, node in ends], width_px)
    return [(ends[i][0], ends[j][0]) for i, j in pairs]


def _box(piece: np.ndarray) -> tuple[int, int, int, int]:
    x, y, w, h = cv2.boundingRect(u8_view(piece))
    return y, x, h, w


def pair_ends(points_rc: np.ndarray, directions: np.ndarray, groups: list[int], width_px: float, *,
              slack_widths: float = 1.0) -> tuple[list[tuple[int, int]], dict[int, int]]:
    """Which rope ends to join across a gap: the closest pairs first, each end once.

    Two ends pair when their gap is at most ``MAX_GAP_WIDTHS`` widths besides ``slack_widths`` (how far
    inside the mask the two points lie together: a skeleton stops about half a width short of each
    end, the middle of an end's last half width lies a quarter width in), the rope turns at most ``MAX_TURN_DEG`` from one to the other
    and each lies ahead of the other, at most ``MAX_OFFSET_WIDTHS`` off the line the other points
    along (ends side by side, pointing the same way, never pair). Ends of one group (a piece) pair only
    while the group keeps at least two ends: a rope has two.

    Parameters
    ----------
    points_rc : (E, 2) float ndarray
        The ends (row, col).
    directions : (E, 2) float ndarray
        Unit directions each end runs out in.
    groups : list of int
        The piece each end belongs to.
    width_px : float

    Returns
    -------
    pairs : list of (i, j)
    root : dict
        Each group's group after the joins (joined groups share one).
    """
    w = float(width_px)
    cos_turn = np.cos(np.radians(MAX_TURN_DEG))
    candidates = []
    for i in range(len(points_rc)):
        for j in range(i + 1, len(points_rc)):
            gap = points_rc[j] - points_rc[i]
            dist = float(np.hypot(*gap))
            if dist < 1e-9 or dist - slack_widths * w > MAX_GAP_WIDTHS * w:
                continue
            di, dj = directions[i], directions[j]
            ahead_i, ahead_j = float(di @ gap), float(dj @ -gap)
            off_i = abs(float(di[0] * gap[1] - di[1] * gap[0]))
            off_j = abs(float(dj[0] * gap[1] - dj[1] * gap[0]))
            if (float(di @ -dj) >= cos_turn and min(ahead_i, ahead_j) > 0
                    and max(off_i, off_j) <= MAX_OFFSET_WIDTHS * w):
                candidates.append((dist, i, j))
    parent = {g: g for g in groups}
    count: dict[int, int] = {}
    for g in groups:
        count[g] = count.get(g, 0) + 1

    def find(g):
        while parent[g] != g:
            parent[g] = parent[parent[g]]
            g = parent[g]
        return g

    used, pairs = set(), []
    for _, i, j in sorted(candidates):
        if i in used or j in used:
            continue
        ri, rj = find(groups[i]), find(groups[j])
        if ri == rj:
            if count[ri] < 4:
                continue  # that would close the rope on itself
            count[ri] -= 2
        else:
            parent[rj] = ri
            count[ri] += count[rj] - 2
        used.update((i, j))
        pairs.append((i, j))
    return pairs, {g: find(g) for g in groups}


def draw_bridge(mask: np.ndarray, a_rc: np.ndarray, b_rc: np.ndarray, width_px: float) -> None:
    """Draw a rope's width of mask (bool, in place) from ``a_rc`` to ``b_rc``."""
    if mask.dtype != bool or not mask.flags.c_contiguous:
        raise ValueError(f"draw_bridge draws into a C-contiguous bool mask, got {mask.dtype}")
    cv2.line(mask.view(np.uint8), (int(round(a_rc[1])), int(round(a_rc[0]))),
             (int(round(b_rc[1])), int(round(b_rc[0]))), 1, max(1, int(round(width_px))), cv2.LINE_8)


def clean_mask(mask: np.ndarray, width_px: float, *, box: tuple[int, int, int, int] | None = None) -> CleanedMask:
    """Fill the rope mask's holes, drop its specks, bridge its short gaps.

    Parameters
    ----------
    mask : (H, W) bool ndarray
        A rope mask, possibly in pieces; the largest piece is the rope.
    width_px : float
        The rope's width.
    box : (x, y, w, h), optional
        The mask's bounding box, when the caller knows it (saves a scan of the whole mask).

    Returns
    -------
    CleanedMask
        Its ``mask`` is ``mask`` itself where nothing needed repair, else a new array.
    """
    mask = np.asarray(mask, dtype=bool)
    x, y, bw, bh = box if box is not None else cv2.boundingRect(u8_view(mask))
    if bw == 0 or not np.isfinite(width_px) or width_px <= 0:
        return CleanedMask(mask)
    w = float(width_px)
    pad = int(np.ceil(MAX_GAP_WIDTHS * w)) + 2
    y0, x0 = max(y - pad, 0), max(x - pad, 0)
    y1, x1 = min(y + bh + pad, mask.shape[0]), min(x + bw + pad, mask.shape[1])
    crop = np.ascontiguousarray(mask[y0:y1, x0:x1]).astype(np.uint8)
    # one pass over the crop finds every piece (outer contours) and every enclosed background (holes)
    contours, hierarchy = cv2.findContours(crop, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    parent = hierarchy[0][:, 3]
    outer = [i for i in range(len(contours)) if parent[i] < 0]
    inner = [i for i in range(len(contours)) if parent[i] >= 0]
    if len(outer) == 1 and not inner:
        return CleanedMask(mask)  # one piece, no holes: nothing to repair (the same array back)
    children: dict[int, list[int]] = {}
    for i in inner:
        children.setdefault(int(parent[i]), []).append(i)

    def pixels(i):  # a piece's own pixels: its outline's polygon and half the outline, less its holes'
        own = cv2.contourArea(contours[i]) + 0.5 * len(contours[i]) + 1
        return own - sum(max(cv2.contourArea(contours[c]) - 0.5 * len(contours[c]), 0.0) for c in children.get(i, ()))

    area = {i: pixels(i) for i in outer}
    main_i = max(outer, key=lambda i: area[i])  # the rope: the piece with the most pixels
    main = crop.copy()  # the crop less every other piece (erased below, their holes' insides kept)
    specks, pieces, piece_ids, blobs = 0, [], [], []
    for i in outer:
        if i == main_i:
            continue
        cv2.drawContours(main, contours, i, 0, -1, hierarchy=hierarchy, maxLevel=1)
        if area[i] < PIECE_AREA_WIDTHS2 * w * w:
            specks += 1
            continue
        piece = np.zeros_like(crop)
        cv2.drawContours(piece, contours, i, 1, -1, hierarchy=hierarchy, maxLevel=1)
        bx, by, bww, bhh = cv2.boundingRect(contours[i])
        thick = cv2.distanceTransform(np.pad(piece[by:by + bhh, bx:bx + bww], 1), cv2.DIST_L2, 3).max()
        if thick > BLOB_WIDTHS * w:  # a blob thicker than the rope (even where two strands touch) is not rope
            blobs.append(int(area[i]))
            continue
        pieces.append(piece > 0)
        piece_ids.append(i)
    main = main > 0
    bridged = 0
    left = []
    joined_ids = {main_i}
    if pieces:
        # join the pieces end to end where the gap is short and both ends point along it
        parts = [main] + pieces
        ends = [(k, e, d) for k, part in enumerate(parts) for e, d in _skeleton_ends(part, w)]
        # the ends are the middles of the pieces' last half widths: a quarter width in from each end
        pairs, root = pair_ends(np.array([e for _, e, _ in ends]).reshape(-1, 2),
                                np.array([d for _, _, d in ends]).reshape(-1, 2),
                                [k for k, _, _ in ends], w, slack_widths=0.5)
        joined = main.copy()
        for k, part in enumerate(parts[1:], start=1):
            if root.get(k, k) == root.get(0, 0):
                joined |= part
                joined_ids.add(piece_ids[k - 1])
            else:
                left.append(int(part.sum()))
        for i, j in pairs:  # those of the pieces now joined to the rope
            (ki, ei, _), (_, ej, _) = ends[i], ends[j]
            if root.get(ki, ki) == root.get(0, 0):
                draw_bridge(joined, ei, ej, w)
                bridged += 1
        main = joined
    # holes: background the rope encloses, small against its width (a loop of the rope encloses more)
    holes = 0
    fill = main.view(np.uint8)
    for i in inner:
        # the hole's contour runs through the rope's pixels around it: half of its length is outside it
        hole_px = cv2.contourArea(contours[i]) - 0.5 * len(contours[i])
        if int(parent[i]) in joined_ids and hole_px <= HOLE_AREA_WIDTHS2 * w * w:
            cv2.drawContours(fill, contours, i, 1, -1)
            holes += 1
    out = np.zeros(mask.shape, bool)
    out[y0:y1, x0:x1] = main
    return CleanedMask(out, holes, specks, bridged, tuple(left), tuple(blobs))
