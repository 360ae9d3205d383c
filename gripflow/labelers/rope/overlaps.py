"""Stretches of a rope that overlap in its image, and paths through crossings (pure functions).

Where two stretches of the rope overlap (a crossing too shallow to merge into one junction,
strands side by side, or one lying on the other) the skeleton runs one branch along both, and
the rope's walk passes along it twice (:func:`gripflow.labelers.rope.trace.trace_path`). These
read what the overlap is from its width, which side each strand keeps, and where each strand
lies; and they draw a walk straight through its crossings, and compare walks with the last
passing label. Coordinates are (row, col) pixels of the skeleton graph.
"""

from __future__ import annotations

import numpy as np

from gripflow.labelers.rope.skeleton import Branch, SkeletonGraph, degrees, port_direction

PRIOR_REACH = 1.5  # the farthest node's distance, in rope widths, within which the last passing label picks a reading

__all__ = ["PRIOR_REACH", "mean_node_distance", "nearest_reading", "node_distances", "overlap_candidates", "overlap_kind",
           "overlap_sides", "path_length", "place_strands", "through_crossings"]


def _cross(t: np.ndarray, d: np.ndarray) -> float:
    return float(t[0] * d[1] - t[1] * d[0])


def overlap_candidates(g: SkeletonGraph, odd: list[int]) -> list[list[int]]:
    """Sets of branches to walk twice so that every junction in ``odd`` (degree 3) becomes a crossing.

    Each set pairs the odd junctions by branches that join two of them directly: where two stretches
    of the rope lie side by side, or cross at so shallow an angle that the skeleton runs one line
    along their overlap, the rope passes along that line twice.
    """
    if len(odd) % 2 or len(odd) > 4:
        return []
    first, rest = odd[0], odd[1:]
    out = []
    for partner in rest:
        for i, br in enumerate(g.branches):
            if {br.a, br.b} == {first, partner} and br.a != br.b:
                left = [n for n in rest if n != partner]
                for more in (overlap_candidates(g, left) if left else [[]]):
                    out.append([i, *more])
    return out


def overlap_kind(width: np.ndarray) -> str:
    """What a twice-walked stretch is, by its width profile (rope widths, along it).

    ``"crossing"``: two strands crossing at a shallow angle make an overlap that narrows to about one
    width at the crossing and widens steadily from there to both ends. ``"side"``: strands lying side
    by side keep about two widths, and each keeps its side. ``"stacked"``: one lies on the other, about
    one width throughout, and the mask does not show which strand leaves by which end; so too strands
    side by side that close in below 1.25 widths at an end (its last 15 %), where they may cross.
    """
    k = len(width)
    if k < 8:
        return "crossing"
    q = [float(np.median(width[int(k * a):max(int(k * b), int(k * a) + 1)])) for a, b in
         ((0.15, 0.3), (0.4, 0.6), (0.7, 0.85))]
    if q[1] < 1.3 and min(q[0], q[2]) > q[1] + 0.25:
        return "crossing"
    if q[1] < 1.5:
        return "stacked"
    ends = [float(np.median(width[:max(int(k * 0.15), 1)])), float(np.median(width[int(k * 0.85):]))]
    # strands side by side that close in to one width at an end may cross there: the side each
    # leaves by is then not seen
    return "stacked" if min(ends) < 1.25 else "side"


def _point_out(br: Branch, end: int, arc_px: float) -> np.ndarray:
    """The branch's pixel ``arc_px`` along it from its end ``end`` (0: start, 1: finish), or its far end."""
    pts = br.pixels if end == 0 else br.pixels[::-1]
    d = np.hypot(*np.diff(pts, axis=0).T).cumsum()
    return pts[min(int(np.searchsorted(d, arc_px)) + 1, len(pts) - 1)]


def overlap_sides(g: SkeletonGraph, seq: list[tuple[int, int]], doubled: dict[int, tuple[int, bool]],
                   reach: int, skip: float, away: float) -> dict[int, tuple[float, float]] | None:
    """Which side of each twice-walked stretch each of its walks keeps, or None when the walk is implausible.

    ``doubled`` maps both copies of a twice-walked branch to (the original, whether its stretch is a
    crossing). For each walk through a copy, the side (+1 / -1, left / right of the branch run from its
    start to its finish) the strand arrives on and leaves on is read from the branches before and after
    it (``away`` px along those branches). Strands lying side by side keep their side; strands
    crossing in the overlap swap it. The two
    walks of one stretch must lie on opposite sides. Returns walk position -> (side at the start, side
    at the finish).
    """
    sides, seen = {}, {}
    for k, (br_i, end) in enumerate(seq):
        if br_i not in doubled:
            continue
        if k == 0 or k == len(seq) - 1:
            return None
        orig, crossing = doubled[br_i]
        br = g.branches[br_i]
        before, after = seq[k - 1], seq[k + 1]
        if doubled.get(before[0], (None,))[0] == orig or doubled.get(after[0], (None,))[0] == orig:
            return None  # the walk turns back onto the stretch's other copy: no strand runs so
        # the neighbouring branch at this branch's start (a) and at its finish (b): which side of this
        # branch's line it lies on a little way out (a strand touching this one runs parallel to it there)
        at_a, at_b = (before, after) if end == 0 else (after, before)
        p_a = _point_out(g.branches[at_a[0]], 1 - at_a[1] if at_a is before else at_a[1], away)
        p_b = _point_out(g.branches[at_b[0]], 1 - at_b[1] if at_b is before else at_b[1], away)
        t_a = port_direction(br, 0, reach, g.node_rc[br.a], skip)
        t_b = -port_direction(br, 1, reach, g.node_rc[br.b], skip)
        s_a = np.sign(_cross(t_a, p_a - g.node_rc[br.a]))
        s_b = np.sign(_cross(t_b, p_b - g.node_rc[br.b]))
        if s_a == 0 or s_b == 0 or (s_a == s_b) == crossing:
            return None
        if orig in seen and seen[orig] == s_a:
            return None
        seen[orig] = s_a
        sides[k] = (s_a, s_b)
    return sides


def place_strands(g: SkeletonGraph, seq: list[tuple[int, int]], sides: dict[int, tuple[float, float]],
              width_px: float, section_px) -> list[np.ndarray]:
    """The walk's pixels, each twice-walked stretch moved to the side its strand keeps.

    The two strands of a stretch ``W`` wide lie ``(W - width_px) / 2`` either side of its middle (none
    where one lies on the other, half a width where they lie side by side); in a crossing the strand
    changes side where the stretch is narrowest.
    """
    path = []
    for k, (br_i, end) in enumerate(seq):
        pts = g.branches[br_i].pixels
        if k in sides and len(pts) > 2:
            s_a, s_b = sides[k]
            t = np.gradient(pts, axis=0)
            t = t / np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-9)[:, None]
            normal = np.stack([-t[:, 1], t[:, 0]], axis=1)  # the side _cross calls positive
            wide = np.convolve(np.pad(section_px(pts), 2, mode="edge"), np.ones(5) / 5, mode="valid")
            apart = np.clip(0.5 * (wide - width_px), 0.0, 0.5 * width_px)
            inner = wide[2:-2] if len(wide) > 4 else wide
            side = np.where(np.arange(len(pts)) < int(np.argmin(inner)) + (2 if len(wide) > 4 else 0), s_a, s_b)
            pts = pts + (apart * side)[:, None] * normal
        pts = pts if end == 0 else pts[::-1]
        path.append(pts if not path else pts[1:])
    return path


def through_crossings(g: SkeletonGraph, seq: list[tuple[int, int]], pieces: list[np.ndarray], width_px: float,
                       reach: int) -> np.ndarray:
    """The walk's path (K, 2) with each pass through a crossing drawn as the strand runs, not as the skeleton.

    Inside a wide crossing the skeleton runs to its junctions and along the short branch between
    them, so a strand would bend in and out of it and the nodes past it would slip along the rope.
    Within the crossing's reach (three quarters of a width past its own) the path is replaced by a
    cubic Hermite curve from where the strand enters to where it leaves, along its directions there.
    """
    deg = degrees(g)
    path = np.vstack(pieces)
    joins = np.cumsum([len(p) for p in pieces])[:-1] - 1  # the index of each piece's last pixel
    out, last = [], 0
    for (br_i, end), j in zip(seq[:-1], joins):
        br = g.branches[br_i]
        node = br.b if end == 0 else br.a
        if deg.get(node, 0) != 4:
            continue
        r = 0.75 * width_px + g.node_radius.get(node, 0.0)
        d = np.hypot(*(path - g.node_rc[node]).T)
        i0, i1 = j, j
        while i0 > last and d[i0] < r:
            i0 -= 1
        while i1 < len(path) - 1 and d[i1] < r:
            i1 += 1
        if i1 - i0 < 2 or i0 <= last or i1 >= len(path) - 1:
            continue  # (a crossing at the rope's end keeps the skeleton's end)
        p0, p1 = path[i0], path[i1]
        t0 = p0 - path[max(i0 - reach, last)]
        t1 = path[min(i1 + reach, len(path) - 1)] - p1
        span = float(np.hypot(*(p1 - p0)))
        t0 = t0 / max(np.hypot(*t0), 1e-9) * span
        t1 = t1 / max(np.hypot(*t1), 1e-9) * span
        u = np.linspace(0.0, 1.0, max(int(np.ceil(span)), 2) + 1)[1:-1, None]
        h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
        out.append(path[last:i0 + 1])
        out.append(h00 * p0 + h10 * t0 + h01 * p1 + h11 * t1)
        last = i1
    out.append(path[last:])
    return np.vstack(out)


def nearest_reading(paths: list[np.ndarray], prior_rc: np.ndarray, width_px: float, *,
                    farthest: bool = True) -> int | None:
    """The index of the path clearly nearest ``prior_rc`` (both ways round), within ``PRIOR_REACH`` rope
    widths and at most half as far as the next; or None.

    Near by its farthest node (two pairings of a crossing differ in one stretch only, which a mean
    blurs), or with ``farthest`` False by its mean node distance.
    """
    measure = (lambda p: node_distances(p, prior_rc).max()) if farthest else (lambda p: mean_node_distance(p, prior_rc))
    off = np.array([min(measure(p), measure(p[::-1])) for p in paths])
    order = np.argsort(off)
    if off[order[0]] > PRIOR_REACH * width_px or (len(off) > 1 and off[order[0]] > 0.5 * off[order[1]]):
        return None
    return int(order[0])


def path_length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def node_distances(path: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Distances of ``len(nodes)`` points spaced evenly along ``path`` from ``nodes`` (both (row, col))."""
    from gripflow.labelers.rope.kernels import resample

    return np.linalg.norm(resample(np.ascontiguousarray(path, dtype=np.float64), len(nodes)) - nodes, axis=1)


def mean_node_distance(path: np.ndarray, nodes: np.ndarray) -> float:
    return float(node_distances(path, nodes).mean())
