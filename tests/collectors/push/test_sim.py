"""The pushed object's physics: still when untouched, the plate's friction the card's limit surface, pushes that
translate through the centre of mass and turn off it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gripflow.collectors.cell import pybullet as p
from gripflow.collectors.push.sim import PushSim, support_points_m, support_weights
from gripflow.datasets import load_card
from gripflow.datasets.geometry import inside_polygon
from gripflow.datasets.push.card import footprint_m

CUBE = load_card("push-cube")
G = 9.81


@pytest.fixture()
def cube():
    s = PushSim(CUBE, np.array([0.11, 0.08, 0.0]), np.zeros(2), 0.35, 0.25)
    yield s
    s.close()


def test_an_untouched_object_does_not_creep(cube):
    before = cube.pose()
    cube.step(800)
    np.testing.assert_array_equal(cube.pose(), before)


def test_the_support_follows_the_pressure_and_balances_the_centre_of_mass():
    for name in ("push-cube", "push-t", "push-cylinder"):
        card = load_card(name)
        pts = support_points_m(card)
        assert len(pts) >= card.push_object.support_points and inside_polygon(footprint_m(card.push_object), pts).all()
        com = np.array(card.push_object.com_m) + [0.002, -0.001]
        w = support_weights(pts, com)
        assert (w >= 0).all() and w.sum() == pytest.approx(1.0)
        np.testing.assert_allclose(w @ pts, com, atol=1e-9)
    rim = load_card("push-cube", overrides={"push_object.pressure": "rim", "push_object.support_points": 40})
    pts = support_points_m(rim)
    half = 0.015
    assert len(pts) == 40 and (np.abs(pts) < half).all()  # inside, on a ring 1 mm in from the outline
    assert np.allclose(np.abs(pts).max(axis=1), half - 0.001, atol=1e-3)


def test_the_plates_friction_is_the_limit_surface_of_a_uniform_pressure(cube):
    """Sliding: the force is mu m g; spinning about the centre: the torque is mu m g c with c the mean distance of
    the footprint from its centre, (a / 6)(sqrt 2 + ln(1 + sqrt 2)) for a square of side a."""
    m = CUBE.push_object.mass_kg
    p.resetJointState(cube.body, 0, 0.11, 0.02, physicsClientId=cube.cid)
    cube._q = None
    w = cube.friction_wrench()
    assert w[0] == pytest.approx(-0.35 * m * G, rel=1e-9) and abs(w[1]) < 1e-12 and abs(w[2]) < 1e-12
    p.resetJointState(cube.body, 0, 0.11, 0.0, physicsClientId=cube.cid)
    p.resetJointState(cube.body, 2, 0.0, 0.5, physicsClientId=cube.cid)
    cube._q = None
    w = cube.friction_wrench()
    a = 0.03
    c = a / 6 * (math.sqrt(2) + math.log(1 + math.sqrt(2)))
    assert np.hypot(w[0], w[1]) < 1e-9
    assert -w[2] == pytest.approx(0.35 * m * G * c, rel=0.03)  # the grid's cells stand for the whole face


def _push(sim, y, steps=300, dt=0.005, speed=0.02):
    x = 0.11 - 0.015 - 0.006 - 0.002
    for _ in range(steps):
        x += speed * dt
        sim.set_gripper(x, y, 0.001, 0.0, collide=True)
        sim.step(1)


def test_a_push_through_the_centre_of_mass_translates_at_the_sliding_force(cube):
    _push(cube, 0.08)
    pose = cube.pose()
    assert pose[0] - 0.11 == pytest.approx(0.02 * 1.5 - 0.002, abs=2e-3) and abs(pose[2]) < 1e-3
    c = cube.contact()
    assert c is not None and c.normal == pytest.approx([1.0, 0.0], abs=1e-6)
    assert c.force_n == pytest.approx(0.35 * CUBE.push_object.mass_kg * G, rel=0.05) and c.sticking == 1


def test_a_push_off_the_centre_of_mass_turns_the_object_away(cube):
    _push(cube, 0.093)  # the fingers meet the face's upper end only
    pose = cube.pose()
    assert pose[2] < -0.2 and pose[0] > 0.11  # it turns clockwise, away from the push, and moves on
