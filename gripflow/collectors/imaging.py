"""Imaging every workcell shares: the scene behind the objects, appearance, sensor noise, the frame, the JPEG.

The base camera sees, through the clear plate: a dim background (the gripper
housing above), the enclosure walls' feet and the gripper's fingers; each task
draws its own objects on top (:mod:`gripflow.collectors.rope.draw`, the
calibration cube). Geometry is projected with the same
:class:`~gripflow.datasets.CameraModel` the ground truth uses, densified so
straight edges bend with the lens distortion. Per-episode appearance (lighting,
background, colours, sensor noise) comes from a seeded generator.

The codec stays behind this module: a workcell draws on :meth:`Renderer.canvas`
and hands :meth:`Renderer.finish_canvas`'s frame on; :func:`encode` makes the JPEG.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gripflow.collectors.jpeg import JpegBase, TiledImage, encode_jpeg, tile_grid, tile_major
from gripflow.collectors.tile_kernels import TILE_H, TILE_W
from gripflow.datasets.camera import CameraModel
from gripflow.datasets.card_specs import Card

__all__ = ["Appearance", "Renderer", "SHIFT", "TILE_H", "TILE_W", "TiledImage", "densify", "encode", "polygon_centroid",
           "sample_appearance", "to_fixed"]

SHIFT = 4  # OpenCV fixed-point bits: coordinates drawn at 1/16 px
_NOISE_BANK = 4
_SCALE_STEP_M = 0.002


@dataclass(frozen=True)
class Appearance:
    """One episode's randomised look (colours are BGR uint8 triples).

    ``colours_bgr`` holds the task's own colours by name (the rope's ``"rope"`` and
    ``"tape"``, the calibration's ``"cube"``), lit like the rest.
    """

    light: float
    background_bgr: tuple[int, int, int]
    finger_bgr: tuple[int, int, int]
    wall_bgr: tuple[int, int, int]
    noise_std: float
    colours_bgr: dict[str, tuple[int, int, int]]


def _bgr(rgb, gain: float, jitter=None) -> tuple[int, int, int]:
    c = np.asarray(rgb[::-1], dtype=np.float64) * gain
    if jitter is not None:
        c = c + jitter
    return tuple(int(v) for v in np.clip(np.round(c), 0, 255))


def sample_appearance(card: Card, rng: np.random.Generator, colours_rgb: dict[str, tuple[int, int, int]], *,
                      jitter: float = 0.0, jittered: tuple[str, ...] = ()) -> Appearance:
    """Draw an episode's appearance from the card's ranges.

    Parameters
    ----------
    colours_rgb : dict of str to (3,) RGB
        The task's own colours by name.
    jitter : float
        Per-channel jitter (grey levels) drawn once per episode ...
    jittered : tuple of str
        ... and added to these of ``colours_rgb``.

    The draws come in one order for every task (light, background, jitter, noise), so
    a task's appearance does not depend on which colours it names.
    """
    ap = card.appearance
    light = float(rng.uniform(*ap.light))
    bg = rng.uniform(ap.background_rgb_low, ap.background_rgb_high)
    shift = rng.uniform(-jitter, jitter, 3)
    colours = {name: _bgr(rgb, light, shift if name in jittered else None) for name, rgb in colours_rgb.items()}
    return Appearance(light=light, background_bgr=_bgr(bg, light), finger_bgr=_bgr(card.gripper.color_rgb, light),
                      wall_bgr=_bgr(bg * 0.45, light), noise_std=float(rng.uniform(*ap.noise_std)),
                      colours_bgr=colours)


def densify(points: np.ndarray, per_segment: int, closed: bool = False) -> np.ndarray:
    """(M, D) polyline → ((M-1)·k + 1, D) with k points per segment (linear in world space)."""
    pts = np.vstack([points, points[:1]]) if closed else points
    t = np.linspace(0.0, 1.0, per_segment, endpoint=False)
    seg = pts[:-1, None, :] + (pts[1:] - pts[:-1])[:, None, :] * t[None, :, None]
    return np.vstack([seg.reshape(-1, pts.shape[1]), pts[-1:]])


def to_fixed(px: np.ndarray) -> np.ndarray:
    """Pixel coordinates as OpenCV's fixed point (1/16 px), for ``cv2.fillPoly(..., shift=SHIFT)``."""
    return np.round(px * (1 << SHIFT)).astype(np.int32)


class Renderer:
    """Draws frames for one episode.

    Parameters
    ----------
    camera : CameraModel
    card : Card
    appearance : Appearance
    rng : numpy.random.Generator
        Seeds the background texture and the sensor-noise bank.
    scale_z_m : float
        Height above the plate of :meth:`px_per_m`'s scale map (where the task's objects lie).
    jpeg_quality : int, optional
        The quality its frames are encoded at (default the base camera's, ``camera.jpeg_quality``).
    """

    def __init__(self, camera: CameraModel, card: Card, appearance: Appearance, rng: np.random.Generator, *,
                 scale_z_m: float = 0.0, jpeg_quality: int | None = None):
        self.camera, self.card, self.look = camera, card, appearance
        self.background = self._background(rng)
        self._scale_map(scale_z_m)
        h, w = camera.height_px, camera.width_px
        self._noise = []  # signed sensor noise, int16, added once with saturation
        self._noisy = []  # the background with each bank entry's noise: pixels nothing is drawn on
        # one seeded noise field; the bank's entries are it shifted by random offsets (no visible repeat
        # from frame to frame, a quarter of the cost of drawing each)
        field = np.rint(rng.standard_normal((h, w, 3), dtype=np.float32) * np.float32(appearance.noise_std))
        field = np.clip(field, -255, 255).astype(np.int16)
        shifts = rng.integers(0, (h, w), size=(_NOISE_BANK, 2))
        shifts[0] = 0
        for dy, dx in shifts:
            n = np.roll(field, (int(dy), int(dx)), axis=(0, 1))
            self._noise.append(n)
            self._noisy.append(cv2.add(self.background, n, dtype=cv2.CV_8U))
        self._canvas = self.background.copy()  # clean except while a frame is being drawn on it
        self._grid = tile_grid(h, w)
        self._marks = np.zeros(self._grid, bool)  # tiles the draw_* methods touched since the last frame
        # each noise field again, tile by tile, for finishing only the tiles drawn on
        self._noise_tiles = [tile_major(n) for n in self._noise]
        quality = card.camera.jpeg_quality if jpeg_quality is None else jpeg_quality
        self._jpeg = [JpegBase(b, quality) for b in self._noisy]

    def _background(self, rng: np.random.Generator) -> np.ndarray:
        cam, ws = self.camera, self.card.workspace
        h, w = cam.height_px, cam.width_px
        coarse = rng.normal(0.0, 8.0, (6, 8, 1)) + rng.normal(0.0, 2.5, (6, 8, 3))  # mostly brightness
        texture = cv2.resize(coarse.astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
        r2 = (((np.arange(w, dtype=np.float32) - cam.cx_px) / w) ** 2)[None, :] + \
             (((np.arange(h, dtype=np.float32) - cam.cy_px) / h) ** 2)[:, None]
        vignette = 1.0 - 0.5 * r2
        img = (np.asarray(self.look.background_bgr, dtype=np.float32) + texture) * vignette[..., None]
        img = np.clip(img, 0, 255).astype(np.uint8)
        # everything outside the enclosure's inner faces is wall foot or frame
        (x0, x1), (y0, y1) = ws.enclosure_x_m, ws.enclosure_y_m
        inner = densify(np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]]), 40, closed=True)
        mask = np.full((h, w), 255, np.uint8)
        cv2.fillPoly(mask, [to_fixed(cam.project(inner))], 0, cv2.LINE_AA, SHIFT)
        wall = np.empty_like(img)
        wall[:] = self.look.wall_bgr
        alpha = (mask.astype(np.float32) / 255.0)[..., None]
        return (img * (1 - alpha) + wall * alpha).astype(np.uint8)

    def _scale_map(self, z: float) -> None:
        """Image scale (px per m) on a 2 mm grid over the enclosure at height ``z``, for drawn widths."""
        ws = self.card.workspace
        self._grid_lo = np.array([ws.enclosure_x_m[0], ws.enclosure_y_m[0]]) - 0.01
        hi = np.array([ws.enclosure_x_m[1], ws.enclosure_y_m[1]]) + 0.01
        xs = np.arange(self._grid_lo[0], hi[0] + _SCALE_STEP_M, _SCALE_STEP_M)
        ys = np.arange(self._grid_lo[1], hi[1] + _SCALE_STEP_M, _SCALE_STEP_M)
        gx, gy = np.meshgrid(xs, ys)
        pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)])
        self._scale = self.camera.px_per_m(pts).reshape(gx.shape)

    def px_per_m(self, xy_m: np.ndarray) -> np.ndarray:
        """Image scale at plate points (N, 2), looked up in the precomputed map."""
        idx = np.rint((xy_m - self._grid_lo) / _SCALE_STEP_M).astype(int)
        iy = np.minimum(np.maximum(idx[:, 1], 0), self._scale.shape[0] - 1)
        ix = np.minimum(np.maximum(idx[:, 0], 0), self._scale.shape[1] - 1)
        return self._scale[iy, ix]

    # -- drawing ------------------------------------------------------------------------------
    @property
    def marks(self) -> np.ndarray:
        """(rows, cols) bool: the tiles drawn on since the last frame; a kernel that draws sets its own."""
        return self._marks

    def mark(self, px: np.ndarray, pad_px: float) -> None:
        """Mark the tiles of the box holding pixel points (K, 2) grown by ``pad_px``."""
        lo = np.floor(px.min(axis=0) - pad_px).astype(int)
        hi = np.ceil(px.max(axis=0) + pad_px).astype(int)
        rows, cols = self._grid
        self._marks[min(max(lo[1] // TILE_H, 0), rows):min(max(hi[1] // TILE_H + 1, 0), rows),
                    min(max(lo[0] // TILE_W, 0), cols):min(max(hi[0] // TILE_W + 1, 0), cols)] = True

    def new_frame(self) -> np.ndarray:
        """A new array holding the clean background (for :meth:`finish`; :meth:`canvas` is the fast path)."""
        return self.background.copy()

    def finish(self, img: np.ndarray, frame_index: int) -> np.ndarray:
        """Add frame ``frame_index``'s sensor noise (from the seeded bank) to the whole of ``img``, in place."""
        cv2.add(img, self._noise[frame_index % _NOISE_BANK], dst=img, dtype=cv2.CV_8U)
        return img

    def canvas(self) -> np.ndarray:
        """The clean background to draw the next frame on (the fast path); :meth:`finish_canvas` finishes it.

        Draw on it only with this renderer's ``draw_*`` methods: they mark the tiles they touch,
        and only those are finished and cleaned.
        """
        return self._canvas

    def finish_canvas(self, frame_index: int) -> TiledImage:
        """Frame ``frame_index`` from what was drawn on :meth:`canvas`; the canvas is clean again.

        Only the tiles drawn on get the sensor noise; the rest of the frame is the background with
        the same noise, finished once in the bank. The frame's pixels are exactly those of drawing on
        :meth:`new_frame` and calling :meth:`finish`.

        Returns
        -------
        TiledImage
            The noisy background plus the tiles drawn on; :func:`encode_jpeg` encodes only those,
            and ``to_array()`` gives the (H, W, 3) frame.
        """
        k = frame_index % _NOISE_BANK
        return TiledImage.from_canvas(self._jpeg[k], self._canvas, self.background, self._noise_tiles[k],
                                      self._marks)

    def fill_polygons_px(self, img: np.ndarray, polygons_px: list[np.ndarray],
                         colour_bgr: tuple[int, int, int]) -> None:
        """Fill (K, 2) pixel polygons on ``img`` (the canvas or a new frame) in one pass, antialiased at
        1/16 px; on the canvas, marking the tiles of the box that holds them all (for :meth:`finish_canvas`)."""
        if img is self._canvas:
            self.mark(np.concatenate([np.asarray(p).reshape(-1, 2) for p in polygons_px]), 2.0)
        cv2.fillPoly(img, [to_fixed(poly) for poly in polygons_px], colour_bgr, cv2.LINE_AA, SHIFT)


def encode(image: np.ndarray | TiledImage, quality: int) -> bytes:
    """The frame as JPEG bytes: a :class:`TiledImage` is encoded tile by tile (the background's once)."""
    return encode_jpeg(image, quality)


def polygon_centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid of a closed (K, 2) polygon (last point may repeat the first)."""
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)
