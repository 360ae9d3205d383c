"""Rope nodes from image pixels to the plate, through a lookup-table calibration (pure functions)."""

from __future__ import annotations

import numpy as np

from gripflow.labelers.rope.kernels import respace_kernel

__all__ = ["EXTRAPOLATE_CELLS", "lift_to_height", "respace_in_world", "to_world"]


EXTRAPOLATE_CELLS = 2.0  # nodes up to two calibration-grid spacings past the grid still get world coordinates


def to_world(calibration, uv_px: np.ndarray):
    """``calibration.pixel_to_world`` reaching ``EXTRAPOLATE_CELLS`` grid spacings past the calibrated region.

    The cube cannot go as close to a wall as the rope can; this bounded, counted
    reach (``Lookup.n_extrapolated``) keeps a rope lying along a wall labelled.
    """
    return calibration.pixel_to_world(uv_px, extrapolate_px=EXTRAPOLATE_CELLS * calibration.spacing_px)


def lift_to_height(plate_xy_m: np.ndarray, camera_m, height_m: float) -> np.ndarray:
    """Plate points (..., 2) where the camera's rays meet ``z = 0``, moved to where they meet ``z = height_m``.

    The calibration maps pixels onto the plate's face; a rope's axis lies one radius above it, so
    seen from a camera at ``camera_m`` (x, y, z; z < 0, under the plate) each of its points lies
    ``height / |z|`` further out along the ray than the plate point the lookup gives. This is the
    parallax that makes the unlifted nodes measure the rope short by ``h / (h + r)``.

    Examples
    --------
    >>> lift_to_height(np.array([[0.2, 0.1]]), (0.1, 0.1, -0.2), 0.004).round(4).tolist()
    [[0.202, 0.1]]
    """
    xy = np.asarray(plate_xy_m, np.float64)
    cx, cy, cz = (float(v) for v in camera_m)
    if cz >= 0:
        raise ValueError(f"the camera must be under the plate (z < 0) to lift points seen through it, got z = {cz}")
    return xy + (xy - np.array([cx, cy])) * (height_m / -cz)


def respace_in_world(path_px: np.ndarray, n_nodes: int, calibration) -> tuple[np.ndarray, float] | None:
    """Nodes evenly spaced in world arc length (what the rope's physical nodes are), and that length (m).

    The length is the dense path's, not the nodes' polyline's: a curled rope's
    chords between nodes are several per cent shorter than the rope. Where the
    path leaves the calibrated region (against the walls) the local scale of the
    nearest calibrated stretch is carried on; None when no part of the path is calibrated.
    """
    # the local scale changes slowly along the rope: look it up at every 4th point of the dense path
    dense = np.ascontiguousarray(path_px, dtype=np.float64)
    sub = np.arange(0, len(dense), 4)
    if sub[-1] != len(dense) - 1:
        sub = np.r_[sub, len(dense) - 1]
    world = np.ascontiguousarray(to_world(calibration, dense[sub]), dtype=np.float64)
    nodes, length_m, calibrated = respace_kernel(dense, sub, world, n_nodes)
    if not calibrated:
        return None
    return nodes, float(length_m)
