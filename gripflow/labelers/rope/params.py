"""The thresholds of one rope and camera, from its card (:class:`RopeParams`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RopeParams"]


@dataclass(frozen=True)
class RopeParams:
    """Thresholds of one rope and camera (see :meth:`from_card`).

    ``ropeness = max(B, G, R) + 3 (R - B)`` separates a warm, light rope from a
    dark background and the grey fingers; the tape is strongly red.
    """

    min_ropeness: float
    rope_ropeness: float | None = None  # the darkest rope's score; with it the threshold adapts to a warm background
    max_warm: float = 255.0  # R - B clips here: the red tape then scores like the rope, and its edges fall alike
    core_ropeness: float | None = None  # above the brightest finger: a mask pixel is kept near a pixel this ropy
    n_nodes: int = 16
    min_area_px: int = 300
    open_px: int = 3
    tape_hue_tolerance: int = 12
    tape_min_saturation: int = 120
    tape_min_value: int = 60
    min_tape_area_px: int = 12
    length_band_px: tuple[float, float] = (0.0, math.inf)
    length_m: float | None = None  # the rope's length as the calibration measures it (see from_card)
    world_length_band: tuple[float, float] = (0.95, 1.02)  # measured / expected length in the world
    max_jump_px: float = 25.0  # mean node displacement from the previous frame that is not a real motion
    max_node_step_px: float = 25.0  # the most one node moves in a frame (the held node: about 20 px at most)
    anchor_frames: int = 10  # how many frames back the last passing label still checks a new one
    border_px: int = 2
    width_px: float | None = None  # the rope's width in the image; with it the mask is cleaned (clean_mask)
    refiner: object = None  # optional callable(image_bgr, mask) -> mask, e.g. a SAM 2-like segmenter

    @classmethod
    def from_card(cls, card) -> "RopeParams":
        """Thresholds halfway between the card's darkest rope shade and brightest background, and the
        length band from the rope's length at the lens's smallest and largest scale."""
        from gripflow.datasets.camera import CameraModel

        ap, rope = card.appearance, card.rope

        def ropeness(rgb, gain):
            r, g, b = (np.asarray(rgb, float) * gain)
            return max(r, g, b) + 3 * (r - b)

        rope_min = ropeness(rope.color_rgb, 0.72 * ap.light[0]) - 3 * rope.color_jitter
        bg_mean = ropeness(np.add(ap.background_rgb_low, ap.background_rgb_high) / 2, 1.0)
        cam = CameraModel.from_spec(card.camera)
        ws = card.workspace
        xs = np.linspace(*ws.enclosure_x_m, 12)
        ys = np.linspace(*ws.enclosure_y_m, 9)
        pts = np.array([[x, y, rope.radius_m] for x in xs for y in ys])
        scale = cam.px_per_m(pts)
        band = (0.93 * rope.length_m * scale.min(), 1.05 * rope.length_m * scale.max())
        # the calibration maps pixels onto the plate (z = 0); the rope's axis lies one radius above it,
        # so it measures shorter by the parallax factor h / (h + r)
        height = abs(card.camera.position_m[2])
        r, _, b = rope.color_rgb
        warm = max(r - b, 0) * ap.light[1] + rope.color_jitter * 2
        # the grey fingers at their brightest (the core threshold lies halfway up to the darkest rope)
        finger = ropeness(card.gripper.color_rgb, ap.light[1])
        low = (rope_min + bg_mean) / 2
        core = (finger + rope_min) / 2 if rope_min > finger else None
        width = 2 * rope.radius_m * float(np.median(scale))
        return cls(min_ropeness=low, rope_ropeness=rope_min, max_warm=warm, width_px=width,
                   core_ropeness=core if core is not None and core > low else None,
                   n_nodes=rope.gt_nodes, length_band_px=band,
                   length_m=rope.length_m * height / (height + rope.radius_m))
