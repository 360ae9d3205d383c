"""A fast renderer of the bottom-up view, drawing exactly the simulated geometry.

The base camera sees, through the clear plate: a dim background (the gripper
housing above), the enclosure walls' feet, the gripper's fingers and the rope
(or the calibration cube) lying on the plate. Geometry is projected with the
same :class:`~gripflow.datasets.CameraModel` the ground truth uses, densified so
straight edges bend with the lens distortion. Per-episode appearance (lighting,
background, colours, sensor noise) comes from a seeded generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gripflow.collectors import raster_kernels
from gripflow.collectors.jpeg import JpegBase, TiledImage, tile_grid, tile_major
from gripflow.collectors.tile_kernels import TILE_H, TILE_W
from gripflow.datasets.camera import CameraModel
from gripflow.datasets.card_specs import Card

__all__ = ["Appearance", "Renderer", "polygon_centroid", "sample_appearance"]

_SHIFT = 4  # OpenCV fixed-point bits: coordinates drawn at 1/16 px
_NOISE_BANK = 4
_SCALE_STEP_M = 0.002
_CORNERS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
_SHADE = 0.72  # the rope's outline is this much darker than its lit core
_CORE_SHARE = 0.55  # the lit core's share of the rope's width


@dataclass(frozen=True)
class Appearance:
    """One episode's randomised look (colours are BGR uint8 triples)."""

    light: float
    background_bgr: tuple[int, int, int]
    rope_bgr: tuple[int, int, int]
    tape_bgr: tuple[int, int, int]
    finger_bgr: tuple[int, int, int]
    cube_bgr: tuple[int, int, int]
    wall_bgr: tuple[int, int, int]
    noise_std: float


def _bgr(rgb, gain: float, jitter=None) -> tuple[int, int, int]:
    c = np.asarray(rgb[::-1], dtype=np.float64) * gain
    if jitter is not None:
        c = c + jitter
    return tuple(int(v) for v in np.clip(np.round(c), 0, 255))


def sample_appearance(card: Card, rng: np.random.Generator) -> Appearance:
    """Draw an episode's appearance from the card's ranges."""
    ap = card.appearance
    light = float(rng.uniform(*ap.light))
    bg = rng.uniform(ap.background_rgb_low, ap.background_rgb_high)
    rope_rgb = card.rope.color_rgb if card.rope else (230, 230, 230)
    tape_rgb = card.rope.tape_color_rgb if card.rope else (200, 30, 30)
    cube_rgb = card.calibration.cube_color_rgb if card.calibration else (200, 30, 30)
    jitter = rng.uniform(-ap.rope_color_jitter, ap.rope_color_jitter, 3)
    return Appearance(light=light, background_bgr=_bgr(bg, light), rope_bgr=_bgr(rope_rgb, light, jitter),
                      tape_bgr=_bgr(tape_rgb, light), finger_bgr=_bgr(card.gripper.color_rgb, light),
                      cube_bgr=_bgr(cube_rgb, light), wall_bgr=_bgr(bg * 0.45, light),
                      noise_std=float(rng.uniform(*ap.noise_std)))


def _densify(points: np.ndarray, per_segment: int, closed: bool = False) -> np.ndarray:
    """(M, D) polyline → ((M-1)·k + 1, D) with k points per segment (linear in world space)."""
    pts = np.vstack([points, points[:1]]) if closed else points
    t = np.linspace(0.0, 1.0, per_segment, endpoint=False)
    seg = pts[:-1, None, :] + (pts[1:] - pts[:-1])[:, None, :] * t[None, :, None]
    return np.vstack([seg.reshape(-1, pts.shape[1]), pts[-1:]])


def _fixed(px: np.ndarray) -> np.ndarray:
    return np.round(px * (1 << _SHIFT)).astype(np.int32)


class Renderer:
    """Draws frames for one episode.

    Parameters
    ----------
    camera : CameraModel
    card : Card
    appearance : Appearance
    rng : numpy.random.Generator
        Seeds the background texture and the sensor-noise bank.
    """

    def __init__(self, camera: CameraModel, card: Card, appearance: Appearance, rng: np.random.Generator):
        self.camera, self.card, self.look = camera, card, appearance
        self.background = self._background(rng)
        self._scale_map()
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
        self._jpeg = [JpegBase(b, card.camera.jpeg_quality) for b in self._noisy]
        rope, tape = (np.asarray(c, np.float64) for c in (appearance.rope_bgr, appearance.tape_bgr))
        self._rope_colours = (np.floor(rope * _SHADE), rope, np.floor(tape * _SHADE), tape)  # outline, core, each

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
        inner = _densify(np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]]), 40, closed=True)
        mask = np.full((h, w), 255, np.uint8)
        cv2.fillPoly(mask, [_fixed(cam.project(inner))], 0, cv2.LINE_AA, _SHIFT)
        wall = np.empty_like(img)
        wall[:] = self.look.wall_bgr
        alpha = (mask.astype(np.float32) / 255.0)[..., None]
        return (img * (1 - alpha) + wall * alpha).astype(np.uint8)

    def _scale_map(self) -> None:
        """Image scale (px per m) on a 2 mm grid over the enclosure at the rope's height, for rope widths."""
        ws = self.card.workspace
        z = self.card.rope.radius_m if self.card.rope else 0.0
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
    def _mark(self, px: np.ndarray, pad_px: float) -> None:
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

    def rope_points_m(self, centreline_m: np.ndarray, radius_m: float, tape_length_m: float) -> tuple[np.ndarray, int]:
        """The points the rope is drawn through and how many of them the tape spans.

        The centreline gets a vertex exactly where the tape ends. Its ends stay where the
        capsules end: :meth:`draw_rope_px` pulls them in by the drawn cap's reach.

        Parameters
        ----------
        centreline_m : (M, 3) array
            Joint positions from the taped tip to the other end.

        Returns
        -------
        points_m : (M + 1, 3) ndarray
        tape : int
            The first ``tape`` points carry the tape.
        """
        pts = np.asarray(centreline_m, dtype=np.float64)  # a 1 cm link bends by well under 0.1 px in the lens
        seg = np.linalg.norm(pts[1:] - pts[:-1], axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        cut = int(np.searchsorted(arc, tape_length_m))
        k = min(max(cut, 1), len(pts) - 1)  # the tape ends inside segment k-1 → k
        f = (tape_length_m - arc[k - 1]) / seg[k - 1] if seg[k - 1] > 0 else 0.0
        end = pts[k - 1] + (pts[k] - pts[k - 1]) * min(max(f, 0.0), 1.0)
        return np.concatenate([pts[:cut], end[None], pts[cut:]]), cut + 1

    def draw_rope(self, img: np.ndarray, centreline_m: np.ndarray, radius_m: float, tape_length_m: float) -> None:
        """Draw the rope as its chain of capsules, the first ``tape_length_m`` in tape colour.

        Parameters
        ----------
        centreline_m : (M, 3) array
            Joint positions from the taped tip to the other end.
        """
        pts, tape = self.rope_points_m(centreline_m, radius_m, tape_length_m)
        self.draw_rope_px(img, self.camera.project(pts), 2.0 * radius_m * self.px_per_m(pts[:, :2]), tape)

    def draw_rope_px(self, img: np.ndarray, px: np.ndarray, width_px: np.ndarray, tape: int) -> None:
        """Draw the rope through projected points (K, 2) with local widths (K,) in px, the tape over the first ``tape``.

        ``px`` runs from the rope's true ends (where its capsules end). Each pixel's coverage comes
        from its exact distance to the chain of capsules (:mod:`~gripflow.collectors.raster_kernels`),
        so the drawn rope's half-contrast edge lies on the simulated rope's outline, ends included.
        """
        raster_kernels.draw_rope(img, np.asarray(px, np.float64), np.asarray(width_px, np.float64), int(tape),
                                 *self._rope_colours, _CORE_SHARE, self._marks, TILE_H, TILE_W)

    def finger_polygons_m(self, x: float, y: float, z: float, theta: float, opening: float) -> np.ndarray:
        """The two fingers' footprints as a (2, 4, 3) array of world corners."""
        g = self.card.gripper
        c, s = np.cos(theta), np.sin(theta)
        along, across = np.array([c, s]), np.array([-s, c])  # gripper x (along the fingers), y (closing axis)
        offset = opening * g.max_opening_m / 2 + g.finger_width_m / 2
        centres = np.array([x, y]) + np.outer([-offset, offset], across)  # (2, 2)
        corner = _CORNERS[:, :1] * (g.finger_length_m / 2) * along + _CORNERS[:, 1:] * (g.finger_width_m / 2) * across
        xy = centres[:, None, :] + corner[None, :, :]
        return np.concatenate([xy, np.full((2, 4, 1), z)], axis=2)

    def draw_fingers(self, img: np.ndarray, x: float, y: float, z: float, theta: float, opening: float) -> None:
        """Draw the gripper's fingers (dimmer when lifted off the plate)."""
        # one projection for both; a 12 mm edge bends far less than a pixel in the lens
        self.draw_fingers_px(img, self.camera.project(self.finger_polygons_m(x, y, z, theta, opening)), z)

    def draw_fingers_px(self, img: np.ndarray, corners_px: np.ndarray, z: float) -> None:
        """Draw the fingers from their projected (2, 4, 2) corners; ``z`` (m) dims them when lifted."""
        dim = 1.0 - 0.5 * min(1.0, z / max(self.card.gripper.lift_m, 1e-9))
        colour = tuple(int(c * dim) for c in self.look.finger_bgr)
        self._mark(corners_px.reshape(-1, 2), 2.0)
        px = _fixed(corners_px)
        cv2.fillPoly(img, [px[0], px[1]], colour, cv2.LINE_AA, _SHIFT)

    def cube_polygon_px(self, x: float, y: float, theta: float, size_m: float) -> np.ndarray:
        """The cube's bottom face (on the plate) as a densified (K, 2) pixel polygon."""
        c, s, h = np.cos(theta), np.sin(theta), size_m / 2
        corners = [[x + c * a * h - s * b * h, y + s * a * h + c * b * h, 0.0] for a, b in
                   ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        return self.camera.project(_densify(np.array(corners), 16, closed=True))

    def draw_cube(self, img: np.ndarray, polygon_px: np.ndarray) -> None:
        self._mark(polygon_px, 2.0)
        cv2.fillPoly(img, [_fixed(polygon_px)], self.look.cube_bgr, cv2.LINE_AA, _SHIFT)


def polygon_centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid of a closed (K, 2) polygon (last point may repeat the first)."""
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)
