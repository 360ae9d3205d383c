"""Pixel ↔ world lookup-table calibration from red-cube grid runs.

World→pixel interpolates over the regular grid of commanded positions; pixel→world
interpolates over the scattered cube centroids (piecewise linear on their
Delaunay triangulation). Neither extrapolates: points outside the calibrated
region give NaN, and every lookup says how many did. A homography fitted to the
same points is kept beside the tables, to show what lens distortion costs it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gripflow.errors import CalibrationError
from gripflow.labelers.kernels import table_bilinear

__all__ = ["Calibration", "CalibrationError", "Lookup", "build_calibration", "load_calibration"]

MIN_POINTS = 12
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
class Calibration:
    """A pixel ↔ world calibration of the base camera (plate plane, metres).

    Attributes
    ----------
    grid_x_m : (nx,) ndarray
    grid_y_m : (ny,) ndarray
        The commanded grid's coordinates.
    grid_px : (ny, nx, 2) ndarray
        The cube centroid at each grid point, NaN where it was rejected.
    residuals : dict
        Leave-one-out errors (``loo_px_rms``, ``loo_px_max``, ``loo_mm_rms``,
        ``loo_mm_max``), the homography's (``homography_mm_rms``), coverage.
    homography : (3, 3) ndarray
        Least-squares pixel → world homography of the same points.
    rejected : list of (int, str)
        Frame index and reason of every calibration frame left out.
    """

    grid_x_m: np.ndarray
    grid_y_m: np.ndarray
    grid_px: np.ndarray
    homography: np.ndarray
    residuals: dict = field(default_factory=dict)
    rejected: tuple = ()
    source: str = ""

    @property
    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """The accepted pairs: pixel (M, 2) and world (M, 2)."""
        gx, gy = np.meshgrid(self.grid_x_m, self.grid_y_m)
        world = np.stack([gx, gy], axis=-1).reshape(-1, 2)
        px = self.grid_px.reshape(-1, 2)
        ok = np.all(np.isfinite(px), axis=1)
        return px[ok], world[ok]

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
        q = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        return Lookup(*_query(self._w2p(), q[:, ::-1]))  # the table is indexed (y, x)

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

    def _w2p(self):
        cached = self.__dict__.get("_w2p_interp")
        if cached is None:
            from scipy.interpolate import RegularGridInterpolator

            cached = RegularGridInterpolator((self.grid_y_m, self.grid_x_m), self.grid_px, bounds_error=False,
                                             fill_value=np.nan)
            object.__setattr__(self, "_w2p_interp", cached)
        return cached

    # -- files -------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write as JSON (exact floats; NaN as null)."""
        d = {"format": "gripflow.calibration/1", "source": self.source, "grid_x_m": self.grid_x_m.tolist(),
             "grid_y_m": self.grid_y_m.tolist(),
             "grid_px": [[None if not np.isfinite(p).all() else p.tolist() for p in row] for row in self.grid_px],
             "homography": self.homography.tolist(), "residuals": self.residuals,
             "rejected": [list(r) for r in self.rejected]}
        path = Path(path)
        path.write_text(json.dumps(d, indent=1))
        return path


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


def _numbers(value, name: str, problems: list[str], *, ndim: int) -> np.ndarray | None:
    """``value`` as a float array of ``ndim`` dimensions (None entries as NaN), or None with a problem noted."""
    try:
        if ndim == 3:  # grid_px: rows of [u, v] or null
            value = [[[np.nan, np.nan] if p is None else p for p in row] for row in value]
        if isinstance(value, (str, bytes, dict)) or value is None:
            raise TypeError
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        problems.append(f"{name}: expected {'a list' if ndim == 1 else 'nested lists'} of numbers")
        return None
    if a.ndim != ndim:
        problems.append(f"{name}: expected {ndim} dimension{'s' if ndim > 1 else ''}, got shape {a.shape}")
        return None
    return a


def _check_file(d) -> tuple[list[str], tuple]:
    """Every problem of a parsed calibration file, and its arrays (grid_x, grid_y, grid_px, homography)."""
    if not isinstance(d, dict):
        return ["the file is not a JSON object"], ()
    if d.get("format") != "gripflow.calibration/1":
        return [f"format is {d.get('format')!r}, expected 'gripflow.calibration/1'"], ()
    problems: list[str] = []
    missing = [k for k in ("grid_x_m", "grid_y_m", "grid_px", "homography") if k not in d]
    if missing:
        return [f"{k}: missing" for k in missing], ()
    gx = _numbers(d["grid_x_m"], "grid_x_m", problems, ndim=1)
    gy = _numbers(d["grid_y_m"], "grid_y_m", problems, ndim=1)
    for name, g in (("grid_x_m", gx), ("grid_y_m", gy)):
        if g is None:
            continue
        if len(g) < 2 or not np.isfinite(g).all():
            problems.append(f"{name}: needs at least 2 finite coordinates")
        elif not np.all(np.diff(g) > 0):
            problems.append(f"{name}: coordinates must increase strictly (the grid is reversed or repeated)")
    px = _numbers(d["grid_px"], "grid_px", problems, ndim=3)
    if px is not None and gx is not None and gy is not None and px.shape != (len(gy), len(gx), 2):
        problems.append(f"grid_px: shape {px.shape}, expected (len(grid_y_m), len(grid_x_m), 2) = "
                        f"({len(gy)}, {len(gx)}, 2)")
    elif px is not None:
        if np.isinf(px).any():
            problems.append("grid_px: holds infinite pixel coordinates (a rejected point is null)")
        ok = np.isfinite(px).all(axis=-1)
        if (np.isnan(px).any(axis=-1) & ~np.isnan(px).all(axis=-1)).any():
            problems.append("grid_px: a point with one coordinate missing (a rejected point is null)")
        if ok.sum() < MIN_POINTS:
            problems.append(f"grid_px: {int(ok.sum())} accepted points, at least {MIN_POINTS} are needed")
    hom = _numbers(d["homography"], "homography", problems, ndim=2)
    if hom is not None and (hom.shape != (3, 3) or not np.isfinite(hom).all()):
        problems.append(f"homography: expected a 3 x 3 matrix of finite numbers, got shape {hom.shape}")
    if not isinstance(d.get("residuals", {}), dict):
        problems.append("residuals: expected an object")
    rejected = d.get("rejected", [])
    if not isinstance(rejected, list) or not all(isinstance(r, list) for r in rejected):
        problems.append("rejected: expected a list of [frame, reason] pairs")
    if not isinstance(d.get("source", ""), str):
        problems.append("source: expected a string")
    return problems, (gx, gy, px, hom)


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file written by :meth:`Calibration.save`, checking every array.

    Raises
    ------
    CalibrationError
        Naming the file and listing every problem: format, shapes, order and finiteness of the grid.
    """
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except IsADirectoryError:
        raise CalibrationError(f"{path}: is a directory; give the calibration file from `gripflow calibrate`") from None
    except OSError as exc:
        raise CalibrationError(f"{path}: cannot read calibration ({exc.strerror or exc})") from None
    except (ValueError, RecursionError) as exc:
        raise CalibrationError(f"{path}: not a gripflow calibration file (not JSON: {exc}); make one with "
                               "`gripflow calibrate`") from None
    problems, arrays = _check_file(d)
    if problems:
        raise CalibrationError(f"{path}: not a usable gripflow calibration file: {'; '.join(problems)}; "
                               "make one with `gripflow calibrate`")
    gx, gy, px, hom = arrays
    return Calibration(gx, gy, px, hom, d.get("residuals", {}), tuple(tuple(r) for r in d.get("rejected", [])),
                       d.get("source", ""))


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
