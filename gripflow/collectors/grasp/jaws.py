"""The parallel jaws as physics: two dynamic finger boxes, each held by a constraint that drives it to a target
with a bounded force, so that closing on an object squeezes it with at most that force.

Used by the physical trials (:mod:`.trial`) and the grasping environment (:mod:`gripflow.envs.grasp`).
"""

from __future__ import annotations

import math

import numpy as np

from gripflow.collectors.cell import OBJECT, SOLID, pybullet as p

__all__ = ["FINGER_HEIGHT_M", "FINGER_MASS_KG", "Jaws"]

FINGER_HEIGHT_M = 0.03
FINGER_MASS_KG = 0.05


class Jaws:
    """Two finger boxes (``finger_thickness_m`` along the jaw axis, ``finger_width_m`` across, 3 cm tall).

    Parameters
    ----------
    cid : int
        The physics client.
    grasps : GraspsSpec
        The card's gripper.
    friction : float
        The fingers' own coefficient (PyBullet multiplies it by the touched body's).
    yaw : float
        The jaw axis' initial turn about z (rad).
    """

    def __init__(self, cid: int, grasps, *, friction: float, yaw: float = 0.0, collide: bool = True):
        self.cid, self.grasps = cid, grasps
        half = [grasps.finger_thickness_m / 2, grasps.finger_width_m / 2, FINGER_HEIGHT_M / 2]
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        quat = p.getQuaternionFromEuler([0, 0, yaw])
        self.bodies, self.joints = [], []
        for _ in range(2):
            b = p.createMultiBody(FINGER_MASS_KG, shape, basePosition=[0, 0, 0.5], baseOrientation=quat,
                                  physicsClientId=cid)
            p.changeDynamics(b, -1, lateralFriction=friction, spinningFriction=0.002, physicsClientId=cid)
            if collide:
                # in the objects' group, so that the plate and walls (which collide with objects only) stop them too
                p.setCollisionFilterGroupMask(b, -1, OBJECT, OBJECT | SOLID, physicsClientId=cid)
            self.joints.append(p.createConstraint(b, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], [0, 0, 0.5],
                                                  childFrameOrientation=quat, physicsClientId=cid))
            self.bodies.append(b)

    @staticmethod
    def targets(centre_m, yaw: float, half_m: float) -> np.ndarray:
        """(2, 3) the two fingers' centres: ``half_m`` either side of ``centre_m`` along the axis at ``yaw``."""
        axis = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        c = np.asarray(centre_m, np.float64)
        return np.stack([c - half_m * axis, c + half_m * axis])

    def put(self, centre_m, yaw: float, half_m: float) -> None:
        """Place both fingers at once (no physics), and aim their constraints there."""
        quat = p.getQuaternionFromEuler([0, 0, yaw])
        for b, pos in zip(self.bodies, self.targets(centre_m, yaw, half_m)):
            p.resetBasePositionAndOrientation(b, pos.tolist(), quat, physicsClientId=self.cid)
            p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)
        self.drive(centre_m, yaw, half_m, 1e3)

    def drive(self, centre_m, yaw: float, half_m: float, force_n: float) -> None:
        """Aim both fingers at ``half_m`` either side of ``centre_m`` (their centres), pushing with at most
        ``force_n`` each."""
        quat = p.getQuaternionFromEuler([0, 0, yaw])
        # :meth:`targets`' arithmetic in plain floats (the same operations, so the same numbers): this runs every
        # physics step of the grasping environment
        c, s = math.cos(yaw), math.sin(yaw)
        x, y, z = (float(v) for v in centre_m)
        for joint, sign in zip(self.joints, (-1.0, 1.0)):
            dx, dy = half_m * c, half_m * s
            pos = [x - dx, y - dy, z] if sign < 0 else [x + dx, y + dy, z]
            p.changeConstraint(joint, jointChildPivot=pos, jointChildFrameOrientation=quat, maxForce=force_n,
                               physicsClientId=self.cid)

    def positions(self) -> np.ndarray:
        """(2, 3) the fingers' centres now (m)."""
        return np.array([p.getBasePositionAndOrientation(b, physicsClientId=self.cid)[0] for b in self.bodies])

    def touching(self, body: int) -> tuple[bool, bool]:
        """Whether each finger touches ``body``."""
        return tuple(len(p.getContactPoints(body, f, physicsClientId=self.cid)) > 0 for f in self.bodies)
