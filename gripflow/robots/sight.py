"""The rope seen through a real cell's base camera: the rope labeller in the recorder's loop.

A real robot has no truth, so the rope policies (``random-waypoints``, ``rope-shape-mpc``)
plan from what the camera shows. :class:`RopeSight` labels every recorded frame as it
arrives, with ``gripflow label``'s labeller (:func:`~gripflow.labelers.rope.nodes.label_frame`,
following the previous frame's centreline), and maps the nodes onto the rope's axis through
the cell's calibration as ``gripflow label`` does: the lookup table onto the plate, then
lifted one rope radius along the camera's rays.

Each frame is read once, in order, as ``gripflow label`` reads the recorded episode
afterwards: the views the policy planned from are the labels the recording later gets.
A frame the labeller flags gives no nodes; the policy holds the gripper still and looks
again (:data:`LOOK_FRAMES` frames at most), and ends the episode as ``unseen`` when the
rope stays unreadable (:class:`~gripflow.errors.RopeUnseen`). ``random-waypoints``, whose
grasps and pushes only need points on the rope, goes on from :meth:`RopeSight.rough` instead:
the flagged label's own nodes where it has them, else points along the rope mask's skeleton.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gripflow.datasets.camera import CameraModel
from gripflow.labelers.rope.nodes import RopeLabel, RopeParams, anchor_of, label_frame
from gripflow.labelers.rope.world import lift_to_height, to_world

__all__ = ["LOOK_FRAMES", "RopeSight", "RopeView", "rough_nodes_px", "skeleton_chain_px"]

#: frames a policy holds still, looking again, before it gives up on an unreadable rope
LOOK_FRAMES = 10


@dataclass(frozen=True)
class RopeView:
    """The rope in one frame, as the labeller read it.

    ``nodes_m`` (N, 3) and ``centreline_m`` (K, 3) are metres on the rope's axis (z the rope's
    radius), tip first; NaN when ``ok`` is False, and ``reason`` then says why. ``nodes_px``
    (N, 2) are the label's pixels (NaN where the labeller found none).
    """

    nodes_m: np.ndarray
    centreline_m: np.ndarray
    ok: bool
    reason: str
    nodes_px: np.ndarray


def skeleton_chain_px(mask: np.ndarray, max_px: int) -> np.ndarray | None:
    """(M, 2) the pixels of a rope ``mask``'s (H, W) skeleton, chained nearest first from an end; None when
    the skeleton is empty or longer than ``max_px`` (a blob, not a rope).

    The chain starts at a skeleton end (a pixel with one neighbour), or at the pixel farthest from the
    centroid when the skeleton is a closed loop. At a crossing, a junction or the far end of a branch it
    jumps to the nearest pixel not yet taken, which may lie on another strand.
    """
    from scipy.ndimage import convolve
    from skimage.morphology import skeletonize

    skel = skeletonize(np.asarray(mask, bool))
    ys, xs = np.nonzero(skel)
    if not len(xs) or len(xs) > max_px:
        return None
    pts = np.column_stack([xs, ys]).astype(np.float64)
    neighbours = convolve(skel.astype(np.int8), np.ones((3, 3), np.int8), mode="constant")[ys, xs] - 1
    ends = np.flatnonzero(neighbours == 1)
    far = ((pts - pts.mean(axis=0)) ** 2).sum(axis=1)
    start = int(ends[np.argmax(far[ends])]) if len(ends) else int(np.argmax(far))
    left = np.ones(len(pts), bool)
    order = [start]
    left[start] = False
    for _ in range(len(pts) - 1):
        d = ((pts - pts[order[-1]]) ** 2).sum(axis=1)
        d[~left] = np.inf
        k = int(np.argmin(d))
        order.append(k)
        left[k] = False
    return pts[order]


def rough_nodes_px(chain_px: np.ndarray, n: int) -> np.ndarray:
    """(n, 2) pixels of a skeleton chain (M, 2) (:func:`skeleton_chain_px`), spread evenly along it.

    Each is one of the chain's pixels, so it lies on the rope, never between two strands: enough to
    grasp or push the rope, not to say which node is which. A jump in the chain counts as one pixel.
    """
    steps = np.linalg.norm(np.diff(chain_px, axis=0), axis=1)
    arc = np.r_[0.0, np.cumsum(np.minimum(steps, 1.5))]
    at = np.linspace(0.0, arc[-1], n)
    return chain_px[np.minimum(np.searchsorted(arc, at), len(chain_px) - 1)]


class RopeSight:
    """Label each new base image of a rope cell and keep the latest reading.

    Parameters
    ----------
    card : Card
        The cell's rope card (its rope, colours and camera).
    calibration : Calibration
        The cell's calibration (``gripflow calibrate`` on a red-cube run of the same cell).
    """

    def __init__(self, card, calibration):
        self.card, self.calibration = card, calibration
        self.params = RopeParams.from_card(card)
        self.camera_m = CameraModel.from_spec(card.camera).position_m
        self._prev: RopeLabel | None = None
        self._flagged = None  # the latest flagged frame's (image, label), for rough()
        self.latest = self._unseen("no frame yet")

    def _unseen(self, reason: str, nodes_px: np.ndarray | None = None) -> RopeView:
        n = self.params.n_nodes
        px = np.full((n, 2), np.nan) if nodes_px is None else np.asarray(nodes_px, np.float64)
        return RopeView(np.full((n, 3), np.nan), np.full((n, 3), np.nan), False, reason, px)

    def rough(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Points on the rope in the latest frame, when its label was flagged: ``(nodes_m (N, 3),
        centreline_m (K, 3))``, or None (the latest frame passed, or shows no rope to place them on).

        The flagged label's own nodes when it has them, in order (its tip unseen, its length off, a
        jump); otherwise :func:`rough_nodes_px` along the mask's skeleton, with the skeleton itself, every
        other pixel, as the centreline. Computed on demand: a policy asks only when it must.
        """
        if self.latest.ok or self._flagged is None:
            return None
        image, label = self._flagged
        if label is not None and np.isfinite(label.nodes_px).all():
            nodes = self._axis(label.nodes_px)
            path = label.path_px if label.path_px is not None else label.nodes_px
            centre = self._axis(np.asarray(path, np.float64))
        else:
            from gripflow.labelers.rope.nodes import segment

            mask = segment(image, self.params)
            longest = self.params.length_band_px[1]  # a skeleton twice the longest rope is a blob
            chain = skeleton_chain_px(mask, int(2 * longest) + 1 if np.isfinite(longest) else mask.size)
            if chain is None or len(chain) < self.params.n_nodes:
                return None
            nodes, centre = self._axis(rough_nodes_px(chain, self.params.n_nodes)), self._axis(chain[::2])
        if not (np.isfinite(nodes).all() and np.isfinite(centre).all()):
            return None
        return nodes, centre

    def reset(self) -> None:
        """Forget the previous frames (a new episode)."""
        self._prev, self._flagged = None, None
        self.latest = self._unseen("no frame yet")

    def _axis(self, uv_px: np.ndarray) -> np.ndarray:
        """(K, 3) the rope's axis above the plate points the pixels (K, 2) look at; NaN outside the calibration."""
        plate = np.asarray(to_world(self.calibration, uv_px), np.float64)
        xy = lift_to_height(plate, self.camera_m, self.card.rope.radius_m)
        return np.column_stack([xy, np.full(len(xy), self.card.rope.radius_m)])

    def see(self, jpeg: bytes | None) -> RopeView:
        """Label the next frame, ``jpeg`` (None: no frame yet, the latest view stands), and return its view.

        Call it once per frame, in order: the labeller follows the previous frame's centreline.
        """
        import cv2

        if jpeg is None:
            return self.latest
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        label, reason = None, "unreadable image"
        if image is not None:
            try:
                label = label_frame(image, self.params, prev=self._prev, calibration=self.calibration)
            except ValueError as exc:
                reason = f"unreadable image ({exc})"
        if label is None:  # as `gripflow label` does: the last passing label still checks the frames after it
            anchor, age = anchor_of(self._prev)
            self._prev = RopeLabel(np.full((self.params.n_nodes, 2), np.nan), 0.0, False, reason, None, 0,
                                   anchor_nodes_px=anchor, anchor_age=age)
            self._flagged = (image, None) if image is not None else None
            self.latest = self._unseen(reason)
            return self.latest
        if not label.ok:
            self._prev = label
            self._flagged = (image, label)
            self.latest = self._unseen(label.reason, label.nodes_px)
            return self.latest
        nodes = self._axis(label.nodes_px)
        if not np.isfinite(nodes).all():  # flagged as `gripflow label` flags it: the next frame does not follow it
            reason = f"{int((~np.isfinite(nodes).all(axis=1)).sum())} nodes outside the calibrated region"
            anchor, age = anchor_of(self._prev)
            self._prev = replace(label, ok=False, reason=reason, path_px=None, width_px=0.0, anchor_nodes_px=anchor,
                                 anchor_age=age, touching=(False, False))
            self._flagged = (image, label)
            self.latest = self._unseen(reason, label.nodes_px)
            return self.latest
        self._prev = label
        path = label.path_px[:: max(1, len(label.path_px) // 200)] if label.path_px is not None else label.nodes_px
        centre = self._axis(path)
        self._flagged = None
        self.latest = RopeView(nodes, centre[np.isfinite(centre).all(axis=1)], True, "",
                               np.asarray(label.nodes_px, np.float64))
        return self.latest
