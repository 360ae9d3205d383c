"""Grasps planned on a depth image alone: antipodal candidates from the image's edges, and Dex-Net 2.0's
cross-entropy method over a GQ-CNN.

**Candidates** (:func:`antipodal_candidates`, Dex-Net's depth-image antipodal sampler): edge pixels
are where the depth steps by more than ``edge_step_m`` between neighbours; each edge's inward
normal (into the nearer surface, where a jaw pushes) is minus the depth gradient's direction. A
pair of edge pixels is a candidate when the line between them lies inside both normals' friction
cones and fits the open jaws; the grasp is the pair's midpoint, its angle in the image, and a
depth ``grip_depth_m`` below the nearer contact's (never below the plate).

**Cross-entropy method** (:func:`plan_grasp`, Dex-Net 2.0's 250 samples, 50 elite, 3 refits): the
candidates are scored by the GQ-CNN on their crops; the elite are refitted as a Gaussian mixture
(one component per elite, the elite's spread shrinking each round) and the next round is drawn by
that density from the image's antipodal candidates; the best grasp scored in any round is the plan.

A :class:`PlannedGrasp` is in image terms (centre px, angle, depth, jaw width px);
:meth:`PlannedGrasp.in_world` gives the 3-D grasp a robot executes (centre, horizontal axis, width).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripflow.datasets.grasp.dexnet import grasp_crop

__all__ = ["PlannedGrasp", "antipodal_candidates", "plan_grasp", "score_grasps"]


@dataclass(frozen=True)
class PlannedGrasp:
    """A grasp on the depth image: centre (u, v) px, axis angle (rad, from +u towards +v), the jaws' depth
    (m along the optical axis), the jaw width (px) and its quality (the GQ-CNN's probability, or NaN)."""

    u_px: float
    v_px: float
    angle_rad: float
    depth_m: float
    width_px: float
    quality: float = float("nan")

    def in_world(self, camera) -> tuple[np.ndarray, np.ndarray, float]:
        """(centre (3,) m, horizontal unit axis (3,), jaw width m) of this grasp seen by ``camera``."""
        uv = np.array([self.u_px, self.v_px])
        step = np.array([np.cos(self.angle_rad), np.sin(self.angle_rad)]) * 10.0
        centre = camera.unproject(uv, self.depth_m)
        tip = camera.unproject(uv + step, self.depth_m)
        axis = np.array([tip[0] - centre[0], tip[1] - centre[1], 0.0])
        axis /= np.linalg.norm(axis)
        return centre, axis, float(self.width_px * self.depth_m / camera.fx_px)


def antipodal_candidates(depth_m: np.ndarray, camera, rng: np.random.Generator, n: int, *, max_width_m: float = 0.05,
                         mu: float = 0.5, edge_step_m: float = 0.004, grip_depth_m: float = 0.01,
                         min_width_px: float = 2.0, tries: int = 4) -> list[PlannedGrasp]:
    """Up to ``n`` antipodal grasps sampled on the depth image (see the module's docstring).

    ``max_width_m`` bounds the jaw width in pixels at the image's median depth (the plate's, where the plate
    covers most of the image), so that every candidate's width in metres at its own, nearer depth (the width
    :meth:`PlannedGrasp.in_world` gives) is within it.
    """
    import cv2

    d = np.asarray(depth_m, np.float32)
    gx = cv2.Sobel(d, cv2.CV_32F, 1, 0, ksize=3) / 8.0  # m per pixel
    gy = cv2.Sobel(d, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    mag = np.hypot(gx, gy)
    v_idx, u_idx = np.nonzero(mag > edge_step_m / 2)
    if len(u_idx) < 2:
        return []
    pts = np.stack([u_idx, v_idx], axis=1).astype(np.float64)
    normals = -np.stack([gx[v_idx, u_idx], gy[v_idx, u_idx]], axis=1) / mag[v_idx, u_idx, None]
    # the contact lies on the near side of the edge: the pixel one step against the normal's outward side
    plate = float(np.nanmax(d))
    max_width_px = max_width_m * camera.fx_px / max(float(np.nanmedian(d)), 1e-6)
    cos_half = 1.0 / np.sqrt(1.0 + mu * mu)
    out: list[PlannedGrasp] = []
    for _ in range(tries):
        first = rng.choice(len(pts), size=min(len(pts), 4 * n), replace=False)
        for i in first:
            delta = pts - pts[i]
            dist = np.hypot(delta[:, 0], delta[:, 1])
            ok = (dist > min_width_px) & (dist < max_width_px)
            if not ok.any():
                continue
            v = delta[ok] / dist[ok, None]
            good = (v @ normals[i] >= cos_half) & (np.einsum("ij,ij->i", -v, normals[ok]) >= cos_half)
            if not good.any():
                continue
            j = np.flatnonzero(ok)[rng.choice(np.flatnonzero(good))]
            p1, p2 = pts[i], pts[j]
            c = (p1 + p2) / 2
            near = min(_nearest_depth(d, p1, normals[i]), _nearest_depth(d, p2, normals[j]))
            depth = min(near + grip_depth_m, plate - 0.002)
            out.append(PlannedGrasp(float(c[0]), float(c[1]), float(np.arctan2(*(p2 - p1)[::-1])), float(depth),
                                    float(np.hypot(*(p2 - p1)))))
            if len(out) >= n:
                return out
    return out


def _nearest_depth(d: np.ndarray, p: np.ndarray, inward: np.ndarray) -> float:
    """The depth of the surface a jaw touches at edge pixel ``p``: a few pixels inside it."""
    h, w = d.shape
    q = np.clip(np.rint(p + 2.0 * inward).astype(int), 0, [w - 1, h - 1])
    return float(d[q[1], q[0]])


def score_grasps(model, depth_m: np.ndarray, grasps: list[PlannedGrasp]) -> np.ndarray:
    """(N,) the GQ-CNN's probability that each grasp is robust, from its Dex-Net crop and depth."""
    from gripflow.models.grasp.gqcnn import predict

    if not grasps:
        return np.zeros(0)
    d = np.asarray(depth_m, np.float32)  # the crops' own type, converted once rather than once a grasp
    crops = np.stack([grasp_crop(d, (g.u_px, g.v_px), g.angle_rad) for g in grasps]).astype(np.float32)
    pose = np.array([[g.depth_m] for g in grasps], np.float32)
    return predict(model, crops, pose)


def plan_grasp(model, depth_m: np.ndarray, camera, rng: np.random.Generator, *, samples: int = 250, elite: int = 50,
               iterations: int = 3, max_width_m: float = 0.05, mu: float = 0.5, score=None) -> PlannedGrasp | None:
    """Dex-Net 2.0's cross-entropy planner over ``model`` (a GQ-CNN) on one depth image; None when the
    image shows no antipodal pair at all.

    The refits draw from a pool of the image's antipodal candidates (four rounds' worth), each by its
    density under the elite's Gaussian mixture, so that every grasp tried is an antipodal pair on
    the image (``max_width_m`` as there). ``score(depth_m, grasps) -> (N,)`` replaces
    the GQ-CNN where given.

    For a GQ-CNN trained on ``gripflow label``'s grasps, ``max_width_m`` is best the labeller's own limit
    (:attr:`~gripflow.datasets.grasp.card.GraspsSpec.usable_width_m`: the opening less a clearance on
    each side), as the network has seen no wider grasp (docs/grasp.md: the planner's success, within it and
    within the full opening).
    """
    score = score or (lambda d, g: score_grasps(model, d, g))
    pool = antipodal_candidates(depth_m, camera, rng, samples * (iterations + 1), max_width_m=max_width_m, mu=mu)
    if not pool:
        return None
    feats = np.array([[g.u_px, g.v_px, np.cos(2 * g.angle_rad), np.sin(2 * g.angle_rad), g.depth_m] for g in pool])
    scale = np.maximum(feats.std(axis=0), [1.0, 1.0, 0.05, 0.05, 0.001])
    z = feats / scale
    tried = np.zeros(len(pool), bool)
    pick = rng.choice(len(pool), size=min(samples, len(pool)), replace=False)
    quality = np.full(len(pool), -np.inf)
    width = 1.0
    for it in range(iterations + 1):
        quality[pick] = score(depth_m, [pool[i] for i in pick])
        tried[pick] = True
        if it == iterations or tried.all():
            break
        top = np.argsort(-np.where(tried, quality, -np.inf))[:elite]
        # each elite a Gaussian of the elite's spread, narrowing each round; untried candidates drawn by density
        sd = np.maximum(z[top].std(axis=0), 0.05) * width
        width *= 0.6
        d2 = (((z[:, None, :] - z[None, top, :]) / sd) ** 2).sum(axis=2)
        density = np.exp(-0.5 * (d2 - d2.min(axis=1, keepdims=True))).sum(axis=1) * np.exp(-0.5 * d2.min(axis=1))
        density[tried] = 0.0
        pick = _draw_by_density(rng, density, samples)
        if pick is None:
            break
    k = int(np.argmax(quality))
    g = pool[k]
    return PlannedGrasp(g.u_px, g.v_px, g.angle_rad, g.depth_m, g.width_px, float(quality[k]))


def _draw_by_density(rng: np.random.Generator, density: np.ndarray, size: int) -> np.ndarray | None:
    """Up to ``size`` distinct indices drawn with probability proportional to ``density`` (>= 0); None when
    none has any. A density so small against the others that its probability rounds to 0 is never drawn
    (``rng.choice`` refuses to draw more indices than there are non-zero probabilities)."""
    total = float(density.sum())
    if not total > 0:
        return None
    p = density / total  # the largest is at least 1 / len(p): one index at least can be drawn
    return rng.choice(len(p), size=min(size, int(np.count_nonzero(p))), replace=False, p=p)
