"""Grasp force optimisation: the smallest largest contact force that holds the object (Boyd & Wegbreit 2007).

    minimise    F_max = max_i ||f_i||
    subject to  f_i in K_i  (each contact's friction cone, exact or a k-sided pyramid)
                G f + w_ext = 0

a second-order cone program, solved with Clarabel through cvxpy. Contacts as in
:mod:`gripflow.labelers.grasp.contacts` (points in m, unit normals into the object);
forces in N, torques in N·m about the object's reference point (no scaling here:
these are physical forces). Soft fingers may also resist a torsional moment about
their normal, up to ``torsion_m`` times their normal force.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from gripflow.labelers.grasp.contacts import cone_edges, grasp_matrix, tangent_basis

__all__ = ["GraspForces", "gravity_wrench", "max_contact_force", "optimal_forces"]

G_M_S2 = 9.81


@dataclass(frozen=True)
class GraspForces:
    """The optimal contact forces, or why there are none.

    ``feasible`` is False when no forces in the cones balance the wrench (then ``max_force_n`` is
    inf and the forces NaN); ``status`` is the solver's word.
    """

    feasible: bool
    max_force_n: float
    forces_n: np.ndarray  # (M, 3)
    torsion_nm: np.ndarray  # (M,)
    status: str


def gravity_wrench(mass_kg: float, com_m: np.ndarray, center_m: np.ndarray | None = None,
                   down: np.ndarray = (0.0, 0.0, -1.0)) -> np.ndarray:
    """(6,) the wrench of gravity on an object of ``mass_kg`` whose centre of mass is ``com_m``, about ``center_m``."""
    f = mass_kg * G_M_S2 * np.asarray(down, dtype=np.float64) / np.linalg.norm(down)
    c = np.zeros(3) if center_m is None else np.asarray(center_m, dtype=np.float64)
    return np.concatenate([f, np.cross(np.asarray(com_m, dtype=np.float64) - c, f)])


def optimal_forces(points_m: np.ndarray, normals: np.ndarray, mu: float, w_ext: np.ndarray, *,
                   cone: str = "exact", k: int = 8, torsion_m: float = 0.0,
                   center_m: np.ndarray | None = None) -> GraspForces:
    """Solve the grasp force optimisation SOCP.

    Parameters
    ----------
    points_m, normals : (M, 3)
        Contact points and inward unit normals.
    mu : float
        Friction coefficient.
    w_ext : (6,)
        The external wrench to balance (e.g. :func:`gravity_wrench`), about ``center_m``.
    cone : {"exact", "pyramid"}
        The friction cone ||f_t|| <= mu f_n, or its inscribed k-sided pyramid (a linear program's
        cone: more conservative, converging to the exact answer as k grows).
    torsion_m : float
        Soft fingers: |torsion| <= torsion_m * f_n (0: point contacts).

    Returns
    -------
    GraspForces
    """
    import cvxpy as cp

    if cone not in ("exact", "pyramid"):
        raise ValueError(f"cone must be 'exact' or 'pyramid', got {cone!r}")
    p = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
    n = np.atleast_2d(np.asarray(normals, dtype=np.float64))
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    m = len(p)
    G = grasp_matrix(p, center_m)
    f = cp.Variable((m, 3))
    tau = cp.Variable(m)
    t = cp.Variable()
    constraints = []
    for i in range(m):
        fn = n[i] @ f[i]
        if cone == "exact":
            constraints.append(cp.SOC(mu * fn, tangent_basis(n[i]) @ f[i]))
        else:
            lam = cp.Variable(k, nonneg=True)
            constraints.append(f[i] == cone_edges(n[i], mu, k).T @ lam)
        constraints.append(cp.norm(f[i]) <= t)
        if torsion_m > 0:
            constraints.append(cp.abs(tau[i]) <= torsion_m * fn)
        else:
            constraints.append(tau[i] == 0)
    torsion = sum((np.concatenate([np.zeros(3), n[i]]) * tau[i] for i in range(m)), start=np.zeros(6))
    constraints.append(G @ cp.reshape(f, (3 * m,), order="C") + torsion + np.asarray(w_ext, dtype=np.float64) == 0)
    problem = cp.Problem(cp.Minimize(t), constraints)
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return GraspForces(False, float("inf"), np.full((m, 3), np.nan), np.full(m, np.nan), f"solver failed ({exc})")
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return GraspForces(False, float("inf"), np.full((m, 3), np.nan), np.full(m, np.nan), problem.status)
    return GraspForces(True, float(t.value), np.asarray(f.value), np.asarray(tau.value), problem.status)


def max_contact_force(points_m: np.ndarray, normals: np.ndarray, mu: float, w_ext: np.ndarray, *,
                      torsion_m: float = 0.0, center_m: np.ndarray | None = None) -> float:
    """The SOCP of :func:`optimal_forces` with the exact cones, built for Clarabel directly: its optimal largest
    contact force (N), or inf where no forces hold the object.

    The same program without cvxpy's modelling layer, for labelling every grasp (about 0.5 ms a solve,
    where cvxpy spends tens of milliseconds building it). Variables x = (f_1 … f_M, τ_1 … τ_M, t);
    Clarabel's form is A x + s = b with s in the cones.
    """
    import clarabel

    p = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
    n = np.atleast_2d(np.asarray(normals, dtype=np.float64))
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    m = len(p)
    nx = 4 * m + 1
    it = nx - 1
    a = np.zeros((6 + 9 * m, nx))
    # balance: G f + torsion + w_ext = 0  ->  [G, N] x + s = -w_ext, s in {0}
    a[:6, :3 * m] = grasp_matrix(p, center_m)
    a[3:6, 3 * m:4 * m] = n.T
    for i in range(m):
        fi = slice(3 * i, 3 * i + 3)
        r = 6 + 7 * i
        t = tangent_basis(n[i])
        a[r, fi], a[r + 1, fi], a[r + 2, fi] = -mu * n[i], -t[0], -t[1]  # (mu f_n, t1.f, t2.f) in the SOC
        a[r + 3, it] = -1.0  # (t, f) in the second-order cone: ||f|| <= t
        a[r + 4:r + 7, fi] = -np.eye(3)
        # torsion_m f_n -/+ tau >= 0 (tau = 0 for point contacts)
        k = 6 + 7 * m + 2 * i
        a[k, fi] = a[k + 1, fi] = -torsion_m * n[i]
        a[k, 3 * m + i], a[k + 1, 3 * m + i] = 1.0, -1.0
    b = np.zeros(len(a))
    b[:6] = -np.asarray(w_ext, dtype=np.float64)
    q = np.zeros(nx)
    q[it] = 1.0
    p_empty, cones, settings = _clarabel_parts(m)
    solver = clarabel.DefaultSolver(p_empty, q, _csc(a), b, cones, settings)
    sol = solver.solve()
    if str(sol.status) not in ("Solved", "AlmostSolved"):
        return float("inf")
    return float(sol.x[it])


@functools.lru_cache(maxsize=8)
def _clarabel_parts(m: int):
    """The parts of :func:`max_contact_force`'s program that depend only on the number of contacts ``m``."""
    import clarabel
    from scipy import sparse

    nx = 4 * m + 1
    cones = [clarabel.ZeroConeT(6)]
    for _ in range(m):
        cones += [clarabel.SecondOrderConeT(3), clarabel.SecondOrderConeT(4)]
    cones.append(clarabel.NonnegativeConeT(2 * m))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    return sparse.csc_matrix((nx, nx)), cones, settings


def _csc(a: np.ndarray):
    """``scipy.sparse.csc_matrix(a)`` for a small dense ``a``, built from its nonzeros directly (the same
    matrix: explicit zeros dropped, rows sorted within each column), without the dense path's overhead."""
    from scipy import sparse

    cols, rows = np.nonzero(a.T)
    indptr = np.zeros(a.shape[1] + 1, dtype=np.int32)
    np.cumsum(np.bincount(cols, minlength=a.shape[1]), out=indptr[1:])
    return sparse.csc_matrix((a.T[cols, rows], rows.astype(np.int32), indptr), shape=a.shape)
