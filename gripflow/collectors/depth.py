"""Depth imaging every workcell shares: an overhead depth camera's frame, in millimetres along its axis.

The plate is the background (its depth at every pixel, exact through the lens);
each task draws its objects' top surfaces on it, nearer values winning, and
:meth:`DepthRenderer.finish` adds the sensor's noise from a seeded bank and
rounds to ``uint16`` millimetres (0 where there is no reading).
"""

from __future__ import annotations

import cv2
import numpy as np

from gripflow.collectors.imaging import SHIFT, to_fixed
from gripflow.datasets.camera import CameraModel

__all__ = ["DepthRenderer"]

_NOISE_BANK = 4


class DepthRenderer:
    """Draws one episode's depth frames.

    Parameters
    ----------
    camera : CameraModel
        A camera above the plate, looking down.
    rng : numpy.random.Generator
        Seeds the sensor-noise bank.
    noise_mm : float
        Standard deviation of the sensor's noise, millimetres.
    """

    def __init__(self, camera: CameraModel, rng: np.random.Generator, *, noise_mm: float = 0.5):
        self.camera = camera
        plate = camera.plane_depth_m(0.0) * 1000.0
        self.background = np.where(np.isfinite(plate), plate, 0.0).astype(np.float32)
        h, w = camera.height_px, camera.width_px
        self._noise = [(rng.standard_normal((h, w), dtype=np.float32) * np.float32(noise_mm))
                       for _ in range(_NOISE_BANK)]

    def new_frame(self) -> np.ndarray:
        """A float32 (H, W) frame holding the plate's depth (mm) to draw on."""
        return self.background.copy()

    def _nearer(self, img: np.ndarray, mask: np.ndarray, depth_mm: float) -> None:
        sel = mask.astype(bool) & ((img > depth_mm) | (img == 0))
        img[sel] = depth_mm

    def fill_polygon_m(self, img: np.ndarray, corners_m: np.ndarray) -> None:
        """A flat face (K, 3) world corners, at its mean depth, where it is nearer than what is drawn."""
        px = self.camera.project(corners_m)
        mask = np.zeros(img.shape, np.uint8)
        cv2.fillPoly(mask, [to_fixed(px)], 1, cv2.LINE_8, SHIFT)
        self._nearer(img, mask, float(self.camera.depth_m(corners_m).mean() * 1000.0))

    def draw_capsules_m(self, points_m: np.ndarray, radius_m: float, img: np.ndarray) -> None:
        """A chain of capsules through (K, 3) axis points: each segment's top surface (its axis raised by the
        radius) at that segment's depth, where it is nearer than what is drawn."""
        top = np.asarray(points_m, np.float64) + [0.0, 0.0, radius_m]
        px = self.camera.project(top)
        depth = self.camera.depth_m(top) * 1000.0
        scale = self.camera.px_per_m(top)
        chain = np.full(img.shape, np.inf, np.float32)  # the chain alone, drawn in one buffer
        for k in range(len(top) - 1):
            width = max(1, int(round(radius_m * (scale[k] + scale[k + 1]))))
            mm = float(0.5 * (depth[k] + depth[k + 1]))
            cv2.line(chain, tuple(to_fixed(px[k])), tuple(to_fixed(px[k + 1])), mm, width, cv2.LINE_8, SHIFT)
        hit = np.isfinite(chain) & ((img > chain) | (img == 0))
        img[hit] = chain[hit]

    def finish(self, img: np.ndarray, frame_index: int) -> np.ndarray:
        """Frame ``frame_index``'s sensor noise added, as (H, W) uint16 millimetres (0: no reading)."""
        noisy = img + self._noise[frame_index % _NOISE_BANK]
        return np.where(img > 0, np.clip(np.rint(noisy), 1, 65535), 0).astype(np.uint16)
