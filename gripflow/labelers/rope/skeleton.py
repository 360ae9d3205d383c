"""A rope's skeleton as a graph, pruned, its close junctions merged (pure functions).

Follows the ideas of mBEST: endpoints and junctions from 3×3 neighbour counts,
spurs pruned by a length scaled with the rope's width, junctions that lie
close together merged into one crossing. :mod:`gripflow.labelers.rope.trace` walks
the graph through its crossings.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from gripflow.labelers.rope.graph_kernel import skeleton_graph

__all__ = ["Branch", "SkeletonGraph", "build_graph", "degrees", "merge_close_junctions", "merge_degree_two",
           "port_direction", "ports_at", "prune_spurs"]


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
    loops_read_as_ends: int = 0  # loops joined to the one branch at their junction (merge_degree_two; trace_path
    # zeroes it when the reading it returns is not this graph's)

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


def degrees(g: SkeletonGraph) -> dict[int, int]:
    """Node → its degree (a loop counts twice)."""
    deg: dict[int, int] = defaultdict(int)
    for br in g.branches:
        deg[br.a] += 1
        deg[br.b] += 1
    return deg


def merge_degree_two(g: SkeletonGraph, *, keep_loops: bool = False) -> None:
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
        if any(g.branches[i].a == g.branches[i].b for i in (i1, i2)):
            g.loops_read_as_ends += 1  # which way round the loop runs is then the pixels' order, not the rope's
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
        deg = degrees(g)
        spurs = [i for i, br in enumerate(g.branches) if br.length < min_length_px and
                 ((deg[br.a] == 1 and br.b >= 0 and deg[br.b] >= 3) or
                  (br.b >= 0 and deg[br.b] == 1 and deg[br.a] >= 3))]
        if not spurs:
            break
        shortest = min(spurs, key=lambda i: g.branches[i].length)
        g.branches.pop(shortest)
        merge_degree_two(g, keep_loops=keep_loops)
    return g


def merge_close_junctions(g: SkeletonGraph, max_gap_px: float) -> None:
    """A crossing often skeletonises to two Y-junctions joined by a short branch: make it one node."""
    while True:
        deg = degrees(g)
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


def ports_at(g: SkeletonGraph, node: int) -> list[tuple[int, int]]:
    """The branch ends at ``node`` as (branch, end: 0 its start, 1 its finish): starts first, in branch order
    (a loop gives two)."""
    return [(i, 0) for i, br in enumerate(g.branches) if br.a == node] + \
           [(i, 1) for i, br in enumerate(g.branches) if br.b == node]


def port_direction(br: Branch, end: int, reach: int, centre: np.ndarray | None = None, skip: float = 0.0) -> np.ndarray:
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
