"""Defects of a real camera's rope mask, drawn over a clean one (pure functions, for stress tests).

A real segmentation is not our renderer's clean mask: glare and the plate's
reflections punch pin holes in the rope, dust and reflections leave specks off it,
its edges wander by a pixel or two, and glare or a finger cuts it short. Each
defect here draws one of these over a clean mask at a ``strength`` of 1 (mild), 2
(typical) or 3 (severe), from a seeded generator, so a labeller can be measured
against each (``benchmarks/label.py``) and tested on each.

Sizes scale with the rope's width ``width_px``: the same strength means the same
thing on a thin and on a thick rope.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["DEFECT_KINDS", "draw_defect"]

DEFECT_KINDS = ("holes", "specks", "ragged", "cuts")


def draw_defect(mask: np.ndarray, kind: str, strength: int, rng: np.random.Generator, *, width_px: float,
                centreline_px: np.ndarray | None = None) -> np.ndarray:
    """A copy of ``mask`` with one kind of defect drawn over it.

    Parameters
    ----------
    mask : (H, W) bool ndarray
        The clean rope mask.
    kind : {"holes", "specks", "ragged", "cuts"}
        - ``holes``: pin holes inside the rope, of radius (0.1 + 0.08 strength) widths, ``strength``
          of them per 10 widths of rope, each wholly inside it and apart from the others;
        - ``specks``: 10 strength blobs off the rope (ellipses up to (0.15 + 0.15 strength) widths
          across, within 3 widths of it, not touching it);
        - ``ragged``: the edge moved in and out by smooth noise of (0.5, 1, 2) px standard deviation;
        - ``cuts``: ``strength`` gaps across the rope, (0.3 + 0.2 strength) widths long, where
          the centreline runs clear of other strands and straight (turning less than 15 degrees
          over two widths each way: both sides of the gap line up) (needs ``centreline_px``).
    strength : {1, 2, 3}
    rng : numpy.random.Generator
    width_px : float
        The rope's width.
    centreline_px : (K, 2) float ndarray, optional
        The rope's centreline (u, v), for the cuts.

    Returns
    -------
    (H, W) bool ndarray
    """
    mask = np.asarray(mask, dtype=bool)
    if kind not in DEFECT_KINDS:
        raise ValueError(f"unknown defect kind {kind!r}; expected one of {', '.join(DEFECT_KINDS)}")
    if strength not in (1, 2, 3):
        raise ValueError(f"strength must be 1, 2 or 3, got {strength!r}")
    out = mask.copy()
    if not mask.any():
        return out
    w = float(width_px)
    # work in the rope's box with a margin of 4 widths: every defect lies there
    margin = int(np.ceil(4 * w)) + 2
    x, y, bw, bh = cv2.boundingRect(mask.astype(np.uint8))
    y0, x0 = max(y - margin, 0), max(x - margin, 0)
    y1, x1 = min(y + bh + margin, mask.shape[0]), min(x + bw + margin, mask.shape[1])
    box = np.ascontiguousarray(mask[y0:y1, x0:x1])
    line = None if centreline_px is None else np.asarray(centreline_px, dtype=float) - [x0, y0]
    out[y0:y1, x0:x1] = _draw(box, kind, strength, rng, w, line)
    return out


def _draw(mask: np.ndarray, kind: str, strength: int, rng: np.random.Generator, w: float,
          centreline_px: np.ndarray | None) -> np.ndarray:
    out = mask.copy()
    if kind == "holes":
        dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
        radius = max(1, int(round((0.1 + 0.08 * strength) * w)))
        inside = np.argwhere(dist > radius + 1.5)  # the whole disc inside the rope, a pixel clear of its edge
        length_px = mask.sum() / w
        n = int(round(strength * length_px / (10 * w)))
        placed = []
        for r, c in inside[rng.permutation(len(inside))[:50 * max(n, 1)]] if len(inside) else []:
            if len(placed) == n:
                break
            if any((r - a) ** 2 + (c - b) ** 2 < (2 * radius + 2) ** 2 for a, b in placed):
                continue  # pin holes apart, each its own
            placed.append((r, c))
            cv2.circle(out.view(np.uint8), (int(c), int(r)), radius, 0, -1)
    elif kind == "specks":
        away = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 3)
        top = (0.15 + 0.15 * strength) * w / 2
        # a blob's centre within 3 widths of the rope, far enough from it not to touch it
        spots = np.argwhere((away <= 3 * w) & (away > top + 2.5))
        blobs = np.zeros(mask.shape, np.uint8)
        for r, c in spots[rng.choice(len(spots), size=min(10 * strength, len(spots)), replace=False)]:
            axes = (max(1, int(round(rng.uniform(0.5, top)))), max(1, int(round(rng.uniform(0.5, top)))))
            cv2.ellipse(blobs, (int(c), int(r)), axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        out |= blobs > 0
    elif kind == "ragged":
        sigma_px = (0.5, 1.0, 2.0)[strength - 1]
        inside = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        outside = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        signed = np.where(mask, inside - 0.5, 0.5 - outside)  # the edge at 0
        noise = cv2.GaussianBlur(rng.standard_normal(mask.shape).astype(np.float32), (0, 0), 1.5)
        noise *= sigma_px / max(float(noise.std()), 1e-9)
        out = signed + noise > 0
    else:  # cuts
        if centreline_px is None:
            raise ValueError("the cuts need the rope's centreline (centreline_px)")
        path = np.asarray(centreline_px, dtype=float)
        seg = np.diff(path, axis=0)
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        gap = (0.3 + 0.2 * strength) * w
        placed = []
        for _ in range(50 * strength):
            if len(placed) == strength:
                break
            s = rng.uniform(0.15, 0.85) * arc[-1]
            i = int(np.clip(np.searchsorted(arc, s) - 1, 0, len(seg) - 1))
            p = path[i] + seg[i] * (s - arc[i]) / max(arc[i + 1] - arc[i], 1e-9)
            # clear of other strands: no centreline point farther along the rope lies within 2 widths
            far = np.abs(arc - s) > 3 * w
            if far.any() and np.hypot(*(path[far] - p).T).min() < 2 * w:
                continue
            if any(abs(s - q) < 4 * w for q in placed):
                continue
            # where the rope runs straight for two widths each way (both sides of the gap line up)
            before = np.interp(s - 2 * w, arc, path[:, 0]), np.interp(s - 2 * w, arc, path[:, 1])
            after = np.interp(s + 2 * w, arc, path[:, 0]), np.interp(s + 2 * w, arc, path[:, 1])
            t1, t2 = p - np.array(before), np.array(after) - p
            if float(t1 @ t2) < np.cos(np.radians(15)) * np.hypot(*t1) * np.hypot(*t2):
                continue
            placed.append(s)
            t = seg[i] / max(np.hypot(*seg[i]), 1e-9)
            n = np.array([-t[1], t[0]])
            half_l, half_w = gap / 2, 1.5 * w
            corners = np.array([p + a * t * half_l + b * n * half_w for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            cv2.fillPoly(out.view(np.uint8), [np.round(corners * 16).astype(np.int32)], 0, cv2.LINE_8, 4)
    return out
