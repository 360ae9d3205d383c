"""The shared cell in PyBullet: walls where the card puts them, the plate's top at z = 0, the gripper's fingers."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.collectors.cell import OBJECT, SOLID, KinematicGripper, build_plate, build_walls, connect, pybullet as p
from gripflow.collectors.gripper import finger_centres_m
from gripflow.datasets import load_card


@pytest.fixture()
def cell():
    card = load_card("rope-standard")
    cid = connect(card.sim)
    yield card, cid
    p.disconnect(cid)


def test_walls_bound_the_enclosure_and_the_plate_lies_under_it(cell):
    card, cid = cell
    ws = card.workspace
    walls = build_walls(cid, ws)
    lo = np.min([p.getAABB(w, physicsClientId=cid)[0] for w in walls], axis=0)
    hi = np.max([p.getAABB(w, physicsClientId=cid)[1] for w in walls], axis=0)
    inner_x = sorted({round(p.getAABB(w, physicsClientId=cid)[i][0], 4) for w in walls for i in (0, 1)})
    assert lo[0] < ws.enclosure_x_m[0] and hi[0] > ws.enclosure_x_m[1]
    assert ws.enclosure_x_m[0] in [pytest.approx(v, abs=2e-3) for v in inner_x]
    plate = build_plate(cid, ws)
    top = p.getAABB(plate, physicsClientId=cid)[1][2]
    assert top == pytest.approx(0.0, abs=2e-3)


@pytest.mark.parametrize("opening", [0.0, 0.5, 1.0])
def test_each_finger_is_its_own_body_moved_apart_by_the_opening(cell, opening):
    card, cid = cell
    g = KinematicGripper(cid, card.gripper)
    assert len(g.bodies) == 2
    g.place(0.1, 0.08, 0.0, 0.7, opening, collide=True)
    centres = np.array([p.getBasePositionAndOrientation(b, physicsClientId=cid)[0][:2] for b in g.bodies])
    np.testing.assert_allclose(centres, finger_centres_m(card.gripper, 0.1, 0.08, 0.7, opening), atol=1e-9)
    gap = np.linalg.norm(centres[1] - centres[0]) - card.gripper.finger_width_m
    assert gap == pytest.approx(opening * card.gripper.max_opening_m, abs=1e-9)


def test_fingers_push_an_object_only_while_they_collide(cell):
    card, cid = cell
    build_plate(cid, card.workspace)
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.01, 0.01, 0.01], physicsClientId=cid)
    box = p.createMultiBody(0.05, shape, basePosition=[0.1, 0.08, 0.0101], physicsClientId=cid)
    p.setCollisionFilterGroupMask(box, -1, OBJECT, SOLID, physicsClientId=cid)
    g = KinematicGripper(cid, card.gripper)
    for collide, moved in ((False, False), (True, True)):
        start = np.array(p.getBasePositionAndOrientation(box, physicsClientId=cid)[0])
        for k in range(40):  # the closed fingers sweep through the box along x
            g.place(0.07 + 0.0015 * k, 0.08, 0.001, 0.0, 0.0, collide=collide)
            p.stepSimulation(physicsClientId=cid)
        shift = np.linalg.norm(np.array(p.getBasePositionAndOrientation(box, physicsClientId=cid)[0]) - start)
        assert (shift > 0.005) == moved, (collide, shift)


def test_the_closed_block_is_both_closed_fingers(cell):
    card, cid = cell
    g = KinematicGripper(cid, card.gripper, closed=True)
    assert len(g.bodies) == 1
    g.place(0.1, 0.08, 0.0, 0.0, collide=False)
    lo, hi = p.getAABB(g.body, physicsClientId=cid)
    assert hi[1] - lo[1] == pytest.approx(2 * card.gripper.finger_width_m + 0.001, abs=2e-3)
