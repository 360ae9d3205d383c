"""The workcell's physical parts every task shares, in PyBullet (DIRECT mode): the engine, the enclosure
walls, the plate and the kinematic CloudGripper gripper with its fingers as collision bodies.

Collision groups: :data:`SOLID` (walls, plate, gripper) and :data:`OBJECT` (what a
task puts on the plate). A task's bodies collide with the solid group; solids
never collide with each other.
"""

from __future__ import annotations

import math
import os

from gripflow.collectors.gripper import finger_centres_m
from gripflow.datasets.card_specs import GripperSpec, SimSpec, WorkspaceSpec

__all__ = ["OBJECT", "SOLID", "KinematicGripper", "build_plate", "build_walls", "connect", "pybullet"]

SOLID, OBJECT = 1, 2
_MIN_WALL_M = 0.05
_FINGER_HEIGHT_M = 0.03
_PLATE_THICKNESS_M = 0.01


def _quiet_import():
    """Import pybullet without its "build time" banner, which it prints to stderr from C."""
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


pybullet = p = _quiet_import()


def connect(sim: SimSpec) -> int:
    """A new DIRECT physics client, gravity off, stepped as the card's ``[sim]`` says; returns its id.

    Gravity is off because every task's objects lie on the plate (a task that lifts turns it on).
    """
    cid = p.connect(p.DIRECT)
    p.resetSimulation(physicsClientId=cid)
    p.setGravity(0, 0, 0, physicsClientId=cid)
    p.setPhysicsEngineParameter(fixedTimeStep=sim.dt_s, numSolverIterations=sim.solver_iterations,
                                deterministicOverlappingPairs=1, contactERP=0.9, erp=0.9, collisionFilterMode=0,
                                physicsClientId=cid)
    return cid


def build_walls(cid: int, ws: WorkspaceSpec) -> list[int]:
    """The four enclosure walls as static boxes (solid group); their inner faces bound the workspace.

    The collision walls are at least 5 cm thick whatever ``wall_thickness_m`` says: an object
    pressed hard into a thin one can tunnel through it in one step.
    """
    (x0, x1), (y0, y1) = ws.enclosure_x_m, ws.enclosure_y_m
    t, h = max(ws.wall_thickness_m, _MIN_WALL_M), ws.wall_height_m
    cx, cy, lx, ly = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2 + t, (y1 - y0) / 2 + t
    walls = [([cx, y0 - t / 2], [lx, t / 2]), ([cx, y1 + t / 2], [lx, t / 2]),
             ([x0 - t / 2, cy], [t / 2, ly]), ([x1 + t / 2, cy], [t / 2, ly])]
    bodies = []
    for (px, py), (hx, hy) in walls:
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[hx, hy, h / 2], physicsClientId=cid)
        wall = p.createMultiBody(0, shape, basePosition=[px, py, h / 2], physicsClientId=cid)
        # static bodies default to a filter group an object's mask leaves out: set both explicitly
        p.setCollisionFilterGroupMask(wall, -1, SOLID, OBJECT, physicsClientId=cid)
        bodies.append(wall)
    return bodies


def build_plate(cid: int, ws: WorkspaceSpec, *, friction: float = 0.5) -> int:
    """The clear plate as a static box whose top face is ``z = 0``, under the whole enclosure (solid group)."""
    (x0, x1), (y0, y1) = ws.enclosure_x_m, ws.enclosure_y_m
    half = [(x1 - x0) / 2 + _MIN_WALL_M, (y1 - y0) / 2 + _MIN_WALL_M, _PLATE_THICKNESS_M / 2]
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    plate = p.createMultiBody(0, shape, basePosition=[(x0 + x1) / 2, (y0 + y1) / 2, -_PLATE_THICKNESS_M / 2],
                              physicsClientId=cid)
    p.changeDynamics(plate, -1, lateralFriction=friction, physicsClientId=cid)
    p.setCollisionFilterGroupMask(plate, -1, SOLID, OBJECT, physicsClientId=cid)
    return plate


class KinematicGripper:
    """The CloudGripper head as kinematic collision bodies: placed, never pushed back.

    Parameters
    ----------
    cid : int
        The physics client.
    spec : GripperSpec
    closed : bool
        ``True`` for a task whose gripper only ever touches objects closed (the rope's pushes):
        the two closed fingers are one box, ``2 * finger_width_m`` (+1 mm) across. ``False``
        gives each finger its own box, moved apart by the opening.

    Each finger box is ``finger_length_m`` along the gripper's x axis, ``finger_width_m``
    across and 3 cm tall, its bottom face at the pose's ``z``.
    """

    def __init__(self, cid: int, spec: GripperSpec, *, closed: bool = False):
        self.cid, self.spec, self.closed = cid, spec, closed
        self._mask: int | None = None
        if closed:
            half = [spec.finger_length_m / 2, spec.finger_width_m + 0.0005, _FINGER_HEIGHT_M / 2]
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, collisionFramePosition=[0, 0, 0.015],
                                           physicsClientId=cid)
            self.bodies = (p.createMultiBody(0, shape, basePosition=[0, 0, 0.1], physicsClientId=cid),)
        else:
            half = [spec.finger_length_m / 2, spec.finger_width_m / 2, _FINGER_HEIGHT_M / 2]
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half,
                                           collisionFramePosition=[0, 0, _FINGER_HEIGHT_M / 2], physicsClientId=cid)
            self.bodies = tuple(p.createMultiBody(0, shape, basePosition=[0, 0, 0.1], physicsClientId=cid)
                                for _ in range(2))

    @property
    def body(self) -> int:
        """The first finger's body (the only one when ``closed``)."""
        return self.bodies[0]

    def place(self, x: float, y: float, z: float, theta: float, opening: float = 0.0, *, collide: bool) -> tuple:
        """Put the gripper at a pose; ``collide`` turns its contact with the task's objects on or off.

        Returns the orientation quaternion (x, y, z, w) of the turn ``theta`` about z.
        """
        quat = (0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2))
        if self.closed:
            p.resetBasePositionAndOrientation(self.bodies[0], [x, y, z], quat, physicsClientId=self.cid)
        else:
            for body, (fx, fy) in zip(self.bodies, finger_centres_m(self.spec, x, y, theta, opening)):
                p.resetBasePositionAndOrientation(body, [float(fx), float(fy), z], quat, physicsClientId=self.cid)
        mask = OBJECT if collide else 0
        if mask != self._mask:
            for body in self.bodies:
                p.setCollisionFilterGroupMask(body, -1, SOLID, mask, physicsClientId=self.cid)
            self._mask = mask
        return quat
