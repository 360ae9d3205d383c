"""The pushed object's physics: still when untouched, the plate's friction the card's limit surface, pushes that
translate through the centre of mass and turn off it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gripflow.collectors.push.sim import PushSim, support_points_m, support_weights
from gripflow.datasets import load_card
from gripflow.datasets.geometry import inside_polygon
from gripflow.datasets.push.card import footprint_m

CUBE = load_card("push-cube")
G = 9.81


@pytest.fixture()
def cube():
    return PushSim(CUBE, np.array([0.11, 0.08, 0.0]), np.zeros(2), 0.35, 0.25)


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
    w = cube.friction_wrench([0.02, 0.0, 0.0])
    assert w[0] == pytest.approx(-0.35 * m * G, rel=1e-9) and abs(w[1]) < 1e-12 and abs(w[2]) < 1e-12
    w = cube.friction_wrench([0.0, 0.0, 0.5])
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


def _push_in_object_frame(card, turn, y_m, angle, com=(0.0, 0.0), mu_pusher=0.25, steps=200):
    """The same push in the object's frame (from its -x face at height y_m, ``angle`` off its normal) with the
    object turned ``turn`` in the world; returns the motion in its frame and the last step's twist."""
    c, s = math.cos(turn), math.sin(turn)
    rot = np.array([[c, -s], [s, c]])
    origin = np.array([0.11, 0.08])
    sim = PushSim(card, np.array([*origin, turn]), np.array(com), 0.35, mu_pusher)
    a, b = card.gripper.finger_length_m / 2, card.gripper.finger_width_m + 0.0005
    reach = a * math.cos(angle) + b * abs(math.sin(angle))  # the block's front corner, square to the push
    start = np.array([-0.015 - reach - 0.001, y_m])
    d = np.array([math.cos(angle), math.sin(angle)])
    before = sim.pose()
    for k in range(1, steps + 1):
        before = sim.pose()
        at = origin + rot @ (start + d * 1e-4 * k)
        sim.set_gripper(at[0], at[1], 0.001, turn + angle, collide=True)  # as a push's: its face square to the push
        sim.step(1)
    after = sim.pose()
    return rot.T @ (after[:2] - origin), after[2] - turn, (after - before), sim


def test_a_push_is_the_same_push_whatever_the_objects_turn_in_the_world():
    """The plate's friction is the limit surface in the object's frame: the world's axes play no part."""
    for y_m, angle in ((0.0, 0.0), (0.006, 0.3), (-0.01, -0.9)):
        ref = _push_in_object_frame(CUBE, 0.0, y_m, angle)
        for turn in (0.4, 2.5):
            got = _push_in_object_frame(CUBE, turn, y_m, angle)
            np.testing.assert_allclose(got[0], ref[0], atol=1e-7)
            assert got[1] == pytest.approx(ref[1], abs=1e-6)


def test_a_point_push_balances_the_plates_friction_inside_the_cone():
    """A disc touches the block at one point: the plate's friction for the disc's twist is a force through that
    point (no moment about it), inside the pusher's friction cone when it sticks, on its edge when it slides."""
    disc = load_card("push-cylinder")
    r = disc.push_object.radius_m
    for angle, mu, sticks in ((0.1, 0.5, True), (0.8, 0.25, False)):
        sim = PushSim(disc, np.array([0.11, 0.08, 0.0]), np.array([0.0, 0.004]), 0.35, mu)
        half = disc.gripper.finger_width_m + 0.0005
        start = np.array([0.11 - r - half - 0.001, 0.08])
        d = np.array([math.cos(angle), math.sin(angle)])
        for k in range(1, 80):
            before = sim.pose()
            at = start + d * 2e-4 * k
            sim.set_gripper(at[0], at[1], 0.001, math.pi / 2, collide=True)  # the block's face along y
            sim.step(1)
        c = sim.contact()
        assert c is not None and c.sticking == int(sticks)
        w = sim.friction_wrench(sim.pose() - before)
        arm = c.point_m - sim.pose()[:2]
        moment_about_contact = w[2] - (arm[0] * w[1] - arm[1] * w[0])
        assert abs(moment_about_contact) < 1e-3 * np.hypot(w[0], w[1]) * r
        force = -w[:2]  # the pusher's force on the disc balances the plate's
        along, across = force @ c.normal, abs(force @ np.array([-c.normal[1], c.normal[0]]))
        assert along > 0 and along == pytest.approx(c.force_n, rel=1e-3)
        if sticks:
            assert across < mu * along
        else:
            assert across == pytest.approx(mu * along, rel=1e-3)


def test_a_jam_against_a_wall_is_caught_as_unphysical():
    """The fingers press the object on into a wall: the wall pushes back, the object cannot pass through both,
    and the workcell's check names the squeeze."""
    from gripflow.collectors.push.workcell import check_object, object_polygon_m

    x_hi = CUBE.workspace.enclosure_x_m[1]
    sim = PushSim(CUBE, np.array([x_hi - 0.0155, 0.08, 0.0]), np.zeros(2), 0.35, 0.25)
    half = CUBE.gripper.finger_width_m + 0.0005
    x = x_hi - 0.0155 - 0.015 - half - 0.001
    poly = object_polygon_m(footprint_m(CUBE.push_object), sim.pose())
    for _ in range(100):
        x += 1e-4
        sim.set_gripper(x, 0.08, 0.001, math.pi / 2, collide=True)
        sim.step(1)
        if _ == 10:  # touching, not yet squeezed: a hair of penalty only
            assert sim.take_deepest_m() < 1e-6
    pose = sim.pose()
    poly = object_polygon_m(footprint_m(CUBE.push_object), pose)
    assert "jammed" in check_object(poly, None, pose, CUBE, 0.1, sim.take_deepest_m())
    assert sim.take_deepest_m() == 0.0  # taken: the count starts again


def test_a_corner_of_the_fingers_at_a_corner_of_the_object_pushes_at_the_sliding_force():
    """The block's edge level with the cube's (within a step's travel of its corner): the contacts are found
    before the block moves, so it meets the face it pushes, never the side beside it, and the force on the
    object stays the plate's friction (a wrong face would pinch it with many times that)."""
    m = CUBE.push_object.mass_kg
    a, b = CUBE.gripper.finger_length_m / 2, CUBE.gripper.finger_width_m + 0.0005
    turns = []
    for off in (2e-4, 5e-5, -5e-5, -2e-4):
        sim = PushSim(CUBE, np.array([0.11, 0.08, 0.0]), np.zeros(2), 0.35, 0.25)
        y, x = 0.08 - 0.015 + b + off, 0.11 - 0.015 - a - 0.001
        forces = []
        for _ in range(60):
            x += 2e-4
            sim.set_gripper(x, y, 0.001, 0.0, collide=True)
            sim.step(1)
            c = sim.contact()
            forces.append(c.force_n if c else 0.0)
        assert max(forces) < 1.02 * 0.35 * m * G
        turns.append(sim.pose()[2])
    assert np.all(np.diff(turns) > 0)  # the turn changes smoothly with where the block meets the face
    assert max(turns) - min(turns) < 0.03


def test_an_outline_of_many_corners_squeezed_against_a_wall_is_squeezed_evenly():
    """A user's polygon may have many corners: every corner near a wall is a contact, none dropped for room.
    Squeezed square against the wall by the fingers across its whole top, a long bar sinks evenly and does not
    turn (a fixed buffer of 64 dropped its last wall contacts here, and it turned 0.004 rad into the wall)."""
    from gripflow.datasets.push.quasistatic_kernel import quasi_static_step

    xs = np.linspace(-0.02, 0.02, 41)
    foot = np.concatenate([np.stack([xs, np.full(41, -0.005)], 1), np.stack([xs[::-1], np.full(41, 0.005)], 1)])
    gx, gy = np.meshgrid(np.linspace(-0.018, 0.018, 10), np.linspace(-0.004, 0.004, 3))
    sup = np.stack([gx.ravel(), gy.ravel()], 1)
    limits = np.full(len(sup), 0.5 * 0.02 * 9.81 / len(sup))
    walls = np.array([0.0, 0.22, 0.0, 0.16])
    pose = np.array([0.1, 0.0055, 0.0])  # the bottom edge 0.5 mm above the wall at y = 0
    top = pose[1] + 0.005 + 0.006  # the block's centre with its face on the top edge
    b0, b1 = np.array([0.1, top + 0.0002, 0.0]), np.array([0.1, top - 0.001, 0.0])  # driven 1 mm down
    out = np.zeros(11)
    quasi_static_step(pose, foot, 0.0, sup, limits, b0, b1, np.array([0.03, 0.006]), True, walls, 0.5, 0.5,
                      np.zeros(3), out)
    after = pose + out[:3]
    bottom = after[1] + np.sin(after[2]) * foot[:41, 0] + np.cos(after[2]) * foot[:41, 1]
    assert out[9] > 0 and abs(out[2]) < 1e-9  # the wall holds it, and it does not turn
    assert bottom.max() - bottom.min() < 1e-9 and bottom.min() < 0  # squeezed (a jam), evenly


def test_an_outline_of_many_corners_along_a_wall_keeps_every_contact():
    """A user's polygon may have many corners: each one near a wall is a contact, none dropped for room."""
    from gripflow.datasets.push.quasistatic_kernel import _contacts, contact_capacity

    xs = np.linspace(-0.02, 0.02, 41)
    foot = np.concatenate([np.stack([xs, np.full(41, -0.005)], 1), np.stack([xs[::-1], np.full(41, 0.005)], 1)])
    walls = np.array([0.0, 0.22, 0.0, 0.16])
    pose = np.array([0.1, 0.0059, 0.0])  # the bottom edge 0.9 mm above the wall at y = 0
    cs = np.empty((contact_capacity(len(foot)), 8))
    block = np.array([0.1, 0.0059 + 0.005 + 0.006 + 0.0005, 0.0])  # the block's face 0.5 mm above the top edge
    n, pushers = _contacts(pose, foot, 0.0, block, block, np.array([0.03, 0.006]), True, walls, 0.5, 0.5, cs)
    assert n - pushers == 41 and pushers >= 41 and n > 64  # 64 was the old fixed room
    assert n <= contact_capacity(len(foot))
