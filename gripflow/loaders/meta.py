"""What a gripflow-made dataset knows about its units: the normalisation and the calibration.

Datasets written by ``gripflow label`` hold ``meta/gripflow.json`` (provenance,
the enclosure the coordinates are normalised over) and ``meta/calibration.json``
(a copy of the calibration). Other LeRobot datasets have neither; then only
normalised units are available.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.calibration_file import read_calibration
from gripflow.datasets.side_files import read_normaliser, read_provenance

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
    provenance = read_provenance(root) or {}
    norm = read_normaliser(root, provenance)
    if norm is None:
        return DatasetUnits(None, None, None)
    calibration = None
    copy = (provenance.get("calibration") or {}).get("copy")
    if isinstance(copy, str) and (root / copy).exists():
        calibration = read_calibration(root / copy)
    return DatasetUnits(norm[0], norm[1], calibration)
