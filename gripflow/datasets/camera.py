"""The base camera model: pinhole intrinsics, plumb-bob distortion, a pose under the plate.

The camera looks straight up through the plate. Its axes are aligned with the
workspace: image ``u`` (column) grows with world ``x``, image ``v`` (row) grows
with world ``y``, and the optical axis is world ``+z``. Projection is a pure
function of arrays, the same one the renderer, the ground truth and the
labellers use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripflow.datasets.card_specs import CameraSpec

__all__ = ["CameraModel"]


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics, distortion and position of the base camera.

    Attributes
    ----------
    width_px, height_px : int
        Image size.
    fx_px, fy_px, cx_px, cy_px : float
        Pinhole intrinsics.
    distortion : tuple of 5 float
        OpenCV plumb-bob coefficients ``(k1, k2, p1, p2, k3)``.
    position_m : tuple of 3 float
        The optical centre in world coordinates (``z < 0``: under the plate).
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    distortion: tuple[float, float, float, float, float]
    position_m: tuple[float, float, float]

    @classmethod
    def from_spec(cls, spec: CameraSpec) -> "CameraModel":
        """The camera a card's ``[camera]`` table describes."""
        return cls(spec.width_px, spec.height_px, spec.fx_px, spec.fy_px, spec.cx_px, spec.cy_px,
                   tuple(spec.distortion), tuple(spec.position_m))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict:
        """Plain data for metadata records."""
        return {"width_px": self.width_px, "height_px": self.height_px, "fx_px": self.fx_px, "fy_px": self.fy_px,
                "cx_px": self.cx_px, "cy_px": self.cy_px, "distortion": list(self.distortion),
                "position_m": list(self.position_m), "model": "plumb_bob", "axes": "u=+x, v=+y, optical axis=+z"}

    @classmethod
    def from_dict(cls, d: dict) -> "CameraModel":
        """Inverse of :meth:`to_dict`."""
        return cls(int(d["width_px"]), int(d["height_px"]), float(d["fx_px"]), float(d["fy_px"]),
                   float(d["cx_px"]), float(d["cy_px"]), tuple(d["distortion"]), tuple(d["position_m"]))

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Project world points into the (distorted) image.

        Parameters
        ----------
        points_m : (..., 3) or (..., 2) array_like
            World points in metres; 2-D points lie on the plate (``z = 0``).

        Returns
        -------
        (..., 2) ndarray of float64
            Pixel coordinates ``(u, v)`` = (column, row), sub-pixel.

        Examples
        --------
        >>> cam = CameraModel(640, 480, 460.0, 460.0, 320.0, 240.0, (0, 0, 0, 0, 0), (0.1, 0.1, -0.2))
        >>> cam.project([[0.1, 0.1, 0.0]]).tolist()
        [[320.0, 240.0]]
        """
        pts = np.asarray(points_m, dtype=np.float64)
        if pts.shape[-1] == 2:
            pts = np.concatenate([pts, np.zeros(pts.shape[:-1] + (1,))], axis=-1)
        rel = pts - np.asarray(self.position_m)
        x = rel[..., 0] / rel[..., 2]
        y = rel[..., 1] / rel[..., 2]
        xd, yd = self._distort(x, y)
        return np.stack([self.fx_px * xd + self.cx_px, self.fy_px * yd + self.cy_px], axis=-1)

    def _distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k1, k2, p1, p2, k3 = self.distortion
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return xd, yd

    def px_per_m(self, points_m: np.ndarray) -> np.ndarray:
        """Local image scale at world points, pixels per metre (mean of both axes).

        Parameters
        ----------
        points_m : (N, 3) array_like

        Returns
        -------
        (N,) ndarray
        """
        pts = np.asarray(points_m, dtype=np.float64)
        h = 1e-4
        du = self.project(pts + [h, 0, 0]) - self.project(pts - [h, 0, 0])
        dv = self.project(pts + [0, h, 0]) - self.project(pts - [0, h, 0])
        return (np.linalg.norm(du, axis=-1) + np.linalg.norm(dv, axis=-1)) / (4 * h)
