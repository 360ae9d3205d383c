"""Logging whole episodes to Rerun in bulk: one ``send_columns`` call per entity, on the ``frame`` and
``time`` timelines. The pieces every task's view layer draws with; ``rr`` is the ``rerun`` module,
``rec`` the recording stream.
"""

from __future__ import annotations

import numpy as np

__all__ = ["AXIS_M", "axes_points", "order_colours", "send_axes", "send_chain", "send_points", "send_scalars",
           "times"]

TEAL, GOLD = np.array([0, 150, 150]), np.array([240, 190, 20])
AXIS_M = 0.015  # gripper axes drawn 15 mm long


def order_colours(n: int) -> np.ndarray:
    """(n, 3) uint8 colours from teal (node 0, the tip) to gold (node n-1)."""
    f = np.linspace(0.0, 1.0, n)[:, None]
    return ((1 - f) * TEAL + f * GOLD).astype(np.uint8)


def times(rr, t_s: np.ndarray):
    """The ``frame`` and ``time`` index columns of F frames at times ``t_s`` (s)."""
    return [rr.TimeColumn("frame", sequence=np.arange(len(t_s))), rr.TimeColumn("time", duration=t_s)]


def send_points(rr, rec, entity: str, t_s: np.ndarray, points: np.ndarray, *, radius: float, colours=None,
                 fade=None) -> None:
    """(F, K, 2) points per frame (NaN rows dropped) as one Points2D column."""
    f, k = points.shape[:2]
    colours = order_colours(k) if colours is None else np.broadcast_to(np.asarray(colours, np.uint8), (k, 3))
    finite = np.isfinite(points).all(axis=-1)
    rgba = np.concatenate([np.broadcast_to(colours, (f, k, 3)),
                           np.broadcast_to((255 * (fade if fade is not None else np.ones(k)))[None, :, None],
                                           (f, k, 1)).astype(np.uint8)], axis=-1)
    cols = rr.Points2D.columns(positions=points[finite], colors=rgba[finite],
                               radii=np.full(int(finite.sum()), radius, np.float32)).partition(finite.sum(axis=1))
    rr.send_columns(entity, indexes=times(rr, t_s), columns=cols, recording=rec)


def send_chain(rr, rec, entity: str, t_s: np.ndarray, nodes: np.ndarray, radius: float) -> None:
    """A chain of N points (the rope's nodes) as N-1 segments per frame, each coloured by its place along it."""
    f, n = nodes.shape[:2]
    seg = np.stack([nodes[:, :-1], nodes[:, 1:]], axis=2)  # (F, N-1, 2, 2)
    ok = np.isfinite(seg).all(axis=(2, 3))
    colours = np.broadcast_to(order_colours(n - 1), (f, n - 1, 3))
    cols = rr.LineStrips2D.columns(strips=list(seg[ok]), colors=colours[ok],
                                   radii=np.full(int(ok.sum()), radius, np.float32)).partition(ok.sum(axis=1))
    rr.send_columns(entity, indexes=times(rr, t_s), columns=cols, recording=rec)


def send_axes(rr, rec, entity: str, t_s: np.ndarray, origin: np.ndarray, x_tip: np.ndarray, y_tip: np.ndarray,
               radius: float) -> None:
    """Gripper axes: red along θ, green across, from origin (F, 2) to the tips (F, 2)."""
    ok = np.isfinite(origin).all(1) & np.isfinite(x_tip).all(1) & np.isfinite(y_tip).all(1)
    origins = np.stack([origin, origin], 1)[ok].reshape(-1, 2)
    vectors = np.stack([x_tip - origin, y_tip - origin], 1)[ok].reshape(-1, 2)
    colours = np.tile(np.array([[230, 40, 40], [40, 200, 60]], np.uint8), (int(ok.sum()), 1))
    cols = rr.Arrows2D.columns(origins=origins, vectors=vectors, colors=colours,
                               radii=np.full(len(origins), radius, np.float32)).partition(ok.astype(int) * 2)
    rr.send_columns(entity, indexes=times(rr, t_s), columns=cols, recording=rec)


def send_scalars(rr, rec, entity: str, t_s: np.ndarray, values: np.ndarray) -> None:
    """(F,) values as one Scalars column."""
    rr.send_columns(entity, indexes=times(rr, t_s), columns=rr.Scalars.columns(scalars=values), recording=rec)


def axes_points(xy_m: np.ndarray, theta_rad: np.ndarray):
    """The tips of the gripper's x and y axes (each (F, 2)) drawn from plate points (F, 2) at angles (F,)."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return xy_m + AXIS_M * np.stack([c, s], 1), xy_m + AXIS_M * np.stack([-s, c], 1)
