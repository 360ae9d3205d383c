"""The camera model: pinhole intrinsics, plumb-bob distortion, a position and a rotation.

The base camera looks straight up through the plate with no rotation: its axes are
aligned with the workspace, image ``u`` (column) growing with world ``x``, image ``v``
(row) with world ``y``, and the optical axis along world ``+z``. Any other camera (a top
camera, an overhead depth camera) is that camera turned by ``rotation_rpy_rad``: roll
about x, then pitch about y, then yaw about z (``R = Rz @ Ry @ Rx``, world from camera);
``(pi, 0, 0)`` looks straight down with ``v`` growing towards world ``-y``.
Projection and depth are pure functions of arrays, the same ones the renderer, the
ground truth and the labellers use.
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
    rotation_rpy_rad : tuple of 3 float
        Roll, pitch, yaw of the camera's axes in the world (zeros: the base camera's).
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    distortion: tuple[float, float, float, float, float]
    position_m: tuple[float, float, float]
    rotation_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_spec(cls, spec: CameraSpec) -> "CameraModel":
        """The camera a card's camera table (``[camera]``, ``[top_camera]``, ``[depth_camera]``) describes."""
        return cls(spec.width_px, spec.height_px, spec.fx_px, spec.fy_px, spec.cx_px, spec.cy_px,
                   tuple(spec.distortion), tuple(spec.position_m), tuple(spec.rotation_rpy_rad or (0.0, 0.0, 0.0)))

    @property
    def rotated(self) -> bool:
        """Whether the camera is turned from the base camera's axes."""
        return any(a != 0.0 for a in self.rotation_rpy_rad)

    @property
    def R(self) -> np.ndarray:
        """(3, 3) rotation, world from camera (columns: the camera's x, y and optical axes in the world)."""
        r, p, y = self.rotation_rpy_rad
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        return rz @ ry @ rx

    def to_camera(self, points_m: np.ndarray) -> np.ndarray:
        """World points (..., 3) (or (..., 2) on the plate) in the camera's frame, metres."""
        pts = np.asarray(points_m, dtype=np.float64)
        if pts.shape[-1] == 2:
            pts = np.concatenate([pts, np.zeros(pts.shape[:-1] + (1,))], axis=-1)
        rel = pts - np.asarray(self.position_m)
        return rel @ self.R if self.rotated else rel  # R.T @ rel, row by row

    def depth_m(self, points_m: np.ndarray) -> np.ndarray:
        """(...,) depth of world points along the optical axis, metres (what a depth camera measures)."""
        return self.to_camera(points_m)[..., 2]

    def rays(self, px: np.ndarray) -> np.ndarray:
        """(..., 3) world directions of the rays through pixels (..., 2), scaled to unit depth."""
        import cv2

        uv = np.asarray(px, np.float64)
        flat = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, np.asarray(self.distortion, np.float64))
        d = np.concatenate([flat.reshape(-1, 2), np.ones((flat.shape[0], 1))], axis=1)
        d = d @ self.R.T if self.rotated else d
        return d.reshape(uv.shape[:-1] + (3,))

    def unproject(self, px: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """World points (..., 3) seen at pixels (..., 2) at depths (...,) along the optical axis."""
        return np.asarray(self.position_m) + self.rays(px) * np.asarray(depth_m, np.float64)[..., None]

    def plane_depth_m(self, z_m: float = 0.0) -> np.ndarray:
        """(H, W) depth of the horizontal plane ``z = z_m`` (the plate's top face by default) at every
        pixel's centre, metres; NaN where a ray never meets it."""
        v, u = np.mgrid[0:self.height_px, 0:self.width_px].astype(np.float64)
        rays = self.rays(np.stack([u, v], axis=-1))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (z_m - self.position_m[2]) / rays[..., 2]
        return np.where(np.isfinite(t) & (t > 0), t, np.nan)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict:
        """Plain data for metadata records (a turned camera's with its rotation)."""
        d = {"width_px": self.width_px, "height_px": self.height_px, "fx_px": self.fx_px, "fy_px": self.fy_px,
             "cx_px": self.cx_px, "cy_px": self.cy_px, "distortion": list(self.distortion),
             "position_m": list(self.position_m), "model": "plumb_bob", "axes": "u=+x, v=+y, optical axis=+z"}
        if self.rotated:
            d["rotation_rpy_rad"] = list(self.rotation_rpy_rad)
            d["axes"] = "u, v, optical axis = R @ (+x, +y, +z), R = Rz(yaw) Ry(pitch) Rx(roll)"
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CameraModel":
        """Inverse of :meth:`to_dict`."""
        return cls(int(d["width_px"]), int(d["height_px"]), float(d["fx_px"]), float(d["fy_px"]),
                   float(d["cx_px"]), float(d["cy_px"]), tuple(d["distortion"]), tuple(d["position_m"]),
                   tuple(float(a) for a in d.get("rotation_rpy_rad", (0.0, 0.0, 0.0))))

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
        rel = self.to_camera(points_m)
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
