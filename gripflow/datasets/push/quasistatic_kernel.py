"""Compiled quasi-static step of a pushed planar object (numba): its contacts, and the twist that satisfies them.

One step moves the pusher (the closed fingers' block) from one pose to the next and finds the
object's displacement ``x = (dx, dy, dθ)`` about its frame's origin:

* **The plate** resists with the Coulomb friction of every support point ``j`` (limit ``f_j``
  newtons) against its own displacement ``v_j(x)``. The power it dissipates,
  ``D(x) = Σ_j f_j ‖v_j(x)‖``, is the support function of the pressure distribution's limit
  surface, and the friction wrench is ``-∇D``: the object's twist is normal to that limit
  surface, whatever its orientation in the world.
* **Each contact** ``k`` (a pusher or a wall) forbids interpenetration,
  ``g_k + n_k · d_k(x) >= 0`` (``g_k`` the gap, ``n_k`` the unit normal from the pusher into the
  object, ``d_k`` the object's displacement at the contact), and its Coulomb friction
  ``μ_k λ_k`` opposes the slip ``t_k · (d_k - u_k)`` relative to the pusher's own displacement
  ``u_k``.

The step minimises ``D(x) + Σ_k μ_k λ_k |s_k(x)| + (κ / 2) Σ_k min(0, g_k + n_k · d_k)²`` by
Newton's method for fixed normal forces ``λ_k``, then sets each ``λ_k`` to the penalty's force
and repeats until the forces settle (staggered projections). At the fixed point the contact
forces lie in their friction cones, slide on the cone's edge where the contact slips, and
balance the plate's friction: the quasi-static pushing solution, with a penetration of
``λ / κ`` (about 10 nm). Norms are smoothed by ``EPS_MM`` so that Newton's method sees a
smooth function; a gap that nothing closes leaves the object exactly where it was.

Lengths inside the solver are in millimetres and forces in newtons.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from gripflow.datasets.push.contact_kernel import inside_outline, nearest_on_outline

__all__ = ["MARGIN_M", "contact_capacity", "quasi_static_step"]

MARGIN_M = 0.002  # contacts are kept from this gap down
EPS_MM = 1e-5  # the norms' smoothing, mm of displacement per step
KAPPA_N_MM = 1e4  # the non-penetration penalty, N per mm
TELEPORT_M = 0.005  # a block moved farther than this in one step was placed there
_C_STRIDE = 8  # a contact: point x, y (relative to the object's origin, m), normal x, y, gap (m), u x, y (m), mu


@njit(cache=True)
def _rect_distance(qx, qy, cx, cy, ct, st, a, b):
    """Signed distance of (qx, qy) from the rectangle at (cx, cy) turned (cos, sin) with half sizes a, b; the
    outward normal there; the nearest point on its outline."""
    dx0, dy0 = qx - cx, qy - cy
    lx, ly = ct * dx0 + st * dy0, -st * dx0 + ct * dy0
    ex, ey = abs(lx) - a, abs(ly) - b
    if ex > 0.0 or ey > 0.0:
        kx, ky = min(max(lx, -a), a), min(max(ly, -b), b)
        ox, oy = lx - kx, ly - ky
        d = math.sqrt(ox * ox + oy * oy)
        nlx, nly = ox / d, oy / d
    else:
        kx, ky = lx, ly
        if ex > ey:
            d, nlx, nly = ex, (1.0 if lx > 0 else -1.0), 0.0
            kx = a * nlx
        else:
            d, nlx, nly = ey, 0.0, (1.0 if ly > 0 else -1.0)
            ky = b * nly
    nx, ny = ct * nlx - st * nly, st * nlx + ct * nly
    px, py = cx + ct * kx - st * ky, cy + st * kx + ct * ky
    return d, nx, ny, px, py


@njit(cache=True)
def _polygon_distance(qx, qy, poly, ccw):
    """Signed distance of (qx, qy) from the closed polygon's outline (negative inside), the outward normal at
    the nearest point, and that point."""
    n = poly.shape[0]
    bx, by, best, bk = nearest_on_outline(qx, qy, poly, n)
    inside = inside_outline(qx, qy, poly, n)
    j = bk + 1 if bk + 1 < n else 0
    dx, dy = poly[j, 0] - poly[bk, 0], poly[j, 1] - poly[bk, 1]
    length = math.hypot(dx, dy)
    nx, ny = (dy / length, -dx / length) if ccw else (-dy / length, dx / length)
    at_corner = min(math.hypot(bx - poly[bk, 0], by - poly[bk, 1]), math.hypot(bx - poly[j, 0], by - poly[j, 1])) \
        < 1e-12
    if not inside and at_corner and best > 1e-12:  # beyond a corner: the normal points from the corner to the point
        nx, ny = (qx - bx) / best, (qy - by) / best
    return (-best if inside else best), nx, ny, bx, by


@njit(cache=True)
def _pusher_motion(qx, qy, b0, b1):
    """The block's displacement this step of its material point at the world point (qx, qy) at ``b0``."""
    dt = b1[2] - b0[2]
    c, s = math.cos(dt), math.sin(dt)
    rx, ry = qx - b0[0], qy - b0[1]
    return b1[0] + c * rx - s * ry - qx, b1[1] + s * rx + c * ry - qy


@njit(cache=True)
def _add(cs, n, px, py, ox, oy, nx, ny, gap, ux, uy, mu):
    if n >= cs.shape[0]:
        return n
    cs[n, 0], cs[n, 1], cs[n, 2], cs[n, 3] = px - ox, py - oy, nx, ny
    cs[n, 4], cs[n, 5], cs[n, 6], cs[n, 7] = gap, ux, uy, mu
    return n + 1


@njit(cache=True)
def contact_capacity(corners: int) -> int:
    """The most contacts a step can have for an outline of ``corners`` corners, so none is ever dropped: the
    object's corners and the block's four against each other, and every corner against each of the four walls
    (a disc: its nearest point against the block and each wall)."""
    return 5 * corners + 8


@njit(cache=True)
def _contacts(pose, foot, disc_r, b0, b1, half, pushing, walls, mu_p, mu_w, cs):
    """Fill ``cs`` (:func:`contact_capacity` rows, 8) with the contacts within MARGIN_M; returns (count, pusher
    count)."""
    ox, oy = pose[0], pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    k = foot.shape[0]
    poly = np.empty((k, 2))
    for i in range(k):
        poly[i, 0] = ox + c * foot[i, 0] - s * foot[i, 1]
        poly[i, 1] = oy + s * foot[i, 0] + c * foot[i, 1]
    area = 0.0
    for i in range(k):
        j = i + 1 if i + 1 < k else 0
        area += poly[i, 0] * poly[j, 1] - poly[j, 0] * poly[i, 1]
    ccw = area > 0.0
    n = 0
    if pushing:
        # the contacts are found where the block was, and its move this step (u) closes their gaps: found where
        # it ends, a corner within a step of the object's corner would meet the wrong face
        base = b0
        if math.hypot(b1[0] - b0[0], b1[1] - b0[1]) > TELEPORT_M:
            base = b1  # placed, not moved: where it was says nothing
        ct, st = math.cos(base[2]), math.sin(base[2])
        a, b = half[0], half[1]
        if disc_r > 0.0:
            d, nx, ny, px, py = _rect_distance(ox, oy, base[0], base[1], ct, st, a, b)
            ux, uy = _pusher_motion(px, py, base, b1)
            gap = d - disc_r - (nx * ux + ny * uy)
            if gap < MARGIN_M:
                n = _add(cs, n, ox - nx * disc_r, oy - ny * disc_r, ox, oy, nx, ny, gap, ux, uy, mu_p)
        else:
            for i in range(k):  # the object's corners against the block
                d, nx, ny, px, py = _rect_distance(poly[i, 0], poly[i, 1], base[0], base[1], ct, st, a, b)
                ux, uy = _pusher_motion(px, py, base, b1)
                gap = d - (nx * ux + ny * uy)
                if gap < MARGIN_M:
                    n = _add(cs, n, poly[i, 0], poly[i, 1], ox, oy, nx, ny, gap, ux, uy, mu_p)
            for i in range(4):  # the block's corners against the object's outline
                lx, ly = (a if i == 1 or i == 2 else -a), (b if i >= 2 else -b)
                qx, qy = base[0] + ct * lx - st * ly, base[1] + st * lx + ct * ly
                d, nx, ny, px, py = _polygon_distance(qx, qy, poly, ccw)
                ux, uy = _pusher_motion(qx, qy, base, b1)
                gap = d + (nx * ux + ny * uy)  # the object's normal is -(nx, ny)
                if gap < MARGIN_M:
                    n = _add(cs, n, px, py, ox, oy, -nx, -ny, gap, ux, uy, mu_p)
    pushers = n
    for w in range(4):  # the walls: x low, x high, y low, y high; each pushes inwards
        axis, sign = w // 2, (1.0 if w % 2 == 0 else -1.0)
        nx, ny = (sign, 0.0) if axis == 0 else (0.0, sign)
        if disc_r > 0.0:
            gap = sign * ((ox if axis == 0 else oy) - walls[w]) - disc_r
            if gap < MARGIN_M:
                n = _add(cs, n, ox - nx * disc_r, oy - ny * disc_r, ox, oy, nx, ny, gap, 0.0, 0.0, mu_w)
        else:
            for i in range(k):
                gap = sign * (poly[i, axis] - walls[w])
                if gap < MARGIN_M:
                    n = _add(cs, n, poly[i, 0], poly[i, 1], ox, oy, nx, ny, gap, 0.0, 0.0, mu_w)
    return n, pushers


@njit(cache=True)
def _rank_one(grad, hess, g, h, a0, a1, a2):
    """grad += g a and the Hessian's upper triangle += h a aᵀ, for a = (a0, a1, a2)."""
    grad[0] += g * a0
    grad[1] += g * a1
    grad[2] += g * a2
    hess[0, 0] += h * a0 * a0
    hess[0, 1] += h * a0 * a1
    hess[1, 1] += h * a1 * a1
    hess[0, 2] += h * a0 * a2
    hess[1, 2] += h * a1 * a2
    hess[2, 2] += h * a2 * a2


@njit(cache=True)
def _gap_mm(cs, k, x):
    """Contact k's gap (mm) after the object moves by x (mm, mm, rad): negative where it presses in."""
    return cs[k, 4] * 1e3 + cs[k, 2] * (x[0] - x[2] * cs[k, 1] * 1e3) + cs[k, 3] * (x[1] + x[2] * cs[k, 0] * 1e3)


@njit(cache=True)
def _objective(x, rx, ry, f, cs, nc, lam, grad, hess, want):
    """The step's objective at ``x`` (mm, mm, rad); with ``want``, its gradient and Hessian too."""
    eps2 = EPS_MM * EPS_MM
    total = 0.0
    if want:
        for i in range(3):
            grad[i] = 0.0
            for j in range(3):
                hess[i, j] = 0.0
    for j in range(rx.shape[0]):  # the plate: sum f |v|
        vx, vy = x[0] - x[2] * ry[j], x[1] + x[2] * rx[j]
        r = math.sqrt(vx * vx + vy * vy + eps2)
        total += f[j] * r
        if want:
            # v = A x, A = [[1, 0, -ry], [0, 1, rx]]; grad A^T v / r; hess A^T (I / r - v v^T / r^3) A
            gx, gy = f[j] * vx / r, f[j] * vy / r
            grad[0] += gx
            grad[1] += gy
            grad[2] += -ry[j] * gx + rx[j] * gy
            r3 = r * r * r
            mxx, mxy, myy = f[j] * (1.0 / r - vx * vx / r3), -f[j] * vx * vy / r3, f[j] * (1.0 / r - vy * vy / r3)
            hess[0, 0] += mxx
            hess[0, 1] += mxy
            hess[1, 1] += myy
            hess[0, 2] += -ry[j] * mxx + rx[j] * mxy
            hess[1, 2] += -ry[j] * mxy + rx[j] * myy
            hess[2, 2] += ry[j] * ry[j] * mxx - 2.0 * ry[j] * rx[j] * mxy + rx[j] * rx[j] * myy
    for k in range(nc):
        px, py, nx, ny = cs[k, 0] * 1e3, cs[k, 1] * 1e3, cs[k, 2], cs[k, 3]
        g, ux, uy, mu = cs[k, 4] * 1e3, cs[k, 5] * 1e3, cs[k, 6] * 1e3, cs[k, 7]
        dx, dy = x[0] - x[2] * py, x[1] + x[2] * px
        # the rows n^T C and t^T C, with C = [[1, 0, -py], [0, 1, px]] and t = (-ny, nx)
        a0, a1, a2 = nx, ny, -py * nx + px * ny
        b0, b1, b2 = -ny, nx, py * ny + px * nx
        h = g + nx * dx + ny * dy
        if h < 0.0:
            total += 0.5 * KAPPA_N_MM * h * h
            if want:
                _rank_one(grad, hess, KAPPA_N_MM * h, KAPPA_N_MM, a0, a1, a2)
        w = mu * lam[k]
        if w > 0.0:
            sl = -ny * (dx - ux) + nx * (dy - uy)
            r = math.sqrt(sl * sl + eps2)
            total += w * r
            if want:
                _rank_one(grad, hess, w * sl / r, w * eps2 / (r * r * r), b0, b1, b2)
    if want:
        hess[1, 0], hess[2, 0], hess[2, 1] = hess[0, 1], hess[0, 2], hess[1, 2]
    return total


@njit(cache=True)
def _solve3(h, g, out):
    """out = -h^-1 g for a symmetric positive definite 3 x 3 ``h`` (Cholesky)."""
    l00 = math.sqrt(h[0, 0])
    l10 = h[1, 0] / l00
    l20 = h[2, 0] / l00
    l11 = math.sqrt(max(h[1, 1] - l10 * l10, 1e-300))
    l21 = (h[2, 1] - l20 * l10) / l11
    l22 = math.sqrt(max(h[2, 2] - l20 * l20 - l21 * l21, 1e-300))
    y0 = -g[0] / l00
    y1 = (-g[1] - l10 * y0) / l11
    y2 = (-g[2] - l20 * y0 - l21 * y1) / l22
    out[2] = y2 / l22
    out[1] = (y1 - l21 * out[2]) / l11
    out[0] = (y0 - l10 * out[1] - l20 * out[2]) / l00


@njit(cache=True)
def _newton(x, rx, ry, f, cs, nc, lam):
    grad, hess, step, trial = np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3)
    for _ in range(200):
        fx = _objective(x, rx, ry, f, cs, nc, lam, grad, hess, True)
        reg = 1e-9 * (hess[0, 0] + hess[1, 1] + hess[2, 2]) + 1e-12
        for i in range(3):
            hess[i, i] += reg
        _solve3(hess, grad, step)
        dec = -(grad[0] * step[0] + grad[1] * step[1] + grad[2] * step[2])
        if dec < 1e-13:
            break
        t, accepted = 1.0, False
        while t > 1e-12:
            for i in range(3):
                trial[i] = x[i] + t * step[i]
            if _objective(trial, rx, ry, f, cs, nc, lam, grad, hess, False) <= fx - 0.25 * t * dec:
                accepted = True
                break
            t *= 0.5
        if not accepted:
            break  # no descent along Newton's step: as close as it gets
        for i in range(3):
            x[i] = trial[i]


@njit(cache=True)
def quasi_static_step(pose, foot, disc_r, sup, f, b0, b1, half, pushing, walls, mu_p, mu_w, x0, out):
    """One quasi-static step.

    Parameters
    ----------
    pose : (3,) float64
        The object's (x, y, θ) before the step: its frame's origin (m) and turn (rad).
    foot : (K, 2) float64
        The footprint's corners in the object's frame (m); unused for a disc.
    disc_r : float
        The disc's radius (m), or 0 for a polygon.
    sup, f : (n, 2), (n,) float64
        The support points in the object's frame (m) and their friction limits (N).
    b0, b1 : (3,) float64
        The pusher block's (x, y, θ) before and after the step.
    half : (2,) float64
        The block's half length (along its x) and half width (m).
    pushing : bool
        Whether the block is low enough to touch the object.
    walls : (4,) float64
        The enclosure's inner faces: x low, x high, y low, y high (m).
    mu_p, mu_w : float
        Friction between pusher and object, and wall and object.
    x0 : (3,) float64
        A first guess of the displacement (mm, mm, rad), e.g. the last step's.
    out : (11,) float64
        Filled with the displacement (dx, dy in m, dθ in rad), the pushers' total normal force (N), its
        force-weighted point (x, y, m) and normal (x, y), 1 when every loaded pusher contact sticks (0 when
        one slides, -1 with none), the walls' total normal force (N), and the deepest penetration left at
        any contact (m): more than a hair only where the object is squeezed (a jam against a wall).
    """
    cs = np.empty((contact_capacity(foot.shape[0]), _C_STRIDE))
    nc, pushers = _contacts(pose, foot, disc_r, b0, b1, half, pushing, walls, mu_p, mu_w, cs)
    for i in range(11):
        out[i] = 0.0
    out[8] = -1.0
    closing = False
    for k in range(nc):
        if cs[k, 4] < 0.0:
            closing = True
    if not closing:  # nothing presses: the object stays exactly where it is
        return
    c, s = math.cos(pose[2]), math.sin(pose[2])
    m = sup.shape[0]
    rx, ry = np.empty(m), np.empty(m)
    for j in range(m):
        rx[j] = (c * sup[j, 0] - s * sup[j, 1]) * 1e3
        ry[j] = (s * sup[j, 0] + c * sup[j, 1]) * 1e3
    x = x0.copy()
    lam, new = np.zeros(nc), np.zeros(nc)
    for it in range(60):
        _newton(x, rx, ry, f, cs, nc, lam)
        worst, top = 0.0, 0.0
        for k in range(nc):
            h = _gap_mm(cs, k, x)
            new[k] = KAPPA_N_MM * max(0.0, -h)
            worst = max(worst, abs(new[k] - lam[k]))
            top = max(top, new[k])
        damp = 1.0 if it < 8 else 0.5
        for k in range(nc):
            lam[k] = (1.0 - damp) * lam[k] + damp * new[k]
        if worst <= 1e-7 + 1e-5 * top:
            break
    _newton(x, rx, ry, f, cs, nc, lam)
    out[0], out[1], out[2] = x[0] * 1e-3, x[1] * 1e-3, x[2]
    total, px, py, nx, ny, wall, deepest = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for k in range(nc):
        h = _gap_mm(cs, k, x)
        deepest = max(deepest, -h * 1e-3)
        fk = KAPPA_N_MM * max(0.0, -h)
        if k >= pushers:
            wall += fk
            continue
        total += fk
        px += fk * (cs[k, 0] + pose[0])
        py += fk * (cs[k, 1] + pose[1])
        nx += fk * cs[k, 2]
        ny += fk * cs[k, 3]
    out[9], out[10] = wall, deepest
    if total <= 1e-9:
        return
    norm = math.hypot(nx, ny)
    out[3], out[4], out[5] = total, px / total, py / total
    if norm > 1e-12:
        out[6], out[7] = nx / norm, ny / norm
    else:  # loads from opposite sides cancel: the object is pinched, no one direction
        out[6], out[7] = math.nan, math.nan
    sticking = 1.0
    for k in range(pushers):
        h = _gap_mm(cs, k, x)
        if KAPPA_N_MM * max(0.0, -h) > 1e-3 * total:
            dx, dy = x[0] - x[2] * cs[k, 1] * 1e3, x[1] + x[2] * cs[k, 0] * 1e3
            sl = -cs[k, 3] * (dx - cs[k, 5] * 1e3) + cs[k, 2] * (dy - cs[k, 6] * 1e3)
            if abs(sl) > 3.0 * EPS_MM:
                sticking = 0.0
    out[8] = sticking
