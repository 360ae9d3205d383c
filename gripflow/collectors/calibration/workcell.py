"""The calibration workcell: the gripper carries a red cube through a dense grid."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from gripflow.collectors.gripper import draw_fingers
from gripflow.collectors.imaging import Renderer, densify, polygon_centroid, sample_appearance
from gripflow.collectors.workcell import SimFrame, Workcell, episode_rng
from gripflow.datasets.frames import GripperCommand, GripperState

__all__ = ["CalibrationWorkcell", "cube_polygon_px", "grid_points"]


def cube_polygon_px(camera, x: float, y: float, theta: float, size_m: float) -> np.ndarray:
    """The cube's bottom face (on the plate) as a densified (K, 2) pixel polygon."""
    c, s, h = np.cos(theta), np.sin(theta), size_m / 2
    corners = [[x + c * a * h - s * b * h, y + s * a * h + c * b * h, 0.0] for a, b in
               ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return camera.project(densify(np.array(corners), 16, closed=True))


def grid_points(card) -> tuple[np.ndarray, np.ndarray]:
    """The commanded grid in visiting order (a serpentine over rows).

    Returns
    -------
    xy_m : (nx * ny, 2) ndarray
        Commanded cube positions on the plate, metres.
    index : (nx * ny, 2) ndarray of int
        ``(ix, iy)`` grid indices of each point.
    """
    cal, ws = card.calibration, card.workspace
    # the whole enclosure floor the rope can lie on, less the cube's half size and a little clearance
    inset = cal.cube_size_m / 2 + 0.003
    b = np.array([[ws.enclosure_x_m[0] + inset, ws.enclosure_x_m[1] - inset],
                  [ws.enclosure_y_m[0] + inset, ws.enclosure_y_m[1] - inset]])
    xs = np.linspace(b[0, 0], b[0, 1], cal.grid_nx)
    ys = np.linspace(b[1, 0], b[1, 1], cal.grid_ny)
    pts, idx = [], []
    for iy, y in enumerate(ys):
        order = range(cal.grid_nx) if iy % 2 == 0 else range(cal.grid_nx - 1, -1, -1)
        for ix in order:
            pts.append((xs[ix], y))
            idx.append((ix, iy))
    return np.array(pts), np.array(idx, dtype=np.int64)


class CalibrationWorkcell(Workcell):
    """One frame per grid point: the cube on the plate, held by the fingers.

    Truth per frame: ``cube/position_m`` (3,) where the cube really is (the
    command plus the card's repeatability noise), ``cube/centroid_px`` (2,) the
    true centroid of its visible bottom face, ``calibration/grid_index`` (2,).
    """

    name = "calibration"

    def __init__(self, card, seed: int, episode_index: int):
        super().__init__(card, seed, episode_index)
        self.rng = episode_rng(seed, episode_index, 0)
        look_rng = episode_rng(seed, episode_index, 1)
        look = sample_appearance(card, look_rng, {"cube": card.calibration.cube_color_rgb})
        self.renderer = Renderer(self.camera, card, look, look_rng)

    def frames(self) -> Iterator[SimFrame]:
        cal, g = self.card.calibration, self.card.gripper
        xy, index = grid_points(self.card)
        noise = self.rng.normal(0.0, cal.position_noise_m, xy.shape) if cal.position_noise_m > 0 else np.zeros_like(xy)
        opening = min(1.0, cal.cube_size_m / g.max_opening_m)
        for k, ((cx, cy), (nx, ny), ij) in enumerate(zip(xy, noise, index)):
            t0 = time.perf_counter()
            x, y = float(cx + nx), float(cy + ny)
            pose = GripperState(x, y, 0.0, 0.0, opening)
            r = self.renderer
            img = r.new_frame()
            draw_fingers(r, img, x, y, 0.0, 0.0, opening)
            face = cube_polygon_px(self.camera, x, y, 0.0, cal.cube_size_m)
            r.fill_polygons_px(img, [face], r.look.colours_bgr["cube"])
            r.finish(img, k)
            centroid = polygon_centroid(face)
            command = GripperCommand(float(cx), float(cy), 0.0, 0.0, opening, k, "calibrate")
            sim = {"cube/position_m": np.array([x, y, 0.0]), "cube/centroid_px": centroid,
                   "calibration/grid_index": ij}
            self._clock("render", t0)
            yield SimFrame(img, pose, command, sim, {"cube/centroid_px": centroid[None, :]})
