"""A rope whose end touches another stretch of it: the end read at the junction it makes (pure functions).

Where a rope's end butts against another stretch of the rope, the mask joins them and the skeleton
runs the end's branch into a junction of three on that stretch: a T. The plain reading then finds
one free end too few (two too few when both ends touch). Here each such junction is read as a T:
one of its three ports is the rope's end, the other two the stretch it touches, which runs straight
through. Coordinates are (row, col) pixels of the skeleton graph.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

from gripflow.labelers.rope.overlaps import mean_node_distance, nearest_reading
from gripflow.labelers.rope.kernels import arc_lengths, resample
from gripflow.labelers.rope.skeleton import Branch, SkeletonGraph, degrees, port_direction, ports_at

__all__ = ["TouchingReading", "carry_touching_ends", "cut_ports", "distinct", "pick", "touching_readings", "trim_touching_ends"]

NODES = 16  # points compared when telling two readings apart


class TouchingReading(NamedTuple):
    """One reading of a graph with ``cut`` ports made rope ends."""

    graph: SkeletonGraph  # the graph with those ports cut off their junctions
    ends: list[int]  # its two rope ends, the new ones included
    tee: float  # the sum over the cut junctions of 1 + cos between the two ports left: 0 straight through
    tee_max: float  # the largest of those: the sharpest turn of a touched stretch
    touching: frozenset[int]  # the new end nodes: the rope's ends that touch it


def cut_ports(g: SkeletonGraph, cuts: list[tuple[int, int, int]]) -> tuple[SkeletonGraph, list[int]]:
    """A copy of ``g`` with each (node, branch, end) port detached from its node onto a new end node.

    The new node lies where the junction was: the branch now ends there, as a rope end touching the
    stretch that runs on through the junction. Returns the copy and the new nodes.
    """
    out = SkeletonGraph(list(g.node_rc), [Branch(br.pixels, br.a, br.b) for br in g.branches], dict(g.node_radius))
    new = []
    for node, b, end in cuts:
        m = len(out.node_rc)
        out.node_rc.append(np.array(g.node_rc[node], float))
        new.append(m)
        if end == 0:
            out.branches[b].a = m
        else:
            out.branches[b].b = m
    return out, new


def touching_readings(g: SkeletonGraph, reach: int, skip: float) -> list[TouchingReading]:
    """Every way of reading ``g``'s junctions of three as rope ends touching the rope.

    Only when that can give the rope its two ends: as many junctions of three as ends are missing
    (one or two), and no other junction that is neither a crossing (4) nor a T (3). Each junction's
    three ports are tried in turn as the end; ``tee`` scores how straight the other two run on.
    """
    deg = degrees(g)
    nodes = range(len(g.node_rc))
    ends = [n for n in nodes if deg.get(n, 0) == 1]
    odd = [n for n in nodes if deg.get(n, 0) >= 3 and deg[n] != 4]
    need = 2 - len(ends)
    if need not in (1, 2) or len(odd) != need or any(deg[n] != 3 for n in odd):
        return []
    ports = {n: ports_at(g, n) for n in odd}
    dirs = {n: [port_direction(g.branches[b], e, reach, g.node_rc[n], skip + g.node_radius.get(n, 0.0))
                for b, e in ports[n]] for n in odd}
    out = []
    for choice in itertools.product(range(3), repeat=need):
        cuts, tees = [], []
        for n, k in zip(odd, choice):
            b, e = ports[n][k]
            cuts.append((n, b, e))
            i, j = (x for x in range(3) if x != k)
            tees.append(1.0 + float(np.dot(dirs[n][i], dirs[n][j])))
        cut, new = cut_ports(g, cuts)
        out.append(TouchingReading(cut, ends + new, sum(tees), max(tees), frozenset(new)))
    return out


def distinct(a: np.ndarray, b: np.ndarray, width_px: float) -> bool:
    """Whether two paths (row, col) are different readings, not one reading drawn twice."""
    nodes = resample(np.ascontiguousarray(b, dtype=np.float64), NODES)
    return min(mean_node_distance(a, nodes), mean_node_distance(a[::-1], nodes)) > 0.5 * width_px


def pick(paths: list[np.ndarray], costs: list[float], margin: float, width_px: float,
         prior_rc: np.ndarray | None) -> tuple[int | None, str]:
    """The reading to take: the cheapest, unless another distinct one costs within ``margin`` of it;
    then the one nearer the last passing label ``prior_rc``, or None with the reason."""
    order = np.argsort(costs)
    best = int(order[0])
    rivals = [int(k) for k in order[1:] if costs[k] < costs[best] + margin and distinct(paths[best], paths[k], width_px)]
    if not rivals:
        return best, ""
    why = "ambiguous end (a rope end touches the rope where either stretch could end)"
    if prior_rc is None:
        return None, why
    among = [best, *rivals]
    k = nearest_reading([paths[i] for i in among], prior_rc, width_px, farthest=False)
    if k is None:
        return None, why + "; the last passing label fits no one reading"
    return among[k], ""


def trim_touching_ends(path: np.ndarray, flags: tuple[bool, bool], width_px: float) -> tuple[np.ndarray, tuple[bool, bool]]:
    """Cut the path back from each end that lies at a touching junction (``flags``: its first, its
    last) to the edge of the stretch it touches.

    The walk runs the end's branch into the junction on the touched stretch's axis. The end's round
    cap touches that stretch's edge: the end is where the path, coming in, first lies half a width
    from the rest of the rope (the touched stretch passes through the junction). Returns the path
    and which of its ends touch.
    """
    arc = arc_lengths(np.ascontiguousarray(path, dtype=np.float64))
    lo, hi = 0, len(path)
    for end, flag in enumerate(flags):
        if not flag:
            continue
        s = arc if end == 0 else arc[-1] - arc  # arc length from this end
        near = np.flatnonzero(s < 3.0 * width_px)
        rest = path[s > 4.0 * width_px]
        if len(rest) == 0 or len(near) < 3:
            continue  # too short to say where the touched stretch's edge is: the end stays at the junction
        d = np.min(np.hypot(*(path[near][:, None, :] - rest[None, :, :]).transpose(2, 0, 1)), axis=1)
        order = np.argsort(s[near])  # from the end inwards
        out = np.flatnonzero(d[order] >= 0.5 * width_px)
        cut = near[order[out[0]]] if len(out) else near[order[0]]
        if end == 0:
            lo = int(cut)
        else:
            hi = int(cut) + 1
    if hi - lo < 3:
        return path, (flags[0], flags[1])
    return path[lo:hi], (flags[0], flags[1])


def carry_touching_ends(path_uv: np.ndarray, touching: tuple[bool, bool], extra_px: float,
                        width_px: float) -> np.ndarray:
    """Carry the touching ends of a dense centreline (K, 2) on by ``extra_px`` in all, shared between them.

    A rope end that touches another stretch often lies over it for a while, and the mask cannot show
    where it stops; the rope's known length can. Each touching end goes straight on along its last
    width's direction (or back along the path, for a negative ``extra_px``) at 1 px spacing.
    """
    n = sum(touching)
    if n == 0 or extra_px == 0 or not np.isfinite(extra_px):
        return path_uv
    share = extra_px / n
    out = np.ascontiguousarray(path_uv, dtype=np.float64)
    for end, flag in enumerate(touching):
        if not flag:
            continue
        p = out if end == 1 else out[::-1]
        arc = arc_lengths(np.ascontiguousarray(p))
        if share < 0:
            keep = arc <= arc[-1] + share
            if keep.sum() >= 3:
                p = p[keep]
        else:
            j = min(max(int(np.searchsorted(arc, arc[-1] - max(3.0, width_px))), 0), len(p) - 2)
            d = p[-1] - p[j]
            d = d / max(float(np.hypot(*d)), 1e-9)
            steps = np.arange(1, int(np.floor(share)) + 1, dtype=float)  # 1 px apart, then to the length asked
            if share > (steps[-1] if len(steps) else 0.0):
                steps = np.r_[steps, share]
            p = np.vstack([p, p[-1] + steps[:, None] * d])
        out = np.ascontiguousarray(p if end == 1 else p[::-1])
    return out
