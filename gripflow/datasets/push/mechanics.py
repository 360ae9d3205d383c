"""Quasi-static planar pushing, as pure array functions: the limit surface, the motion cone, the object's twist.

The plate's friction on a sliding object, over every twist, is bounded by its
limit surface; with the ellipsoidal approximation

    H(w) = fx² / f_max² + fy² / f_max² + m² / m_max²,   f_max = μ m g,   m_max = μ m g c,

the object's twist is normal to it, V ∝ (fx, fy, m / c²), where c = m_max / f_max
is the pressure-weighted mean distance of the support from the centre of mass:
(1/A) ∫_A ‖r‖ dA for a uniform pressure (2R/3 for a disc). A point pusher at r on
the object, pushing along the inward normal n with friction μ_p, can apply forces
in the cone n ± μ_p t; the object twists it gives bound the pusher velocities for
which the contact sticks (the motion cone). Inside it the contact point moves with
the pusher; outside it, the contact slides and the force lies on the cone's edge.

Everything here is in the object's frame about its centre of mass unless a name
says otherwise; lengths in metres, velocities in m/s, angles in radians. The
labeller (its per-frame predictions) and the push models share these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripflow.datasets.geometry import inside_polygon

__all__ = ["Pushed", "limit_surface_c", "motion_cone", "pressure_grid", "pushed_twist", "quasi_static_twist",
           "support_points", "support_weights",
           "STICKING", "SLIDING", "NO_CONTACT", "rotate", "twist_at", "wrap_angle"]

NO_CONTACT, STICKING, SLIDING = 0, 1, 2


def support_weights(points: np.ndarray, com_m: np.ndarray) -> np.ndarray:
    """(n,) each support point's share of the weight: a pressure linear in position whose centre is the centre
    of mass (the least-squares departure from an even share), clipped at zero.

    Examples
    --------
    >>> pts = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    >>> w = support_weights(pts, np.array([0.25, 0.0]))
    >>> round(float(w.sum()), 6), (w @ pts).round(6).tolist()
    (1.0, [0.25, 0.0])
    """
    pts = np.asarray(points, np.float64)
    mean = pts.mean(axis=0)
    d = pts - mean
    beta = np.linalg.lstsq(d.T @ d, np.asarray(com_m, np.float64) - mean, rcond=None)[0]
    w = np.clip(1.0 / len(pts) + d @ beta, 0.0, None)
    return w / w.sum()


def pressure_grid(footprint_m: np.ndarray, *, cells: int = 60) -> np.ndarray:
    """(n, 2) centres of a ``cells``-wide square grid's cells that lie on the footprint (K, 2)."""
    poly = np.asarray(footprint_m, np.float64)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    step = float((hi - lo).max()) / cells
    xs = np.arange(lo[0] + step / 2, hi[0], step)
    ys = np.arange(lo[1] + step / 2, hi[1], step)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    return grid[inside_polygon(poly, grid)]


def support_points(footprint_m: np.ndarray, pressure: str, n: int) -> np.ndarray:
    """(m, 2) support points in the object's frame (m) for a pressure over the footprint (K, 2).

    ``"uniform"``: the centres of the coarsest grid of square cells with at least ``n`` of them on the
    footprint (each stands for one cell's share of the face); ``"rim"``: ``n`` points along its outline,
    1 mm inside it.
    """
    poly = np.asarray(footprint_m, np.float64)
    if pressure == "rim":
        edge = np.roll(poly, -1, axis=0) - poly
        length = np.linalg.norm(edge, axis=1)
        s = (np.arange(n) + 0.5) / n * length.sum()
        k = np.searchsorted(np.cumsum(length), s)
        start = np.concatenate([[0.0], np.cumsum(length)])[k]
        pts = poly[k] + edge[k] * ((s - start) / length[k])[:, None]
        centre = poly.mean(axis=0)
        inward = centre - pts
        return pts + inward / np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-9) * 0.001
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    for k in range(2, 200):  # the coarsest grid of square cells whose centres inside number at least n
        cell = float((hi - lo).max()) / k
        xs = lo[0] + (np.arange(int(np.ceil((hi[0] - lo[0]) / cell))) + 0.5) * cell
        ys = lo[1] + (np.arange(int(np.ceil((hi[1] - lo[1]) / cell))) + 0.5) * cell
        grid = np.array([[x, y] for y in ys for x in xs])
        inside = grid[inside_polygon(poly, grid)]
        if len(inside) >= n:
            return inside  # each stands for one cell's share of the face: a uniform pressure
    raise ValueError("no support grid fits the footprint")


def limit_surface_c(footprint_m: np.ndarray, com_m, *, pressure: str = "uniform") -> float:
    """c = m_max / f_max (m): the pressure-weighted mean distance of the support from the centre of mass.

    ``pressure`` is ``"uniform"`` over the footprint (linear in position so that it balances
    ``com_m``) or ``"rim"``, along its outline.

    Examples
    --------
    >>> disc = 0.015 * np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 400, endpoint=False)),
    ...                                 np.sin(np.linspace(0, 2 * np.pi, 400, endpoint=False))])
    >>> round(limit_surface_c(disc, [0.0, 0.0]) / (2 * 0.015 / 3), 2)  # 2R/3 for a disc
    1.0
    """
    poly = np.asarray(footprint_m, np.float64)
    com = np.asarray(com_m, np.float64)
    if pressure == "rim":
        edge = np.roll(poly, -1, axis=0) - poly
        length = np.linalg.norm(edge, axis=1)
        s = (np.arange(2000) + 0.5) / 2000 * length.sum()
        k = np.searchsorted(np.cumsum(length), s)
        start = np.concatenate([[0.0], np.cumsum(length)])[k]
        pts = poly[k] + edge[k] * ((s - start) / length[k])[:, None]
    else:
        pts = pressure_grid(poly)
    w = support_weights(pts, com)
    return float(w @ np.linalg.norm(pts - com, axis=1))


@dataclass(frozen=True)
class Pushed:
    """What a push does to the object: its twist and the contact's mode.

    Attributes
    ----------
    twist : (N, 3) ndarray
        (vx, vy, ω): the centre of mass's velocity (m/s) and the turn rate (rad/s), in the frame of the
        inputs; zero where the pusher does not press on the object.
    mode : (N,) int ndarray
        :data:`NO_CONTACT`, :data:`STICKING` or :data:`SLIDING`.
    cone : (N, 2, 2) ndarray
        The motion cone's two edges (unit pusher velocities at the contact), NaN without contact.
    """

    twist: np.ndarray
    mode: np.ndarray
    cone: np.ndarray


def _twist_of_force(r: np.ndarray, f: np.ndarray, c: float) -> np.ndarray:
    """(N, 3) the twist direction a force f (N, 2) at r (N, 2) gives: (fx, fy, (r × f) / c²)."""
    return np.column_stack([f[:, 0], f[:, 1], (r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]) / (c * c)])


def _point_velocity(r: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """(N, 2) the velocity of the object's point r under ``twist``."""
    return np.column_stack([twist[:, 0] - twist[:, 2] * r[:, 1], twist[:, 1] + twist[:, 2] * r[:, 0]])


def motion_cone(r_m: np.ndarray, normal: np.ndarray, c: float, mu_pusher: float) -> np.ndarray:
    """(N, 2, 2) the motion cone's edges at contacts r (N, 2) with inward unit normals (N, 2): the contact
    point's unit velocity under the twist of each friction-cone edge (n + μ t, then n − μ t; t = n turned
    +90°).

    Examples
    --------
    >>> cone = motion_cone(np.array([[0.0, -0.015]]), np.array([[0.0, 1.0]]), 0.0115, 0.3)
    >>> bool(cone[0, 0, 0] < 0 < cone[0, 1, 0])  # a centred push: symmetric about the normal
    True
    """
    r = np.atleast_2d(np.asarray(r_m, np.float64))
    n = np.atleast_2d(np.asarray(normal, np.float64))
    t = np.column_stack([-n[:, 1], n[:, 0]])
    edges = []
    for sign in (1.0, -1.0):
        v = _point_velocity(r, _twist_of_force(r, n + sign * mu_pusher * t, c))
        edges.append(v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-15))
    return np.stack(edges, axis=1)


def quasi_static_twist(r_m: np.ndarray, normal: np.ndarray, v_pusher: np.ndarray, c: float,
                       mu_pusher: float) -> Pushed:
    """The object's twist when a point pusher at r (N, 2) with inward normal (N, 2) moves at v (N, 2).

    Sticking (v inside the motion cone): the contact point moves with the pusher, V = A Jᵀ (J A Jᵀ)⁻¹ v
    with A = diag(1, 1, 1/c²). Sliding: the force lies on the cone's nearer edge, scaled so that the
    contact point's normal velocity is the pusher's. A pusher moving off the object (n · v ≤ 0), or a
    contact row with NaNs, gives no twist.

    Examples
    --------
    >>> p = quasi_static_twist(np.array([[0.0, -0.015]]), np.array([[0.0, 1.0]]), np.array([[0.0, 0.02]]),
    ...                        0.0115, 0.3)
    >>> p.mode.tolist(), p.twist.round(6).tolist()  # a centred push along the normal: straight ahead
    ([1], [[0.0, 0.02, 0.0]])
    """
    r = np.atleast_2d(np.asarray(r_m, np.float64))
    n = np.atleast_2d(np.asarray(normal, np.float64))
    v = np.atleast_2d(np.asarray(v_pusher, np.float64))
    rows = len(r)
    twist = np.zeros((rows, 3))
    mode = np.full(rows, NO_CONTACT, np.int64)
    cone = np.full((rows, 2, 2), np.nan)
    ok = np.isfinite(r).all(axis=1) & np.isfinite(n).all(axis=1) & np.isfinite(v).all(axis=1)
    ok &= np.einsum("ij,ij->i", np.where(ok[:, None], n, 0.0), np.where(ok[:, None], v, 0.0)) > 1e-12
    if not ok.any():
        return Pushed(twist, mode, cone)
    r, n, v = r[ok], n[ok], v[ok]
    t = np.column_stack([-n[:, 1], n[:, 0]])
    edges = motion_cone(r, n, c, mu_pusher)
    cone[ok] = edges
    # sticking: J A Jᵀ f = v, with J the contact point's velocity map
    x, y = r[:, 0], r[:, 1]
    inv_c2 = 1.0 / (c * c)
    m11, m12, m22 = 1 + y * y * inv_c2, -x * y * inv_c2, 1 + x * x * inv_c2
    det = m11 * m22 - m12 * m12
    f = np.column_stack([(m22 * v[:, 0] - m12 * v[:, 1]) / det, (m11 * v[:, 1] - m12 * v[:, 0]) / det])
    stick = _twist_of_force(r, f, c)
    # inside the cone: v lies between the edges (both cross products on the cone's inner side)
    cross = lambda a, b: a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]  # noqa: E731
    inside = (cross(edges[:, 0], v) <= 1e-12) & (cross(edges[:, 1], v) >= -1e-12)
    # sliding: the force on the friction cone's edge on v's side of the motion cone (anticlockwise of it:
    # n + μ t), scaled to the pusher's normal velocity
    sign = np.where(cross(edges[:, 0], v) > 0, 1.0, -1.0)
    edge_twist = _twist_of_force(r, n + sign[:, None] * mu_pusher * t, c)
    vc = _point_velocity(r, edge_twist)
    scale = np.einsum("ij,ij->i", n, v) / np.maximum(np.einsum("ij,ij->i", n, vc), 1e-15)
    slide = edge_twist * scale[:, None]
    twist[ok] = np.where(inside[:, None], stick, slide)
    mode[ok] = np.where(inside, STICKING, SLIDING)
    return Pushed(twist, mode, cone)


def pushed_twist(r_m: np.ndarray, normal: np.ndarray, v_pusher: np.ndarray, c: float, mu_pusher: float,
                 segment_m: np.ndarray | None = None) -> Pushed:
    """The object's twist under a point or a line contact (N rows; same frame and units as
    :func:`quasi_static_twist`).

    ``segment_m`` (N, 2, 2), where finite, is a line contact's two ends (a face of the fingers flat on a
    face of the object). A line contact pushes as one of its ends alone when that end's quasi-static
    motion takes the other away from the fingers (the object turns off the face); otherwise both ends
    stay on and the object turns no more: it moves with the fingers inside the friction cone and
    along its edge outside it (Lynch & Mason's stable pushing).
    """
    out = quasi_static_twist(r_m, normal, v_pusher, c, mu_pusher)
    if segment_m is None:
        return out
    seg = np.asarray(segment_m, np.float64)
    lines = np.flatnonzero(np.isfinite(seg).all(axis=(1, 2)) & (out.mode != NO_CONTACT))
    twist, mode = out.twist.copy(), out.mode.copy()
    for i in lines:
        n, v = np.asarray(normal[i], np.float64), np.asarray(v_pusher[i], np.float64)
        vn = float(n @ v)
        done = False
        for a, b in ((seg[i, 0], seg[i, 1]), (seg[i, 1], seg[i, 0])):
            one = quasi_static_twist(a[None], n[None], v[None], c, mu_pusher)
            tw = one.twist[0]
            other = np.array([tw[0] - tw[2] * b[1], tw[1] + tw[2] * b[0]])
            if float(n @ other) >= vn - 1e-9:  # the other end leaves the fingers: a point contact at this end
                twist[i], mode[i], done = tw, one.mode[0], True
                break
        if done:
            continue
        t = np.array([-n[1], n[0]])
        tangential = float(t @ v)
        if abs(tangential) <= mu_pusher * vn:  # inside the friction cone: it goes with the fingers
            twist[i], mode[i] = [v[0], v[1], 0.0], STICKING
        else:
            edge = n + np.sign(tangential) * mu_pusher * t
            twist[i] = [*(edge * vn / float(n @ edge)), 0.0]
            mode[i] = SLIDING
    return Pushed(twist, mode, out.cone)


def twist_at(twist_com: np.ndarray, com_from_origin_m: np.ndarray) -> np.ndarray:
    """(N, 3) the twist of the object's origin, given the twist (N, 3) of its centre of mass, which lies at
    ``com_from_origin_m`` (N, 2) from the origin (same frame)."""
    tw = np.atleast_2d(twist_com)
    d = -np.atleast_2d(com_from_origin_m)  # the origin from the centre of mass
    return np.column_stack([tw[:, 0] - tw[:, 2] * d[:, 1], tw[:, 1] + tw[:, 2] * d[:, 0], tw[:, 2]])


def rotate(v: np.ndarray, theta) -> np.ndarray:
    """(N, 2) vectors turned by θ (N,) or a scalar, radians."""
    v = np.atleast_2d(v)
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]])


def wrap_angle(a, period: float = 2 * math.pi):
    """Angles wrapped into [-period/2, period/2)."""
    return (np.asarray(a) + period / 2) % period - period / 2
