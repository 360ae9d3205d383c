"""Analytic grasp quality: Nguyen's two-contact force closure and the Ferrari–Canny L1 metric.

Pure functions on arrays (contacts as in :mod:`gripflow.labelers.grasp.contacts`:
points in m, unit normals pointing into the object).

Ferrari–Canny L1 is the radius of the largest ball about the origin inside the
convex hull of the contacts' primitive wrenches (each contact's normal force
summing to at most 1): the smallest disturbance wrench the grasp can resist with
a unit of total normal force. It is 0 unless the origin lies strictly inside the
hull, and a degenerate wrench set (fewer than 7 affinely independent wrenches,
e.g. two point contacts) gives 0, never a Qhull error.
"""

from __future__ import annotations

import numpy as np

from gripflow.labelers.grasp.contacts import contact_wrenches

__all__ = ["TORQUE_SCALING_PER_M", "ferrari_canny_l1", "force_closure_two", "hull_margin"]

# Dex-Net's metric configuration scales torques by 1000 (N·m to N·mm): force and torque then weigh alike
# for hand-sized objects, and the 0.002 label threshold is on that scale.
TORQUE_SCALING_PER_M = 1000.0


def force_closure_two(p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray, mu: float) -> bool:
    """Nguyen's test for two (soft) contacts: the line between them lies strictly inside both friction cones.

    ``n1``, ``n2`` are inward unit normals; the cone half-angle is ``atan(mu)``. Without friction
    nothing does (nothing would resist a push across the axis); coincident points are not a grasp.
    """
    axis = np.asarray(p2, dtype=np.float64) - np.asarray(p1, dtype=np.float64)
    length = np.linalg.norm(axis)
    if length < 1e-12 or mu <= 0:
        return False
    axis /= length
    half = np.arctan(mu)
    u1 = np.asarray(n1, dtype=np.float64) / np.linalg.norm(n1)
    u2 = np.asarray(n2, dtype=np.float64) / np.linalg.norm(n2)
    # the finger at p1 pushes along +axis, the one at p2 along -axis
    a1 = np.arccos(np.clip(axis @ u1, -1.0, 1.0))
    a2 = np.arccos(np.clip(-axis @ u2, -1.0, 1.0))
    return bool(a1 < half and a2 < half)


def hull_margin(wrenches: np.ndarray) -> float:
    """Signed distance from the origin to the boundary of the wrenches' convex hull: > 0 strictly inside,
    <= 0 outside or on it; 0 for a set that spans less than the full wrench space.
    """
    from scipy.spatial import ConvexHull, QhullError

    w = np.asarray(wrenches, dtype=np.float64)
    if w.ndim != 2 or len(w) <= w.shape[1] or not np.isfinite(w).all():
        return 0.0
    centred = w - w.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[-1] <= 1e-9 * max(s[0], 1e-300):  # flat: no interior, Qhull would fail
        return 0.0
    try:
        hull = ConvexHull(w)
    except (QhullError, ValueError):
        return 0.0
    # Each facet's hyperplane again from its own corners: on badly scaled sets Qhull's merged-facet equations
    # can disagree with its facets (seen with torques scaled by 1/size); the corners are exact input points.
    corners = w[hull.simplices]  # (F, d, d)
    _, sv, vt = np.linalg.svd(corners[:, 1:] - corners[:, :1])
    spans = sv[:, -1] > 1e-9 * sv[:, 0]  # a triangulated piece of a merged facet may be flat: skip it
    u = vt[spans, -1, :]
    b = np.einsum("fj,fj->f", u, corners[spans, 0])
    flip = u @ w.mean(axis=0) > b
    u[flip], b[flip] = -u[flip], -b[flip]  # orient: u . x <= b inside
    return float(np.min(b)) if len(b) else 0.0


def ferrari_canny_l1(points_m: np.ndarray, normals: np.ndarray, mu: float, *, k: int = 8,
                     soft_radius_m: float = 0.005, center_m: np.ndarray | None = None,
                     torque_scale: float = TORQUE_SCALING_PER_M) -> float:
    """Ferrari–Canny L1 quality (>= 0) of the contacts (M, 3) with inward normals (M, 3).

    Parameters as :func:`~gripflow.labelers.grasp.contacts.contact_wrenches` (soft fingers of 5 mm
    radius and 8-sided friction pyramids by default, as Dex-Net 2.0). Torques are multiplied by
    ``torque_scale`` (1/m; Dex-Net's 1000 by default), so that force and torque weigh alike.

    Two soft contacts with friction (a parallel-jaw grasp) go through the compiled facet enumeration of
    :mod:`.wrench_kernel`; any other set through Qhull.
    """
    if mu < 0:
        return 0.0
    p = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
    n = np.atleast_2d(np.asarray(normals, dtype=np.float64))
    if len(p) == 2 and mu > 0 and k >= 3 and soft_radius_m > 0:
        from gripflow.labelers.grasp.wrench_kernel import ferrari_canny_two, two_contact_wrenches

        c = np.zeros(3) if center_m is None else np.asarray(center_m, dtype=np.float64)
        if not (np.isfinite(p).all() and np.isfinite(n).all()) or (np.linalg.norm(n, axis=1) == 0).any():
            return 0.0
        return float(ferrari_canny_two(two_contact_wrenches(p, n, float(mu), int(k), float(soft_radius_m), c,
                                                            float(torque_scale)), int(k)))
    # without friction each contact pushes along its normal only (form closure needs 7 or more of them)
    w = contact_wrenches(points_m, normals, mu, k=k if mu > 0 else 1, soft_radius_m=soft_radius_m if mu > 0 else 0.0,
                         center_m=center_m, torque_scale=torque_scale)
    return max(0.0, hull_margin(w))
