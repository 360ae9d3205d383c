"""Synthetic rope masks with known centrelines, shared by the labelling tests."""

import cv2
import numpy as np


def wave(n: int, x0: float, length: float, y0: float, amplitude: float, cycles: float) -> np.ndarray:
    """(n, 2) pixel points of a sine-shaped centreline from x0 over ``length`` px around row y0."""
    t = np.linspace(0, 1, n)
    return np.column_stack([x0 + length * t, y0 + amplitude * np.sin(cycles * t)])


def capsule_mask(centre: np.ndarray, radius: float, shape=(480, 640), *, ends_on_centreline: bool = False) -> np.ndarray:
    """bool mask of the pixels whose centre lies within ``radius`` of the polyline (a chain of capsules).

    With ``ends_on_centreline`` the end points are first pulled in by the radius, so that
    the mask ends exactly at the centreline's ends (as a rope's capsules do).
    """
    pts = np.asarray(centre, dtype=float).copy()
    if ends_on_centreline:
        for i, j in ((0, 1), (-1, -2)):
            d = pts[j] - pts[i]
            pts[i] += d / np.linalg.norm(d) * radius
    v, u = np.mgrid[: shape[0], : shape[1]].astype(float)
    best = np.full(shape, np.inf)
    for a, b in zip(pts[:-1], pts[1:]):
        d = b - a
        t = np.clip(((u - a[0]) * d[0] + (v - a[1]) * d[1]) / (d @ d), 0, 1)
        best = np.minimum(best, np.hypot(u - a[0] - t * d[0], v - a[1] - t * d[1]))
    return best <= radius


def drawn_mask(centre: np.ndarray, width: int, shape=(480, 640)) -> np.ndarray:
    """An anti-aliased rope mask whose capsule ends lie exactly on the centreline's ends."""
    img = np.zeros(shape, np.uint8)
    pts = centre.astype(float).copy()
    for i, j in ((0, 1), (-1, -2)):
        d = pts[j] - pts[i]
        pts[i] += d / np.linalg.norm(d) * width / 2
    cv2.polylines(img, [np.round(pts * 16).astype(np.int32)], False, 255, width, cv2.LINE_AA, 4)
    return img >= 128


def square_loop_graph():
    """A skeleton graph: a stem into a junction, a square loop back to it, and a strand out at 45 degrees.

    Which way round the loop the rope runs the skeleton does not say (the best pairing turns a strand
    ~135 degrees). Returns the graph and the two ways round, as (row, col) pixel paths from the stem.
    """
    from gripflow.labelers.rope.skeleton import Branch, SkeletonGraph

    def line(a, b):
        n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1])))
        return np.round(np.linspace(a, b, n + 1)).astype(float)

    g = SkeletonGraph(node_rc=[np.array([50.0, 50.0]), np.array([50.0, 10.0]), np.array([90.0, 90.0])])
    loop = np.vstack([line((50, 50), (50, 80)), line((50, 80), (80, 80))[1:], line((80, 80), (80, 50))[1:],
                      line((80, 50), (50, 50))[1:]])
    stem, out = line((50, 10), (50, 50)), line((50, 50), (90, 90))
    g.branches = [Branch(stem, 1, 0), Branch(loop, 0, 0), Branch(out, 0, 2)]
    return g, [np.vstack([stem, lp[1:], out[1:]]) for lp in (loop, loop[::-1])]
