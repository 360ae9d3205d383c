"""The rope in PyBullet, in the shared cell (:mod:`gripflow.collectors.cell`: walls, gripper).

The rope is one multibody chain of capsules whose root is fixed to the world
through a planar joint (prismatic x, prismatic y, revolute z), so it lies on the
plate by construction and steps fast (reduced coordinates: segment lengths are
exact). Plate friction is modelled by the links' damping; every bending joint
holds its shape and resists kinks with a capped motor (see :meth:`RopeSim.relax`).
Self-contact is off: from the bottom camera a crossing is the rope lying over
itself. The gripper is a kinematic body: its closed fingers push the rope when
lowered, and a grasp is a fixed constraint between the gripper and one link.
"""

from __future__ import annotations

import math

import numpy as np

from gripflow.collectors.rope.shape import BEND_LIMIT_RAD
from gripflow.collectors.cell import OBJECT, SOLID, KinematicGripper, build_walls, connect
from gripflow.collectors.cell import pybullet as p
from gripflow.datasets.card_specs import Card

__all__ = ["BEND_LIMIT_RAD", "RopeSim"]

_ROOT_JOINTS = 2  # prismatic x, prismatic y; then one revolute joint per link
_BEND_GAIN = 0.3
_KINK_RAD = 0.12  # a bend this far from its neighbours' mean is a kink
_GRASP_FORCE_N = 5.0


class RopeSim:
    """Physics of one rope episode.

    Parameters
    ----------
    card : Card
        A rope card.
    angles0 : (links,) array
        Initial absolute link angles (rad): link 0's heading, then the chain.
    start_m : (2,) array
        Initial position of the rope's tip end (node 0, the taped end).
    """

    def __init__(self, card: Card, angles0: np.ndarray, start_m: np.ndarray):
        self.card = card
        rope, ws = card.rope, card.workspace
        self.n = rope.links
        self.seg_m = rope.length_m / self.n
        self.radius_m = rope.radius_m
        self.cid = connect(card.sim)
        build_walls(self.cid, ws)
        self.rope = self._build_rope()
        # the rope is only ever pushed by the closed fingers: one box for both
        self.gripper = KinematicGripper(self.cid, card.gripper, closed=True)
        self.grasp_cid: int | None = None
        self.grasp_link = -1
        self._q: np.ndarray | None = None  # joint positions as last read, until the next step
        q = np.concatenate([[start_m[0], start_m[1], angles0[0]], np.diff(angles0)])
        for j, v in enumerate(q):
            p.resetJointState(self.rope, j, float(v), 0.0, physicsClientId=self.cid)
        self._set_friction()
        self.set_gripper(float(start_m[0]), float(start_m[1]), card.gripper.lift_m, 0.0, collide=False)

    # -- building ----------------------------------------------------------------------------
    def _build_rope(self) -> int:
        rope, seg, r = self.card.rope, self.seg_m, self.radius_m
        # collision shapes are placed in the link frame (at the joint); constraints in the COM frame
        along_x = p.getQuaternionFromEuler([0, math.pi / 2, 0])
        capsule = p.createCollisionShape(p.GEOM_CAPSULE, radius=r, height=max(seg - 2 * r, 1e-4),
                                         collisionFramePosition=[seg / 2, 0, 0],
                                         collisionFrameOrientation=along_x,
                                         physicsClientId=self.cid)
        m = rope.mass_kg / self.n
        n_links = _ROOT_JOINTS + self.n
        masses = [m * 0.5] * _ROOT_JOINTS + [m] * self.n
        shapes = [-1] * _ROOT_JOINTS + [capsule] * self.n
        positions = [[0, 0, 0]] * (_ROOT_JOINTS + 1) + [[seg, 0, 0]] * (self.n - 1)
        inertial = [[0, 0, 0]] * _ROOT_JOINTS + [[seg / 2, 0, 0]] * self.n
        types = [p.JOINT_PRISMATIC, p.JOINT_PRISMATIC] + [p.JOINT_REVOLUTE] * self.n
        axes = [[1, 0, 0], [0, 1, 0]] + [[0, 0, 1]] * self.n
        body = p.createMultiBody(
            baseMass=0, baseCollisionShapeIndex=-1, basePosition=[0, 0, r],
            linkMasses=masses, linkCollisionShapeIndices=shapes, linkVisualShapeIndices=[-1] * n_links,
            linkPositions=positions, linkOrientations=[[0, 0, 0, 1]] * n_links,
            linkInertialFramePositions=inertial, linkInertialFrameOrientations=[[0, 0, 0, 1]] * n_links,
            linkParentIndices=list(range(n_links)), linkJointTypes=types, linkJointAxis=axes,
            physicsClientId=self.cid)
        for link in range(n_links):
            p.changeDynamics(body, link, linearDamping=rope.damping, angularDamping=rope.damping,
                             lateralFriction=rope.friction, jointDamping=0.0, physicsClientId=self.cid)
            # group 2 collides with group 1 (walls, gripper) only: no rope-rope pairs in the broadphase
            p.setCollisionFilterGroupMask(body, link, OBJECT, SOLID, physicsClientId=self.cid)
        return body

    def _set_friction(self) -> None:
        # The root slides freely: friction motors there fight the grasp in the solver and make
        # the held point lag; the links' damping stands in for plate friction instead.
        joints = list(range(_ROOT_JOINTS + 1))
        p.setJointMotorControlArray(self.rope, joints, p.VELOCITY_CONTROL, targetVelocities=[0.0] * len(joints),
                                    forces=[0.0] * len(joints), physicsClientId=self.cid)
        for j in range(_ROOT_JOINTS + 1, _ROOT_JOINTS + self.n):
            p.changeDynamics(self.rope, j, jointLowerLimit=-BEND_LIMIT_RAD, jointUpperLimit=BEND_LIMIT_RAD,
                             physicsClientId=self.cid)
        self.relax()

    def relax(self) -> None:
        """Hold every bend where it is, but pull kinks towards the mean of their neighbours.

        A bend within ``_KINK_RAD`` of its neighbours' mean is held (the rope keeps
        the shape it is left in, as a cotton rope on a plate does); a sharper kink
        is pulled back to that band, with up to ``rope.bend_friction_nm`` per joint.
        Call once per recorded pose.
        """
        bends = self.joint_positions()[_ROOT_JOINTS + 1:]
        padded = np.concatenate([[bends[0]], bends, [bends[-1]]])
        mean = 0.5 * (padded[:-2] + padded[2:])
        targets = mean + np.minimum(np.maximum(bends - mean, -_KINK_RAD), _KINK_RAD)
        joints = list(range(_ROOT_JOINTS + 1, _ROOT_JOINTS + self.n))
        p.setJointMotorControlArray(self.rope, joints, p.POSITION_CONTROL, targetPositions=targets.tolist(),
                                    forces=[self.card.rope.bend_friction_nm] * len(joints),
                                    positionGains=[_BEND_GAIN] * len(joints), velocityGains=[1.0] * len(joints),
                                    physicsClientId=self.cid)

    # -- state -------------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        """(2 + links,) generalised coordinates: root x, root y, link-0 heading, then bends (read-only).

        Read from PyBullet once per state: the array is kept until the next :meth:`step`.
        """
        if self._q is None:
            states = p.getJointStates(self.rope, range(_ROOT_JOINTS + self.n), physicsClientId=self.cid)
            self._q = np.array([s[0] for s in states])
            self._q.flags.writeable = False
        return self._q

    def centreline_m(self) -> np.ndarray:
        """(links + 1, 3) rope centreline from the taped tip (index 0) to the other end, metres."""
        q = self.joint_positions()
        angles = np.cumsum(q[_ROOT_JOINTS:])
        steps = self.seg_m * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        xy = np.vstack([q[:2], q[:2] + np.cumsum(steps, axis=0)])
        return np.column_stack([xy, np.full(len(xy), self.radius_m)])

    def set_gripper(self, x: float, y: float, z: float, theta: float, *, collide: bool) -> None:
        """Place the kinematic gripper; ``collide`` turns its fingers' contact with the rope on or off."""
        quat = self.gripper.place(x, y, z, theta, collide=collide)
        if self.grasp_cid is not None:
            p.changeConstraint(self.grasp_cid, jointChildPivot=[x, y, self.radius_m], jointChildFrameOrientation=quat,
                               maxForce=_GRASP_FORCE_N, erp=0.9, physicsClientId=self.cid)

    def grasp(self, arc_m: float, gripper_xy: tuple[float, float], theta: float) -> int:
        """Hold the rope at arc length ``arc_m`` from the tip; returns the link index held."""
        link = int(np.clip(arc_m // self.seg_m, 0, self.n - 1))
        local = arc_m - link * self.seg_m  # constraint frames are relative to the link's centre of mass
        pts = self.centreline_m()
        d = pts[link + 1] - pts[link]
        heading = math.atan2(d[1], d[0])
        rel = p.getQuaternionFromEuler([0, 0, theta - heading])
        self.grasp_cid = p.createConstraint(
            self.rope, _ROOT_JOINTS + link, -1, -1, p.JOINT_FIXED, [0, 0, 0], parentFramePosition=[local - self.seg_m / 2, 0, 0],
            childFramePosition=[gripper_xy[0], gripper_xy[1], self.radius_m], parentFrameOrientation=rel,
            childFrameOrientation=p.getQuaternionFromEuler([0, 0, theta]), physicsClientId=self.cid)
        p.changeConstraint(self.grasp_cid, maxForce=_GRASP_FORCE_N, erp=0.9, physicsClientId=self.cid)
        self.grasp_link = link
        return link

    def release(self) -> None:
        """Let go of the rope."""
        if self.grasp_cid is not None:
            p.removeConstraint(self.grasp_cid, physicsClientId=self.cid)
        self.grasp_cid = None
        self.grasp_link = -1

    def step(self, n: int) -> None:
        self._q = None
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.cid)

    def close(self) -> None:
        if self.cid is not None and p.isConnected(self.cid):
            p.disconnect(self.cid)
        self.cid = None
