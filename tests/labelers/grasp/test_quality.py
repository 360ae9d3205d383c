"""Grasp analytics: friction pyramids, force closure, Ferrari–Canny and the force optimisation SOCP,
against closed-form cases."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.labelers.grasp.contacts import cone_edges, contact_wrenches, grasp_matrix, tangent_basis
from gripflow.labelers.grasp.forces import G_M_S2, gravity_wrench, optimal_forces
from gripflow.labelers.grasp.quality import ferrari_canny_l1, force_closure_two, hull_margin

# a 40 mm box squeezed across its x faces, through its centre
P = np.array([[-0.02, 0.0, 0.0], [0.02, 0.0, 0.0]])
N = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])


def test_pyramid_edges_lie_on_the_cone():
    n = np.array([0.3, -0.4, 0.866])
    n /= np.linalg.norm(n)
    e = cone_edges(n, 0.5, 8)
    normal = e @ n
    tangential = np.linalg.norm(e - normal[:, None] * n, axis=1)
    np.testing.assert_allclose(normal, 1.0)
    np.testing.assert_allclose(tangential, 0.5)
    t = tangent_basis(n)
    np.testing.assert_allclose(t @ t.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(t @ n, 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="at least 3 sides"):
        cone_edges(n, 0.5, 2)


def test_tangent_basis_is_right_handed_with_the_normal_and_as_numpys_cross_gives_it():
    """The frame the force SOCP's cones are built in: (t1, t2, n) right-handed, and to the bit what the
    np.cross construction gives (the labels' bytes depend on it), near either helper axis too."""
    rng = np.random.default_rng(3)
    normals = np.vstack([rng.normal(size=(500, 3)), np.eye(3), -np.eye(3), [[0.9, 0.3, 0.0], [0.95, 0.0, -0.1]]])
    for n in normals:
        t = tangent_basis(n)
        u = n / np.linalg.norm(n)
        helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        t1 = np.cross(u, helper)
        t1 /= np.linalg.norm(t1)
        assert np.array_equal(t, np.stack([t1, np.cross(u, t1)]))
        np.testing.assert_allclose(np.cross(t[0], t[1]), u, atol=1e-12)


def test_grasp_matrix_maps_forces_to_force_and_torque():
    G = grasp_matrix(P)
    f = np.array([0, 0, 1.0, 0, 0, 1.0])  # both contacts push up
    np.testing.assert_allclose(G @ f, [0, 0, 2, 0, 0, 0], atol=1e-12)  # torques cancel
    f = np.array([0, 0, 1.0, 0, 0, -1.0])  # a couple about y
    np.testing.assert_allclose(G @ f, [0, 0, 0, 0, 0.04, 0], atol=1e-12)


def test_nguyen_two_contact_force_closure():
    assert force_closure_two(P[0], N[0], P[1], N[1], 0.5)
    tilt = np.deg2rad(20)  # within atan(0.5) = 26.6 deg
    n1 = np.array([np.cos(tilt), np.sin(tilt), 0])
    assert force_closure_two(P[0], n1, P[1], N[1], 0.5)
    assert not force_closure_two(P[0], n1, P[1], N[1], 0.3)  # atan(0.3) = 16.7 deg
    assert not force_closure_two(P[0], N[0], P[1], N[1], 0.0)  # frictionless: nothing resists a tangential push
    assert not force_closure_two(P[0], N[0], P[0], N[1], 0.5)  # one point is no grasp
    assert not force_closure_two(P[0], -N[0], P[1], -N[1], 0.5)  # pulling, not squeezing


def test_ferrari_canny_needs_soft_fingers_for_two_contacts():
    hard = ferrari_canny_l1(P, N, 0.5, soft_radius_m=0.0, torque_scale=1 / 0.02)
    soft = ferrari_canny_l1(P, N, 0.5, soft_radius_m=0.005, torque_scale=1 / 0.02)
    assert hard == 0.0  # two point contacts cannot resist a torque about their axis
    assert soft > 0.0
    assert ferrari_canny_l1(P, N, 0.8, torque_scale=50) > ferrari_canny_l1(P, N, 0.3, torque_scale=50) > 0
    assert ferrari_canny_l1(P, N, 0.0, torque_scale=50) == 0.0
    # both fingers on one side: the object can slide away
    assert ferrari_canny_l1(np.array([[-0.02, 0, 0], [-0.02, 0.01, 0]]), np.array([[1.0, 0, 0], [1.0, 0, 0]]), 0.5,
                            torque_scale=50) == 0.0


def test_ferrari_canny_of_three_point_contacts_around_a_disc():
    angles = np.deg2rad([90, 210, 330])
    p = 0.02 * np.stack([np.cos(angles), np.sin(angles), np.zeros(3)], 1)
    n = -p / 0.02
    # three frictional point contacts at 120 deg: friction along z resists out-of-plane forces and torques
    q = ferrari_canny_l1(p, n, 0.5, soft_radius_m=0.0, torque_scale=50)
    assert q > 0.0
    assert ferrari_canny_l1(p, n, 0.5, soft_radius_m=0.005, torque_scale=50) >= q


def test_degenerate_wrench_sets_give_zero_not_a_qhull_error():
    assert hull_margin(np.zeros((10, 6))) == 0.0
    assert hull_margin(np.ones((3, 6))) == 0.0
    assert hull_margin(np.full((20, 6), np.nan)) == 0.0
    assert ferrari_canny_l1(np.zeros((2, 3)), N, 0.5) == 0.0  # both contacts at one point
    w = contact_wrenches(P, N, 0.5, soft_radius_m=0.005, torque_scale=50)
    assert w.shape == (2 * (8 + 2), 6)
    flat = w.copy()
    flat[:, 5] = 0
    assert hull_margin(flat) == 0.0  # lies in a hyperplane


def test_box_squeeze_force_matches_the_closed_form_and_the_pyramid_converges():
    mass, mu = 0.2, 0.5
    # gravity in the faces' plane, off the pyramids' edges (so that they are not exact by luck)
    w = gravity_wrench(mass, np.zeros(3), down=(0.0, np.sin(0.3), -np.cos(0.3)))
    exact = optimal_forces(P, N, mu, w, cone="exact")
    assert exact.feasible
    # each finger carries half the weight by friction: f_t = mg/2, f_n = f_t / mu
    expected = mass * G_M_S2 / 2 * np.sqrt(1 + 1 / mu ** 2)
    assert exact.max_force_n == pytest.approx(expected, rel=1e-4)
    G = grasp_matrix(P)
    np.testing.assert_allclose(G @ exact.forces_n.reshape(-1) + w, 0, atol=1e-6)
    errors = []
    for k in (4, 6, 8, 16, 64):
        pyr = optimal_forces(P, N, mu, w, cone="pyramid", k=k)
        assert pyr.feasible and pyr.max_force_n >= exact.max_force_n * (1 - 1e-6)  # the pyramid is inside the cone
        errors.append(pyr.max_force_n - exact.max_force_n)
    assert errors[0] > 0.02 * expected  # four sides: a coarse cone
    assert errors[-1] < 0.002 * expected and errors[-1] < errors[3] < errors[0]


def test_infeasible_grasps_say_so():
    w = gravity_wrench(0.2, np.zeros(3))
    assert not optimal_forces(P, N, 0.0, w).feasible  # frictionless fingers cannot lift
    top = np.array([[-0.01, 0, 0.02], [0.01, 0, 0.02]])
    down = np.array([[0, 0, -1.0], [0, 0, -1.0]])
    res = optimal_forces(top, down, 0.5, w)
    assert not res.feasible and res.max_force_n == np.inf and np.isnan(res.forces_n).all()
    with pytest.raises(ValueError, match="exact' or 'pyramid"):
        optimal_forces(P, N, 0.5, w, cone="square")


def test_a_centre_of_mass_off_the_axis_needs_soft_fingers():
    w = gravity_wrench(0.2, np.array([0.0, 0.015, 0.0]))  # gravity's torque about the grasp axis (x)
    assert not optimal_forces(P, N, 0.5, w).feasible
    soft = optimal_forces(P, N, 0.5, w, torsion_m=0.01)
    assert soft.feasible
    torque = 0.2 * G_M_S2 * 0.015
    assert np.abs(soft.torsion_nm).sum() == pytest.approx(torque, rel=1e-3)


def test_frictionless_contacts_can_still_be_in_form_closure():
    # two frictionless contacts per face of a 40 mm cube, each pair offset so that it resists a turn:
    # x faces about z, y faces about x, z faces about y
    p = []
    for s in (-1, 1):
        for o in (-1, 1):
            p += [[0.02 * s, 0.01 * o, 0.0], [0.0, 0.02 * s, 0.01 * o], [0.01 * o, 0.0, 0.02 * s]]
    p = np.array(p)
    n = -np.sign(p) * (np.abs(p) == 0.02)
    assert ferrari_canny_l1(p, n, 0.0, torque_scale=50) > 0
    keep = p[:, 2] > -0.02  # no contact pushes up from below: the cube falls out
    assert ferrari_canny_l1(p[keep], n[keep], 0.0, torque_scale=50) == 0.0


def test_the_direct_clarabel_program_matches_cvxpy():
    from gripflow.labelers.grasp.forces import max_contact_force

    rng = np.random.default_rng(3)
    w = gravity_wrench(0.08, np.array([0.004, -0.002, 0.001]))
    feasible = 0
    for _ in range(12):
        n = N + rng.normal(0, 0.25, (2, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        p = P + rng.normal(0, 0.003, (2, 3))
        for torsion in (0.0, 0.002):
            ref = optimal_forces(p, n, 0.5, w, torsion_m=torsion)
            got = max_contact_force(p, n, 0.5, w, torsion_m=torsion)
            if ref.feasible:
                feasible += 1
                assert got == pytest.approx(ref.max_force_n, rel=1e-4)
            else:
                assert got == float("inf")
    assert 4 < feasible < 24
