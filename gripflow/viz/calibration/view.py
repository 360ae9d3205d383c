"""Calibration episodes in the viewer: where the cube truly is, in the image and on the plate."""

from __future__ import annotations

import numpy as np

from gripflow.viz.layer import ViewLayer
from gripflow.viz.rerun_columns import send_points

__all__ = ["CalibrationView"]

_RED = [255, 60, 60]


class CalibrationView(ViewLayer):
    """``image/cube`` (the true centroid of the cube's bottom face, px) and ``world/cube`` (mm)."""

    kind = "calibration"

    def episode(self, rr, rec, t, sims, camera) -> list[str]:
        if not sims or "cube/centroid_px" not in sims[0]:
            return []
        px = np.array([s.get("cube/centroid_px", [np.nan, np.nan]) for s in sims], np.float64)[:, None]
        m = np.array([s.get("cube/position_m", [np.nan] * 3)[:2] for s in sims], np.float64)[:, None] * 1000
        send_points(rr, rec, "image/cube", t, px, radius=4.0, colours=_RED)
        send_points(rr, rec, "world/cube", t, m, radius=2.0, colours=_RED)
        return ["image/cube", "world/cube"]
