"""What a gripflow-made dataset knows about its units: the normalisation and the calibration.

Datasets written by ``gripflow label`` hold ``meta/gripflow.json`` (provenance,
the enclosure the coordinates are normalised over) and ``meta/calibration.json``
(a copy of the calibration). Other LeRobot datasets have neither; then only
normalised units are available.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.calibration_file import read_calibration
from gripflow.datasets.lerobot_reader import DatasetError

__all__ = ["DatasetUnits", "dataset_units"]


@dataclass(frozen=True)
class DatasetUnits:
    """Maps normalised plate coordinates to metres and (through the calibration) to pixels.

    Attributes
    ----------
    x_m, y_m : (low, high) metres the normalised [0, 1] range spans, or None when unknown.
    calibration : CalibrationGrid, or None
        The dataset's copy of its calibration (``meta/calibration.json``).
    """

    x_m: tuple[float, float] | None
    y_m: tuple[float, float] | None
    calibration: object | None

    @property
    def scale_m(self) -> tuple[float, float]:
        """Metres per normalised unit along x and y ((1, 1) when unknown)."""
        if self.x_m is None:
            return (1.0, 1.0)
        return (self.x_m[1] - self.x_m[0], self.y_m[1] - self.y_m[0])

    def to_m(self, xy: np.ndarray) -> np.ndarray | None:
        """(..., 2) normalised → metres on the plate, or None when the dataset does not say."""
        if self.x_m is None:
            return None
        xy = np.asarray(xy, np.float64)
        return np.stack([self.x_m[0] + xy[..., 0] * self.scale_m[0], self.y_m[0] + xy[..., 1] * self.scale_m[1]], -1)

    def to_px(self, xy: np.ndarray) -> np.ndarray | None:
        """(..., 2) normalised → image pixels (u, v) through the calibration (NaN outside it), or None."""
        m = self.to_m(xy)
        if m is None or self.calibration is None:
            return None
        flat = m.reshape(-1, 2)
        px = self.calibration.grid_to_pixel(flat)
        return px.reshape(m.shape)


def dataset_units(root: str | Path) -> DatasetUnits:
    """The units of a dataset (all None for datasets gripflow did not write)."""
    root = Path(root)
    meta = root / "meta" / "gripflow.json"
    if not meta.exists():
        return DatasetUnits(None, None, None)
    try:
        d = json.loads(meta.read_text())
    except ValueError as exc:
        raise DatasetError(f"{meta}: not valid JSON ({exc})") from None
    norm = d.get("normaliser") or {}
    x_m = tuple(norm["x_m"]) if "x_m" in norm else None
    y_m = tuple(norm["y_m"]) if "y_m" in norm else None
    calibration = None
    copy = (d.get("calibration") or {}).get("copy")
    if copy and (root / copy).exists():
        calibration = read_calibration(root / copy)
    return DatasetUnits(x_m, y_m, calibration if x_m is not None else None)
