"""The compiled two-contact Ferrari–Canny against two independent answers: Qhull's hull, and brute force over
every 6-subset of the wrenches (a subset spans a facet when every wrench lies on one side of it)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gripflow.labelers.grasp.contacts import contact_wrenches
from gripflow.labelers.grasp.quality import force_closure_two, hull_margin
from gripflow.labelers.grasp.wrench_kernel import ferrari_canny_two, robust_two, two_contact_wrenches

SUBSETS = np.array(list(itertools.combinations(range(20), 6)))


def brute_margin(w: np.ndarray) -> float:
    """The origin's distance to the nearest facet, from every hyperplane through 6 of the 20 wrenches."""
    pts = w[SUBSETS]
    diff = pts[:, 1:] - pts[:, :1]  # (C, 5, 6): the hyperplane's directions
    _, s, vt = np.linalg.svd(diff)
    spans = s[:, -1] > 1e-9 * s[:, 0]  # 5 independent directions: the 6 points span a hyperplane
    u = vt[spans, -1, :]  # its unit normal
    b = np.einsum("cj,cj->c", u, pts[spans, 0])
    side = w @ u.T - b
    tol = 1e-9 * np.abs(w).max()
    below, above = (side <= tol).all(0), (side >= -tol).all(0)
    return max(0.0, float(np.concatenate([b[below], -b[above]]).min()))


def _kernel(p, n, mu, c, scale=1000.0):
    return ferrari_canny_two(two_contact_wrenches(p, n, mu, 8, 0.005, c, scale), 8)


def _draws(count, seed):
    """Random jaw contacts about a 40 mm wide object: near-antipodal, tilted, off-centre, some with no closure."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        half = rng.uniform(0.005, 0.025)
        centre = rng.normal(0, 0.01, 3)
        p = np.stack([centre - half * axis, centre + half * axis]) + rng.normal(0, 0.002, (2, 3))
        n = np.stack([axis, -axis]) + rng.normal(0, rng.choice([0.0, 0.2, 0.6]), (2, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        yield p, n, float(rng.uniform(0.1, 0.9)), rng.normal(0, 0.005, 3)


def test_matches_brute_force_and_qhull_on_random_grasps():
    inside = 0
    for p, n, mu, c in _draws(40, 0):
        w = contact_wrenches(p, n, mu, k=8, soft_radius_m=0.005, center_m=c, torque_scale=1000.0)
        truth = brute_margin(w)
        got = _kernel(p, n, mu, c)
        assert got == pytest.approx(truth, rel=1e-5, abs=1e-12)
        assert got == pytest.approx(max(0.0, hull_margin(w)), rel=1e-5, abs=1e-12)
        inside += got > 0
        # the robust kernel scores a draw without Nguyen's closure 0 (the hull's free torsion points can give
        # such a draw a sliver of margin, never near the label threshold); any other draw as the hull
        closure = force_closure_two(p[0], n[0], p[1], n[1], mu)
        robust = robust_two(p[None], n[None], np.array([True]), np.array([mu]), 8, 0.005, c, 1000.0)
        assert robust == (got if closure else 0.0)
        assert closure or got < 2e-4
    assert 8 < inside < 36  # both kinds of case were drawn


def test_exactly_antipodal_contacts_and_the_origin_on_the_boundary():
    p = np.array([[-0.02, 0.0, 0.01], [0.02, 0.0, 0.01]])
    n = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])  # n2 = -n1: the torsion points coincide in pairs
    c = np.zeros(3)
    w = contact_wrenches(p, n, 0.5, k=8, soft_radius_m=0.005, center_m=c, torque_scale=1000.0)
    assert _kernel(p, n, 0.5, c) == pytest.approx(brute_margin(w), rel=1e-9)
    assert brute_margin(w) > 0
    # the contact line on the pyramid's surface (tilted by exactly an edge's angle): the origin on a facet
    tilt = np.arctan(0.5)
    n_edge = np.array([[np.cos(tilt), np.sin(tilt), 0.0], [-1.0, 0.0, 0.0]])
    assert _kernel(p, n_edge, 0.5, c) == pytest.approx(0.0, abs=1e-12)


def test_degenerate_sets_score_zero():
    c = np.zeros(3)
    p = np.zeros((2, 3))  # both jaws at one point: no lever arm, the set is flat
    n = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    assert _kernel(p, n, 0.5, c) == 0.0
    assert ferrari_canny_two(np.full((20, 6), np.nan), 8) == 0.0
