"""A rope's skeleton as a graph, pruned and traversed through its crossings (pure functions).

Follows the ideas of mBEST: endpoints and junctions from 3×3 neighbour counts,
spurs pruned by a length scaled with the rope's width, junctions that lie
close together merged into one crossing, and each crossing passed straight
through by pairing its branches with the least bending.
"""

from __future__ import annotations

import itertools
from collections import defaultdict
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from gripflow.labelers.rope.graph_kernel import skeleton_graph

__all__ = ["Branch", "SkeletonGraph", "build_graph", "prune_spurs", "trace_path"]


@dataclass
class Branch:
    """A chain of skeleton pixels (K, 2) as (row, col), between node ``a`` and node ``b`` (-1: none)."""

    pixels: np.ndarray
    a: int
    b: int

    @cached_property
    def length(self) -> float:
        d = np.diff(self.pixels, axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())


@dataclass
class SkeletonGraph:
    """Nodes are endpoints (degree 1) or junction clusters (degree >= 3); branches join them."""

    node_rc: list[np.ndarray] = field(default_factory=list)  # (row, col) of each node
    branches: list[Branch] = field(default_factory=list)
    node_radius: dict[int, float] = field(default_factory=dict)  # a merged crossing's reach from its centre, px

    def degree(self, node: int) -> int:
        return sum((br.a == node) + (br.b == node) for br in self.branches)

    def incident(self, node: int) -> list[int]:
        return [i for i, br in enumerate(self.branches) if node in (br.a, br.b)]


# 4-neighbours first, so a walk steps along edges before it cuts a corner
_OFFSETS = np.array([(-1, 0), (0, -1), (0, 1), (1, 0), (-1, -1), (-1, 1), (1, -1), (1, 1)])


def _neighbour_table(skel: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
    """Skeleton pixels (K, 2) as (row, col) and, for each, the indices of its 8-neighbours."""
    rc = np.argwhere(skel)
    index = np.full((skel.shape[0] + 2, skel.shape[1] + 2), -1, np.int64)
    index[rc[:, 0] + 1, rc[:, 1] + 1] = np.arange(len(rc))
    table = index[rc[:, None, 0] + 1 + _OFFSETS[None, :, 0], rc[:, None, 1] + 1 + _OFFSETS[None, :, 1]]
    return rc, [[j for j in row if j >= 0] for row in table.tolist()]


def _build_graph_python(skel: np.ndarray) -> SkeletonGraph:
    """The graph of a one-pixel-wide skeleton (bool (H, W)): the reference for :func:`build_graph`."""
    rc, nbrs = _neighbour_table(np.asarray(skel, dtype=bool))
    degree = [len(n) for n in nbrs]
    node_of = [-1] * len(rc)
    g = SkeletonGraph()
    # junction pixels (>= 3 neighbours) that touch form one node
    for start in range(len(rc)):
        if degree[start] >= 3 and node_of[start] < 0:
            node, stack, members = len(g.node_rc), [start], []
            node_of[start] = node
            while stack:
                p = stack.pop()
                members.append(p)
                for q in nbrs[p]:
                    if degree[q] >= 3 and node_of[q] < 0:
                        node_of[q] = node
                        stack.append(q)
            g.node_rc.append(rc[members].mean(axis=0))
    for p in range(len(rc)):
        if degree[p] <= 1 and node_of[p] < 0:
            node_of[p] = len(g.node_rc)
            g.node_rc.append(rc[p].astype(float))
    visited = [False] * len(rc)

    def walk(start_node: int, first: int, prev: int) -> Branch:
        path = [prev, first]
        p = first
        while node_of[p] < 0:
            visited[p] = True
            nxt = [q for q in nbrs[p] if q != path[-2] and (not visited[q] or node_of[q] >= 0)
                   and q not in path[-3:]]
            if not nxt:
                return Branch(rc[path].astype(float), start_node, -1)
            p = nxt[0]
            path.append(p)
        return Branch(rc[path].astype(float), start_node, node_of[p])

    for p in range(len(rc)):
        node = node_of[p]
        if node < 0:
            continue
        for q in nbrs[p]:
            if node_of[q] == node or visited[q]:
                continue
            if node_of[q] >= 0:  # two nodes side by side: a zero-length branch
                if node < node_of[q]:
                    g.branches.append(Branch(rc[[p, q]].astype(float), node, node_of[q]))
                continue
            g.branches.append(walk(node, q, p))
    if not g.node_rc and len(rc):  # no end and no junction: a closed loop
        node_of[0] = 0
        g.node_rc.append(rc[0].astype(float))
        g.branches.append(walk(0, nbrs[0][0], 0) if nbrs[0] else Branch(rc[:1].astype(float), 0, 0))
    return g


def build_graph(skel: np.ndarray) -> SkeletonGraph:
    """The graph of a one-pixel-wide skeleton (bool (H, W)).

    Nodes are clusters of touching pixels with three or more neighbours (junctions),
    numbered by their first pixel, then the pixels with at most one (ends). Branches
    are the chains walked from a node's pixel to the next node's pixel (4-neighbours
    first); touching pixels of two nodes make a zero-length branch. The walk is compiled
    (:func:`gripflow.labelers.rope.kernels.skeleton_graph`).
    """
    rc, node_rc, pixels, starts, a, b = skeleton_graph(np.ascontiguousarray(skel, dtype=np.bool_), _OFFSETS)
    g = SkeletonGraph(node_rc=[r for r in node_rc])
    rcf = rc.astype(float)
    for i in range(len(a)):
        g.branches.append(Branch(rcf[pixels[starts[i]:starts[i + 1]]], int(a[i]), int(b[i])))
    return g


def _incidence(g: SkeletonGraph) -> dict[int, list[int]]:
    """Node → the branches at it, in branch order (a loop counted once)."""
    inc: dict[int, list[int]] = defaultdict(list)
    for i, br in enumerate(g.branches):
        inc[br.a].append(i)
        if br.b != br.a:
            inc[br.b].append(i)
    return inc


def _degrees(g: SkeletonGraph) -> dict[int, int]:
    """Node → its degree (a loop counts twice)."""
    deg: dict[int, int] = defaultdict(int)
    for br in g.branches:
        deg[br.a] += 1
        deg[br.b] += 1
    return deg


def _merge_degree_two(g: SkeletonGraph, *, keep_loops: bool = False) -> None:
    """Join the two branches at every node left with degree 2 (lowest node first, repeatedly).

    A junction of a loop and one other branch counts as degree 2, so the loop becomes a tail (how a
    P-shaped rope end is read), unless ``keep_loops``.
    """
    while True:
        inc = _incidence(g)
        twos = [n for n, ids in inc.items() if 0 <= n < len(g.node_rc) and len(ids) == 2
                and not (keep_loops and any(g.branches[i].a == g.branches[i].b for i in ids))]
        if not twos:
            return
        node = min(twos)
        i1, i2 = inc[node]
        b1, b2 = g.branches[i1], g.branches[i2]
        p1 = b1.pixels if b1.b == node else b1.pixels[::-1]
        p2 = b2.pixels if b2.a == node else b2.pixels[::-1]
        end1 = b1.a if b1.b == node else b1.b
        end2 = b2.b if b2.a == node else b2.a
        merged = Branch(np.vstack([p1, p2[1:]]), end1, end2)
        for i in sorted((i1, i2), reverse=True):
            g.branches.pop(i)
        g.branches.append(merged)


def prune_spurs(g: SkeletonGraph, min_length_px: float, *, keep_loops: bool = False) -> SkeletonGraph:
    """Remove branches from an endpoint to a junction shorter than ``min_length_px``, shortest first, repeatedly.

    ``keep_loops``: as in the joining of the branches left at a node of degree 2 after each removal.
    """
    while True:
        deg = _degrees(g)
        spurs = [i for i, br in enumerate(g.branches) if br.length < min_length_px and
                 ((deg[br.a] == 1 and br.b >= 0 and deg[br.b] >= 3) or
                  (br.b >= 0 and deg[br.b] == 1 and deg[br.a] >= 3))]
        if not spurs:
            break
        shortest = min(spurs, key=lambda i: g.branches[i].length)
        g.branches.pop(shortest)
        _merge_degree_two(g, keep_loops=keep_loops)
    return g


def _merge_close_junctions(g: SkeletonGraph, max_gap_px: float) -> None:
    """A crossing often skeletonises to two Y-junctions joined by a short branch: make it one node."""
    while True:
        deg = _degrees(g)
        short = [i for i, br in enumerate(g.branches) if br.b >= 0 and br.a != br.b and br.length < max_gap_px
                 and deg[br.a] >= 3 and deg[br.b] >= 3]
        if not short:
            return
        i = min(short, key=lambda k: g.branches[k].length)
        br = g.branches.pop(i)
        keep, gone = br.a, br.b
        # the merged crossing reaches from the new centre out past both old junctions
        g.node_radius[keep] = br.length / 2 + max(g.node_radius.get(keep, 0.0), g.node_radius.pop(gone, 0.0))
        g.node_rc[keep] = (g.node_rc[keep] + g.node_rc[gone]) / 2
        for other in g.branches:
            if other.a == gone:
                other.a = keep
            if other.b == gone:
                other.b = keep


def _port_direction(br: Branch, end: int, reach: int, centre: np.ndarray | None = None, skip: float = 0.0) -> np.ndarray:
    """Unit direction of a branch leaving its end ``end`` (0: start, 1: finish).

    Measured over ``reach`` pixels starting where the branch leaves the disc of radius
    ``skip`` around ``centre`` (the crossing, where the skeleton bends toward the
    junction), so the direction is the rope's as it leaves the crossing.
    """
    pts = br.pixels if end == 0 else br.pixels[::-1]
    i0 = 0
    if centre is not None and skip > 0:
        outside = np.flatnonzero(np.hypot(*(pts - centre).T) > skip)
        i0 = int(outside[0]) if len(outside) else len(pts) - 1
    i0 = min(i0, max(len(pts) - 2, 0))
    k = min(i0 + reach, len(pts) - 1)
    d = pts[k] - pts[i0]
    n = np.hypot(*d)
    return d / n if n > 0 else d


_PAIRINGS = (((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2)))
_MAX_COMBINATIONS = 729  # 3 ** 6 crossings
_MERGE_WIDTHS = 3.0  # junctions closer than this many rope widths are one crossing
_MAX_TURN = 1.0  # 1 + cos of the outgoing directions: a strand turning more than 90 degrees in a crossing
_MAX_TURN_WIDE = 0.5  # ... or more than 60 degrees in a crossing merged from junctions spread wide:
_WIDE_CROSSING = 0.8  # reaching this many rope widths from its centre (a thick rope's closed loop)
_PRIOR_REACH = 1.5  # the farthest node's distance, in rope widths, within which the last passing label picks a reading


def _walk(g: SkeletonGraph, start: int, partner: dict) -> tuple[list[tuple[int, int]], int]:
    """Follow branches from end node ``start``; at a crossing leave by the port paired with the arrival.

    Returns the walk as (branch, end it was entered by: 0 its start, 1 its finish) and the node it stopped at
    (-1 where it came back to a branch it had used).
    """
    node, used, seq = start, set(), []
    inc = g.incident(start)
    if not inc:
        return seq, start
    br_i = inc[0]
    end = 0 if g.branches[br_i].a == start else 1
    while True:
        if br_i in used:
            return seq, -1
        used.add(br_i)
        seq.append((br_i, end))
        br = g.branches[br_i]
        node = br.b if end == 0 else br.a
        arrival = (br_i, 1 - end)
        if node < 0 or node not in partner:
            return seq, node
        br_i, end = partner[node][arrival]


def _cross(t: np.ndarray, d: np.ndarray) -> float:
    return float(t[0] * d[1] - t[1] * d[0])


def _overlap_candidates(g: SkeletonGraph, odd: list[int]) -> list[list[int]]:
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
                for more in (_overlap_candidates(g, left) if left else [[]]):
                    out.append([i, *more])
    return out


def _overlap_kind(width: np.ndarray) -> str:
    """What a twice-walked stretch is, by its width profile (rope widths, along it).

    ``"crossing"``: two strands crossing at a shallow angle make an overlap that narrows to about one
    width at the crossing and widens steadily from there to both ends. ``"side"``: strands lying side
    by side keep about two widths, and each keeps its side. ``"stacked"``: one lies on the other, about
    one width throughout, and the mask does not show which strand leaves by which end.
    """
    k = len(width)
    if k < 8:
        return "crossing"
    q = [float(np.median(width[int(k * a):max(int(k * b), int(k * a) + 1)])) for a, b in
         ((0.15, 0.3), (0.4, 0.6), (0.7, 0.85))]
    if q[1] < 1.3 and min(q[0], q[2]) > q[1] + 0.25:
        return "crossing"
    return "side" if q[1] >= 1.5 else "stacked"


def _point_out(br: Branch, end: int, arc_px: float) -> np.ndarray:
    """The branch's pixel ``arc_px`` along it from its end ``end`` (0: start, 1: finish), or its far end."""
    pts = br.pixels if end == 0 else br.pixels[::-1]
    d = np.hypot(*np.diff(pts, axis=0).T).cumsum()
    return pts[min(int(np.searchsorted(d, arc_px)) + 1, len(pts) - 1)]


def _overlap_sides(g: SkeletonGraph, seq: list[tuple[int, int]], doubled: dict[int, tuple[int, bool]],
                   reach: int, skip: float, away: float) -> dict[int, tuple[float, float]] | None:
    """Which side of each twice-walked stretch each of its walks keeps, or None when the walk is implausible.

    ``doubled`` maps both copies of a twice-walked branch to (the original, whether its stretch is a
    crossing). For each walk through a copy, the side (+1 / -1, left / right of the branch run from its
    start to its finish) the strand arrives on and leaves on is read from the branches before and after
    it (``away`` px along those branches). Strands lying side by side keep their side; strands crossing in the overlap swap it. The two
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
        # the neighbouring branch at this branch's start (a) and at its finish (b): which side of this
        # branch's line it lies on a little way out (a strand touching this one runs parallel to it there)
        at_a, at_b = (before, after) if end == 0 else (after, before)
        p_a = _point_out(g.branches[at_a[0]], 1 - at_a[1] if at_a is before else at_a[1], away)
        p_b = _point_out(g.branches[at_b[0]], 1 - at_b[1] if at_b is before else at_b[1], away)
        t_a = _port_direction(br, 0, reach, g.node_rc[br.a], skip)
        t_b = -_port_direction(br, 1, reach, g.node_rc[br.b], skip)
        s_a = np.sign(_cross(t_a, p_a - g.node_rc[br.a]))
        s_b = np.sign(_cross(t_b, p_b - g.node_rc[br.b]))
        if s_a == 0 or s_b == 0 or (s_a == s_b) == crossing:
            return None
        if orig in seen and seen[orig] == s_a:
            return None
        seen[orig] = s_a
        sides[k] = (s_a, s_b)
    return sides


def _assemble(g: SkeletonGraph, seq: list[tuple[int, int]], sides: dict[int, tuple[float, float]],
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
            wide = np.convolve(section_px(pts), np.ones(5) / 5, mode="same")
            apart = np.clip(0.5 * (wide - width_px), 0.0, 0.5 * width_px)
            side = np.where(np.arange(len(pts)) < int(np.argmin(wide[2:-2])) + 2, s_a, s_b)
            pts = pts + (apart * side)[:, None] * normal
        pts = pts if end == 0 else pts[::-1]
        path.append(pts if not path else pts[1:])
    return path


def _through_crossings(g: SkeletonGraph, seq: list[tuple[int, int]], pieces: list[np.ndarray], width_px: float,
                       reach: int) -> np.ndarray:
    """The walk's path (K, 2) with each pass through a crossing drawn as the strand runs, not as the skeleton.

    Inside a wide crossing the skeleton runs to its junctions and along the short branch between
    them, so a strand would bend in and out of it and the nodes past it would slip along the rope.
    Within the crossing's reach (three quarters of a width past its own) the path is replaced by a
    cubic Hermite curve from where the strand enters to where it leaves, along its directions there.
    """
    deg = _degrees(g)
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
        if i1 - i0 < 2 or i0 <= last:
            continue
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


def trace_path(g: SkeletonGraph, *, width_px: float, start_rc: np.ndarray | None = None,
               section_px=None, prior_rc: np.ndarray | None = None,
               length_band: tuple[float, float] | None = None,
               regraph=None) -> tuple[np.ndarray, str]:
    """The rope's centreline through the graph as ordered (row, col) pixels, and a reason when it fails.

    Junctions closer than ``_MERGE_WIDTHS`` rope widths merge into one crossing. At every
    crossing the four branch ends are paired; of all pairings whose walk uses
    every branch once and runs end to end, the one that bends least is taken.

    Where that finds no path, junctions of three branches, in pairs joined by a branch, are read as
    two stretches of the rope touching side by side or crossing at a shallow angle: the joining
    branch is walked twice, once along each strand, each half a width to its side (a loop at such a
    junction, otherwise read as a P-shaped end, is then the rope's loop past a shallow crossing).
    ``section_px``, a callable giving the mask's local width (px, this graph's scale) at (K, 2)
    skeleton pixels, tells them apart: side by side the overlap is two widths wide throughout, a
    crossing narrows to about one in its middle. Where one stretch lies on the other (one width
    throughout) the mask does not show which strand leaves by which end: ``prior_rc``, the last passing
    label's nodes (N, 2) from the tip, this graph's (row, col), picks the reading that lies nearer
    them; without it, or where it does not clearly prefer one, the frame is flagged ambiguous.
    ``length_band``, the rope's (lowest, highest) length in this graph's px, rules out twice-walked
    readings that make the rope too long or too short. Without ``section_px`` such junctions are not
    resolved. ``regraph(keep_loops)`` gives the graph afresh (``g`` is changed by the plain reading),
    pruned with its loops kept or not (``prune_spurs(..., keep_loops=...)``: kept, a loop past a shallow
    crossing can be read); it is called only when the plain reading meets a junction of three.
    """
    path, reason = _trace(g, width_px, start_rc, None, keep_loops=False, prior_rc=prior_rc)
    if not reason or section_px is None or regraph is None or not reason.startswith("unresolvable crossing (a junction"):
        return path, reason
    for keep_loops in (False, True):
        again, why = _trace(regraph(keep_loops), width_px, start_rc, section_px, keep_loops=keep_loops,
                            prior_rc=prior_rc, length_band=length_band)
        if not why:
            return again, ""
        if why.startswith("ambiguous overlap"):
            reason = why  # the frame shows an overlap that it cannot resolve: say so
    return path, reason


def _trace(g: SkeletonGraph, width_px: float, start_rc, section_px, *, keep_loops: bool,
           prior_rc: np.ndarray | None = None, length_band=None) -> tuple[np.ndarray, str]:
    """:func:`trace_path` on one reading of the graph: twice-walked stretches only with ``section_px``."""
    _merge_close_junctions(g, max_gap_px=_MERGE_WIDTHS * width_px)
    _merge_degree_two(g, keep_loops=keep_loops)
    deg = _degrees(g)
    ends = [n for n in range(len(g.node_rc)) if deg[n] == 1]
    odd = [n for n in range(len(g.node_rc)) if deg[n] >= 3 and deg[n] != 4]
    candidates: list[list[int]] = [[]]
    if odd:
        candidates = _overlap_candidates(g, odd) if section_px is not None and all(deg[n] == 3 for n in odd) else []
        if not candidates:
            return np.empty((0, 2)), f"unresolvable crossing (a junction of {deg[odd[0]]} branches)"
    elif section_px is not None:
        return np.empty((0, 2)), "no junction to read as an overlap"
    if len(ends) != 2:
        if not ends:
            return np.empty((0, 2)), "no free rope end (the skeleton is a closed loop)"
        return np.empty((0, 2)), f"{len(ends)} rope ends in the skeleton, expected 2"
    if start_rc is not None:
        ends.sort(key=lambda n: float(np.hypot(*(g.node_rc[n] - start_rc))))
    else:
        ends.sort(key=lambda n: tuple(g.node_rc[n]))
    reach = max(3, int(round(width_px)))
    skip = 0.75 * width_px  # the crossing blob: a strand's direction is read where it leaves it
    readings = _readings(g, ends, candidates, width_px, section_px, length_band, reach, skip)
    if not readings:
        if 3 ** sum(d == 4 for d in deg.values()) > _MAX_COMBINATIONS:
            return np.empty((0, 2)), f"unresolvable crossing ({sum(d == 4 for d in deg.values())} crossings in one rope)"
        return np.empty((0, 2)), "unresolvable crossing (no pairing runs the rope end to end)"
    readings.sort(key=lambda r: r[1])
    if len(readings) > 1 and any(r[4] for r in readings):
        # two stretches lie one on the other, and the mask does not show which way each runs on
        if prior_rc is None:
            return np.empty((0, 2)), "ambiguous overlap (two stretches of the rope lie on each other)"
        off = [min(_mean_node_distance(r[0], prior_rc), _mean_node_distance(r[0][::-1], prior_rc)) for r in readings]
        order = np.argsort(off)
        if off[order[0]] > 0.5 * off[order[1]]:
            return np.empty((0, 2)), "ambiguous overlap (two stretches of the rope lie on each other; the last " \
                                     "passing label fits both readings)"
        readings = [readings[order[0]]]
    best, _, best_turn, best_spread, _, _ = readings[0]
    if best_turn > (_MAX_TURN_WIDE if best_spread > _WIDE_CROSSING else _MAX_TURN):
        # the best pairing still turns a strand sharply inside the crossing: a shallow crossing or a
        # tight loop whose skeleton does not say which way the rope runs through it
        angle = np.degrees(np.arccos(np.clip(best_turn - 1.0, -1.0, 1.0)))
        reason = f"ambiguous crossing (a strand turns {180 - angle:.0f} degrees through it)"
        if prior_rc is None:
            return np.empty((0, 2)), reason
        # the last passing label, a few frames back, says which way the rope runs through
        every = _readings(g, ends, candidates, width_px, section_px, length_band, reach, skip, every=True)
        drawn = [r[5]() for r in every]  # compared as drawn: through a wide crossing the skeleton's detour
        picked = _nearest_reading(drawn, prior_rc, width_px)  # slips the nodes past it along the rope
        if picked is None:
            return np.empty((0, 2)), reason + "; the last passing label fits no one pairing"
        return drawn[picked], ""
    return best, ""


def _nearest_reading(paths: list[np.ndarray], prior_rc: np.ndarray, width_px: float) -> int | None:
    """The index of the path whose farthest node from ``prior_rc`` (both ways round) is clearly the nearest, and within
    ``_PRIOR_REACH`` rope widths; or None. (The farthest node, not the mean: two pairings differ in one
    stretch only.)"""
    off = np.array([min(_node_distances(p, prior_rc).max(), _node_distances(p[::-1], prior_rc).max()) for p in paths])
    order = np.argsort(off)
    if off[order[0]] > _PRIOR_REACH * width_px or (len(off) > 1 and off[order[0]] > 0.5 * off[order[1]]):
        return None
    return int(order[0])


def _readings(g: SkeletonGraph, ends: list[int], candidates: list[list[int]], width_px: float, section_px,
              length_band, reach: int, skip: float, every: bool = False) -> list[tuple]:
    """The walks from end to end through the graph, each branch of a candidate set walked twice.

    Each is (path (K, 2) row, col; bending; the sharpest turn in a crossing; the widest crossing's reach
    in rope widths; whether it guesses which way strands lying on each other run; a callable giving the
    path drawn straight through its crossings, :func:`_through_crossings`): the
    least-bending walk of each reading of the overlaps, or with ``every`` the walk of every pairing.
    """
    readings = []  # (path, bending, sharpest turn, crossing spread, whether a stacked stretch was guessed)
    for twice in candidates:
        kinds = {i: _overlap_kind(section_px(g.branches[i].pixels) / width_px) for i in twice}
        stacked = [i for i in twice if kinds[i] == "stacked"]
        for swaps in itertools.product((False, True), repeat=len(stacked)):
            swap = {i: kinds[i] == "crossing" for i in twice} | dict(zip(stacked, swaps))
            walked = SkeletonGraph(g.node_rc, list(g.branches), g.node_radius)
            doubled = {}
            for i in twice:
                walked.branches.append(Branch(g.branches[i].pixels, g.branches[i].a, g.branches[i].b))
                doubled[i] = doubled[len(walked.branches) - 1] = (i, swap[i])
            found = _best_walk(walked, ends, doubled, reach, skip, np.inf, every)
            for seq, sides, cost, turn in (found if every else [found] if found is not None else []):
                wdeg = _degrees(walked)
                spread = max([g.node_radius.get(n, 0.0) for n in wdeg if wdeg[n] == 4], default=0.0) / max(width_px, 1e-9)
                pieces = _assemble(walked, seq, sides, width_px, section_px)
                path = np.vstack(pieces)
                if twice and length_band is not None and not (0.9 * length_band[0] <= _path_length(path)
                                                              <= 1.05 * length_band[1]):
                    continue  # walking this branch twice makes the rope too long or too short
                readings.append((path, cost, turn, spread, bool(stacked),
                                 lambda w=walked, q=seq, p=pieces: _through_crossings(w, q, p, width_px, reach)))
    return readings


def _path_length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def _node_distances(path: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Distances of ``len(nodes)`` points spaced evenly along ``path`` from ``nodes`` (both (row, col))."""
    from gripflow.labelers.rope.kernels import resample

    return np.linalg.norm(resample(np.ascontiguousarray(path, dtype=np.float64), len(nodes)) - nodes, axis=1)


def _mean_node_distance(path: np.ndarray, nodes: np.ndarray) -> float:
    return float(_node_distances(path, nodes).mean())


def _best_walk(g: SkeletonGraph, ends: list[int], doubled: dict, reach: int, skip: float, bound: float,
               every: bool = False):
    """The least-bending pairing of every crossing's ports whose walk runs end to end over every branch once.

    Returns (walk, sides of its twice-walked stretches, bending, the sharpest turn), or None when no
    pairing below ``bound`` does; with ``every``, the list of every pairing's that does.
    """
    deg = _degrees(g)
    crossings = [n for n in range(len(g.node_rc)) if deg[n] == 4]
    if 3 ** len(crossings) > _MAX_COMBINATIONS:
        return None
    ports = {}
    for n in crossings:
        ports[n] = [(i, 0) for i, br in enumerate(g.branches) if br.a == n] + \
                   [(i, 1) for i, br in enumerate(g.branches) if br.b == n]
    # each port's direction, read where the strand leaves the crossing, once for all pairings
    dirs = {n: [_port_direction(g.branches[b], e, reach, g.node_rc[n], skip + g.node_radius.get(n, 0.0))
                for b, e in ports[n]] for n in crossings}
    best, found = None, []
    for choice in itertools.product(range(3), repeat=len(crossings)):
        partner, cost, turn = {}, 0.0, 0.0
        for n, k in zip(crossings, choice):
            ps, table = ports[n], {}
            for i, j in _PAIRINGS[k]:
                bend = 1.0 + float(np.dot(dirs[n][i], dirs[n][j]))  # 0 when the rope runs straight through
                cost += bend
                turn = max(turn, bend)
                table[ps[i]], table[ps[j]] = ps[j], ps[i]
            partner[n] = table
        if cost >= bound and not every:
            continue
        seq, last = _walk(g, ends[0], partner)
        if last != ends[1] or len(seq) != len(g.branches):
            continue
        sides = _overlap_sides(g, seq, doubled, reach, skip, 2.0 * reach) if doubled else {}
        if sides is None:
            continue
        best, bound = (seq, sides, cost, turn), cost
        found.append(best)
    return found if every else best
