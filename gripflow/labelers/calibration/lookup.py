"""Pixel ↔ world lookup-table calibration from red-cube grid runs.

World→pixel interpolates over the regular grid of commanded positions; pixel→world
interpolates over the scattered cube centroids (piecewise linear on their
Delaunay triangulation). Neither extrapolates: points outside the calibrated
region give NaN, and every lookup says how many did. A homography fitted to the
same points is kept beside the tables, to show what lens distortion costs it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.calibration_file import MIN_POINTS, CalibrationGrid, read_calibration, write_calibration
from gripflow.errors import CalibrationError
from gripflow.labelers.calibration.lookup_kernel import table_bilinear

__all__ = ["Calibration", "CalibrationError", "Lookup", "build_calibration", "load_calibration"]

_TABLE_STEP_PX = 2.0  # pixel→world table spacing
_LOO_SAMPLE = 150


@dataclass(frozen=True)
class Lookup:
    """Looked-up points, (N, 2), NaN where outside the calibrated region, and how many were."""

    values: np.ndarray
    n_outside: int
    n_extrapolated: int = 0  # points past the calibrated region given a local affine answer (asked for)

    def __array__(self, dtype=None, copy=None):
        return self.values if dtype is None else self.values.astype(dtype)


@dataclass(frozen=True)
class Calibration(CalibrationGrid):
    """A pixel ↔ world calibration of the base camera (plate plane, metres): the file's grid
    (:class:`gripflow.datasets.calibration_file.CalibrationGrid`) with lookups both ways.
    """

    @property
    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """The accepted pairs: pixel (M, 2) and world (M, 2), read-only (computed once: every lookup that
        reaches past the calibrated region reads them)."""
        cached = self.__dict__.get("_points")
        if cached is None:
            gx, gy = np.meshgrid(self.grid_x_m, self.grid_y_m)
            world = np.stack([gx, gy], axis=-1).reshape(-1, 2)
            px = self.grid_px.reshape(-1, 2)
            ok = np.all(np.isfinite(px), axis=1)
            cached = (px[ok], world[ok])
            for a in cached:
                a.flags.writeable = False
            object.__setattr__(self, "_points", cached)
        return cached

    # -- lookups -----------------------------------------------------------------------------
    def pixel_to_world(self, uv: np.ndarray, *, extrapolate_px: float = 0.0) -> Lookup:
        """World (x, y) in metres of pixels (N, 2) = (u, v); NaN outside the calibrated region.

        With ``extrapolate_px`` > 0, a point outside the region but within that many
        pixels of its nearest calibration point gets a local quadratic answer fitted
        to the nearest points, and ``n_extrapolated`` counts them: never silent, never far.
        """
        q = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        values, n_out = self._p2w_table(q)
        n_ext = 0
        if extrapolate_px > 0 and n_out:
            px, world = self.points
            values, n_ext = _extrapolate(q, values, px, world, extrapolate_px, self._tree())
            n_out = int(np.any(~np.isfinite(values), axis=1).sum())
        return Lookup(values, n_out, n_ext)

    def _p2w_table(self, q: np.ndarray) -> tuple[np.ndarray, int]:
        """Pixel→world through a 2 px table of the triangulation's answers (bilinear between them).

        Sampling the piecewise-linear map on a 2 px grid changes its answer by about 0.01 mm
        at most (the calibration's own error is ten times that); points whose four table corners
        are not all calibrated go through the triangulation itself, so the region's edge stays exact.
        """
        table = self.__dict__.get("_p2w_grid")
        if table is None:
            px, _ = self.points
            u0, v0 = np.floor(px.min(axis=0)).astype(int)
            u1, v1 = np.ceil(px.max(axis=0)).astype(int)
            uu, vv = np.meshgrid(np.arange(u0, u1 + _TABLE_STEP_PX, _TABLE_STEP_PX, dtype=np.float64),
                                 np.arange(v0, v1 + _TABLE_STEP_PX, _TABLE_STEP_PX, dtype=np.float64))
            grid, _ = _query(self._p2w(), np.column_stack([uu.ravel(), vv.ravel()]))
            table = (u0, v0, grid.reshape(uu.shape + (2,)))
            object.__setattr__(self, "_p2w_grid", table)
        u0, v0, grid = table
        finite = np.isfinite(q).all(axis=1)
        out = table_bilinear(grid, float(u0), float(v0), float(_TABLE_STEP_PX), np.ascontiguousarray(q))
        exact = np.flatnonzero(finite & ~np.isfinite(out).all(axis=1))
        if len(exact):
            out[exact], _ = _query(self._p2w(), q[exact])
        return out, int(np.any(~np.isfinite(out), axis=1).sum())

    def _tree(self):
        cached = self.__dict__.get("_kdtree")
        if cached is None:
            from scipy.spatial import cKDTree

            cached = cKDTree(self.points[0])
            object.__setattr__(self, "_kdtree", cached)
        return cached

    @property
    def spacing_px(self) -> float:
        """Median distance from a calibration point to its nearest neighbour, pixels."""
        cached = self.__dict__.get("_spacing_px")
        if cached is None:
            px, _ = self.points
            d, _ = self._tree().query(px, k=2)
            cached = float(np.median(d[:, 1]))
            object.__setattr__(self, "_spacing_px", cached)
        return cached

    def world_to_pixel(self, xy: np.ndarray) -> Lookup:
        """Pixels (u, v) of world points (N, 2) in metres; NaN outside the calibrated grid."""
        values = self.grid_to_pixel(xy)
        return Lookup(values, int(np.any(~np.isfinite(values), axis=1).sum()))

    def homography_pixel_to_world(self, uv: np.ndarray) -> np.ndarray:
        """The homography's answer, for comparison (it extrapolates everywhere)."""
        q = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        h = np.column_stack([q, np.ones(len(q))]) @ self.homography.T
        return h[:, :2] / h[:, 2:]

    def _p2w(self):
        cached = self.__dict__.get("_p2w_interp")
        if cached is None:
            px, world = self.points
            cached = _linear(px, world)
            object.__setattr__(self, "_p2w_interp", cached)
        return cached

    def save(self, path: str | Path) -> Path:
        """Write as a calibration file (exact floats; NaN as null)."""
        return write_calibration(path, self)


def _linear(points: np.ndarray, values: np.ndarray):
    """Piecewise-linear interpolation on a joggled Delaunay triangulation.

    Grid-like points are co-circular everywhere; on such a degenerate
    triangulation Qhull's point location can walk in circles forever. Joggling
    ("QJ", input moved by ~1e-11 of its range) removes the degeneracy.
    """
    from scipy.interpolate import LinearNDInterpolator
    from scipy.spatial import Delaunay

    return LinearNDInterpolator(Delaunay(points, qhull_options="QJ"), values, fill_value=np.nan)


def _query(interp, q: np.ndarray) -> tuple[np.ndarray, int]:
    """Interpolate at the finite rows of ``q`` only: Qhull's point location can spin forever on NaN."""
    out = np.full((len(q), 2), np.nan)
    finite = np.all(np.isfinite(q), axis=1)
    if finite.any():
        out[finite] = interp(q[finite])
    return out, int(np.any(~np.isfinite(out), axis=1).sum())


def _extrapolate(q: np.ndarray, values: np.ndarray, px: np.ndarray, world: np.ndarray, reach_px: float,
                 tree, k: int = 12) -> tuple[np.ndarray, int]:
    """Fill the NaN rows of ``values`` whose query lies within ``reach_px`` of a calibration point by a
    least-squares quadratic map of the ``k`` nearest points (the lens is smooth over a cell or two)."""
    missing = np.flatnonzero(~np.isfinite(values).all(axis=1) & np.isfinite(q).all(axis=1))
    if not len(missing):
        return values, 0
    d, idx = tree.query(q[missing], k=min(k, len(px)))
    d, idx = np.atleast_2d(d), np.atleast_2d(idx)
    near = d[:, 0] <= reach_px
    rows, idx = missing[near], idx[near]
    out = values.copy()
    if not len(rows):
        return out, 0
    # one least-squares quadratic per point, all at once: normalise the neighbours, then solve
    # the stacked 6x6 normal equations (the neighbours of a grid point are never collinear)
    nb = px[idx]  # (P, k, 2)
    centre = nb.mean(axis=1, keepdims=True)
    scale = np.maximum(np.abs(nb - centre).max(axis=(1, 2), keepdims=True), 1e-9)
    u, v = np.moveaxis((nb - centre) / scale, -1, 0)
    a = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)  # (P, k, 6)
    ata = a.transpose(0, 2, 1) @ a
    atb = a.transpose(0, 2, 1) @ world[idx]  # (P, 6, 2)
    coef = np.linalg.solve(ata + 1e-12 * np.eye(6), atb)
    qu, qv = np.moveaxis((q[rows][:, None, :] - centre) / scale, -1, 0)
    basis = np.stack([np.ones_like(qu), qu, qv, qu * qu, qu * qv, qv * qv], axis=-1)  # (P, 1, 6)
    out[rows] = (basis @ coef)[:, 0, :]
    return out, int(len(rows))


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file written by :meth:`Calibration.save`, checking every array.

    Raises
    ------
    CalibrationError
        Naming the file and listing every problem: format, shapes, order and finiteness of the grid.
    """
    return read_calibration(path, Calibration)


def build_calibration(commanded_m: np.ndarray, centroids_px: np.ndarray, *, rejected=(), source: str = "") -> Calibration:
    """Build the lookup tables from commanded grid positions and found centroids.

    Parameters
    ----------
    commanded_m : (N, 2) array
        Commanded cube positions, on a regular grid (any order).
    centroids_px : (N, 2) array
        The cube centroid found at each, NaN where the frame was rejected.
    rejected : sequence of (int, str)
        Recorded for the file: frame index and reason of each rejection.

    Raises
    ------
    CalibrationError
        When fewer than ``MIN_POINTS`` points were accepted.
    """
    cmd = np.asarray(commanded_m, dtype=np.float64)
    px = np.asarray(centroids_px, dtype=np.float64)
    ok = np.all(np.isfinite(px), axis=1)
    if ok.sum() < MIN_POINTS:
        raise CalibrationError(f"{source or 'calibration'}: only {int(ok.sum())} of {len(px)} calibration points "
                               f"were accepted, at least {MIN_POINTS} are needed; record a denser or cleaner grid")
    xs = np.unique(np.round(cmd[:, 0], 9))
    ys = np.unique(np.round(cmd[:, 1], 9))
    grid = np.full((len(ys), len(xs), 2), np.nan)
    ix = np.searchsorted(xs, np.round(cmd[:, 0], 9))
    iy = np.searchsorted(ys, np.round(cmd[:, 1], 9))
    grid[iy, ix] = px
    import cv2

    hom, _ = cv2.findHomography(px[ok], cmd[ok], 0)
    calib = Calibration(xs, ys, grid, hom, {}, tuple(rejected), source)
    object.__setattr__(calib, "residuals", _residuals(calib, px[ok], cmd[ok], len(px)))
    return calib


def _residuals(calib: Calibration, px: np.ndarray, world: np.ndarray, n_frames: int) -> dict:
    """Leave-one-out errors of both tables on a sample of points, the homography's fit, coverage."""
    rng = np.random.default_rng(0)
    sample = rng.choice(len(px), size=min(_LOO_SAMPLE, len(px)), replace=False)
    mm, pix = [], []
    for i in sample:
        keep = np.ones(len(px), bool)
        keep[i] = False
        w = _linear(px[keep], world[keep])(px[i:i + 1])[0]
        p = _linear(world[keep], px[keep])(world[i:i + 1])[0]
        if np.all(np.isfinite(w)):
            mm.append(np.linalg.norm(w - world[i]) * 1e3)
        if np.all(np.isfinite(p)):
            pix.append(np.linalg.norm(p - px[i]))
    hom_mm = np.linalg.norm(calib.homography_pixel_to_world(px) - world, axis=1) * 1e3
    from scipy.spatial import ConvexHull

    hull_px = ConvexHull(px).volume if len(px) >= 3 else 0.0
    rms = lambda a: float(np.sqrt(np.mean(np.square(a)))) if len(a) else float("nan")  # noqa: E731
    return {"points": int(len(px)), "frames": int(n_frames), "accepted_share": float(len(px) / max(n_frames, 1)),
            "loo_points": int(len(mm)), "loo_mm_rms": rms(mm), "loo_mm_max": float(max(mm, default=np.nan)),
            "loo_px_rms": rms(pix), "loo_px_max": float(max(pix, default=np.nan)),
            "homography_mm_rms": rms(hom_mm), "homography_mm_max": float(hom_mm.max()),
            "hull_area_px": float(hull_px)}
