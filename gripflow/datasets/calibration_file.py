"""The calibration file: a red-cube grid's commanded positions and the cube centroid found at each.

A JSON object of format ``gripflow.calibration/1``::

    grid_x_m, grid_y_m   the commanded grid's coordinates, strictly increasing (metres)
    grid_px              (len(grid_y_m), len(grid_x_m)) rows of [u, v] pixels, null where rejected
    homography           3 x 3 least-squares pixel -> world homography of the same points
    residuals            leave-one-out errors and coverage (an object)
    rejected             [frame, reason] of every calibration frame left out
    source               what it was made from

Written by :func:`write_calibration` with exact floats, read back by :func:`read_calibration`, which
checks every array and names every problem at once. The lookups that need a triangulation live
with the labeller (:class:`gripflow.labelers.calibration.Calibration`); world to pixel over the regular
grid is plain bilinear interpolation and lives here, so loaders can map units without the labeller.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gripflow.errors import CalibrationError

__all__ = ["FORMAT", "MIN_POINTS", "CalibrationGrid", "read_calibration", "write_calibration"]

FORMAT = "gripflow.calibration/1"
MIN_POINTS = 12  # accepted grid points a calibration needs


@dataclass(frozen=True)
class CalibrationGrid:
    """What a calibration file holds.

    Attributes
    ----------
    grid_x_m : (nx,) ndarray
    grid_y_m : (ny,) ndarray
        The commanded grid's coordinates, metres, increasing.
    grid_px : (ny, nx, 2) ndarray
        The cube centroid at each grid point, NaN where it was rejected.
    homography : (3, 3) ndarray
        Least-squares pixel → world homography of the same points.
    residuals : dict
        Leave-one-out errors and coverage.
    rejected : tuple of (int, str)
        Frame index and reason of every calibration frame left out.
    source : str
    """

    grid_x_m: np.ndarray
    grid_y_m: np.ndarray
    grid_px: np.ndarray
    homography: np.ndarray
    residuals: dict = field(default_factory=dict)
    rejected: tuple = ()
    source: str = ""

    def grid_to_pixel(self, xy_m: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) of world points (N, 2) in metres, bilinear over the grid; NaN outside it."""
        cached = self.__dict__.get("_w2p_interp")
        if cached is None:
            from scipy.interpolate import RegularGridInterpolator

            cached = RegularGridInterpolator((self.grid_y_m, self.grid_x_m), self.grid_px, bounds_error=False,
                                             fill_value=np.nan)
            object.__setattr__(self, "_w2p_interp", cached)
        q = np.atleast_2d(np.asarray(xy_m, dtype=np.float64))
        out = np.full((len(q), 2), np.nan)
        finite = np.all(np.isfinite(q), axis=1)
        if finite.any():
            out[finite] = cached(q[finite][:, ::-1])  # the table is indexed (y, x)
        return out


def write_calibration(path: str | Path, grid: CalibrationGrid) -> Path:
    """Write ``grid`` as a calibration file (exact floats; NaN points as null)."""
    d = {"format": FORMAT, "source": grid.source, "grid_x_m": np.asarray(grid.grid_x_m).tolist(),
         "grid_y_m": np.asarray(grid.grid_y_m).tolist(),
         "grid_px": [[None if not np.isfinite(p).all() else p.tolist() for p in row] for row in grid.grid_px],
         "homography": np.asarray(grid.homography).tolist(), "residuals": grid.residuals,
         "rejected": [list(r) for r in grid.rejected]}
    path = Path(path)
    path.write_text(json.dumps(d, indent=1))
    return path


def read_calibration(path: str | Path, cls: type = CalibrationGrid):
    """Read a calibration file, checking every array; returns a ``cls`` (a :class:`CalibrationGrid`).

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
    problems, arrays = _problems(d)
    if problems:
        raise CalibrationError(f"{path}: not a usable gripflow calibration file: {'; '.join(problems)}; "
                               "make one with `gripflow calibrate`")
    gx, gy, px, hom = arrays
    return cls(gx, gy, px, hom, d.get("residuals", {}), tuple(tuple(r) for r in d.get("rejected", [])),
               d.get("source", ""))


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


def _problems(d) -> tuple[list[str], tuple]:
    """Every problem of a parsed calibration file, and its arrays (grid_x, grid_y, grid_px, homography)."""
    if not isinstance(d, dict):
        return ["the file is not a JSON object"], ()
    if d.get("format") != FORMAT:
        return [f"format is {d.get('format')!r}, expected {FORMAT!r}"], ()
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
