"""The pushed object's physics: a quasi-static planar solver over the card's pressure distribution.

The object lies on the plate and moves only where the closed fingers (one block) or a wall
press on it: pushes are slow (10-50 mm/s) and the object light, so its inertia is left out and
every step solves the quasi-static balance of
:mod:`~gripflow.datasets.push.quasistatic_kernel`. The plate's friction is that of
``support_points`` points spread over the footprint (uniform pressure) or along its outline
(rim), each carrying the share of the weight a pressure linear in position gives when it
balances the centre of mass: the limit surface of that pressure distribution, in the object's
own frame, so a push is the same push whatever the object's turn in the world. The contacts
are Coulomb contacts with the episode's μ between pusher and object, and ``MU_WALL`` against
the walls.

The contact geometry is exact in the plane: the block's corners against the object's outline
and the object's corners against the block (a line contact is its two ends), or the disc's
nearest point. PyBullet's rigid-body step is not used here: with its contact friction the
support would be the three or four corners two boxes touch at, and with the plate's friction as
bounds on joint motors (the earlier model) the bounds form a box in wrench space aligned with
the world, so the object turned almost freely whenever it translated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripflow.datasets.push.quasistatic_kernel import quasi_static_step
from gripflow.datasets.card_specs import Card
from gripflow.datasets.push.card import footprint_m
from gripflow.datasets.push.contact import block_half_m
from gripflow.datasets.push.mechanics import support_points, support_weights

__all__ = ["MU_WALL", "ObjectContact", "PushSim", "block_m", "plate_wrench", "support_points_m",
           "support_weights"]

MU_WALL = 0.5  # PLA against the enclosure's walls


def block_m(gripper, x: float, y: float, theta: float) -> np.ndarray:
    """(4, 2) the closed fingers' block on the plate, counter-clockwise, m."""
    a, b = block_half_m(gripper)
    c, s = math.cos(theta), math.sin(theta)
    local = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    return local @ np.array([[c, s], [-s, c]]) + [x, y]


def plate_wrench(support_m: np.ndarray, limits_n: np.ndarray, theta: float, twist: np.ndarray) -> np.ndarray:
    """(3,) the plate's friction on an object moving with ``twist``: (Fx, Fy) in N and the torque about its
    frame's origin in N m, each support point's Coulomb friction against its own velocity.

    Parameters
    ----------
    support_m : (n, 2) array
        Support points in the object's frame, m.
    limits_n : (n,) array
        Their friction limits (μ times the weight each carries), N.
    theta : float
        The object's turn in the world, rad.
    twist : (3,) array
        (vx, vy) of the frame's origin in m/s and ω in rad/s, in the world.
    """
    c, s = math.cos(theta), math.sin(theta)
    rx = c * support_m[:, 0] - s * support_m[:, 1]
    ry = s * support_m[:, 0] + c * support_m[:, 1]
    v = np.stack([twist[0] - twist[2] * ry, twist[1] + twist[2] * rx], axis=1)
    speed = np.linalg.norm(v, axis=1)
    k = np.where(speed > 0, limits_n / np.where(speed > 0, speed, 1.0), 0.0)
    fx, fy = -k * v[:, 0], -k * v[:, 1]
    return np.array([fx.sum(), fy.sum(), float((rx * fy - ry * fx).sum())])


def support_points_m(card: Card) -> np.ndarray:
    """(n, 2) the card's support points in the object's frame: :func:`~gripflow.datasets.push.mechanics.support_points`
    of its footprint, pressure and ``support_points``."""
    obj = card.push_object
    return support_points(footprint_m(obj), obj.pressure, obj.support_points)


@dataclass(frozen=True)
class ObjectContact:
    """The fingers' contact with the object this step.

    Attributes
    ----------
    point_m : (2,) ndarray
        Where on the plate (the force-weighted mean of the contact points).
    normal : (2,) ndarray
        Unit normal, from the fingers towards the object.
    force_n : float
        Total normal force, N.
    sticking : int
        1 when the fingers stick to the object, 0 when they slide along it.
    """

    point_m: np.ndarray
    normal: np.ndarray
    force_n: float
    sticking: int


class PushSim:
    """Physics of one push episode.

    Parameters
    ----------
    card : Card
        A push card.
    pose0 : (3,) array
        The object's starting pose (x, y, θ) on the plate: its frame's origin and turn.
    com_m : (2,) array
        This episode's centre of mass in the object's frame.
    mu_ground, mu_pusher : float
        This episode's friction between object and plate, and fingers and object.
    """

    def __init__(self, card: Card, pose0: np.ndarray, com_m: np.ndarray, mu_ground: float, mu_pusher: float):
        self.card = card
        obj = card.push_object
        self.com_local = np.array([com_m[0], com_m[1]], np.float64)
        self.mu_ground, self.mu_pusher = float(mu_ground), float(mu_pusher)
        self.support = support_points_m(card)
        self.weights = support_weights(self.support, self.com_local)
        self.normal_n = obj.mass_kg * 9.81 * self.weights  # each support point's share of the weight
        self.limits_n = self.mu_ground * self.normal_n
        self._disc_r = float(obj.radius_m) if obj.shape == "disc" else 0.0
        self._foot = np.ascontiguousarray(footprint_m(obj), np.float64) if not self._disc_r else np.zeros((0, 2))
        self._height_m = float(obj.height_m)
        ws = card.workspace
        self._walls = np.array([*ws.enclosure_x_m, *ws.enclosure_y_m], np.float64)
        self._half = block_half_m(card.gripper)
        self._pose = np.asarray(pose0, np.float64).copy()
        self._block = np.zeros(3)  # where the block was at the last step (or placement)
        self._target = np.zeros(3)  # where it is now
        self._pushing = False
        self._guess = np.zeros(3)
        self._out = np.zeros(11)
        self._deepest_m = 0.0  # the deepest contact penetration since take_deepest_m
        self._contact: ObjectContact | None = None
        self.set_gripper(float(pose0[0]), float(pose0[1]), card.gripper.lift_m + 0.05, 0.0, collide=False)

    # -- state -------------------------------------------------------------------------------
    def set_pose(self, pose: np.ndarray) -> None:
        """Put the object's frame at (x, y, θ) on the plate."""
        self._pose = np.asarray(pose, np.float64).copy()
        self._contact = None

    def pose(self) -> np.ndarray:
        """The object's (x, y, θ) on the plate: its frame's origin (m) and turn (rad)."""
        return self._pose.copy()

    def friction_wrench(self, twist: np.ndarray) -> np.ndarray:
        """(3,) the plate's friction on the object if it moved with ``twist`` (vx, vy in m/s, ω in rad/s, in
        the world, about its frame's origin): :func:`plate_wrench` of its support."""
        return plate_wrench(self.support, self.limits_n, float(self._pose[2]), np.asarray(twist, np.float64))

    def contact(self) -> ObjectContact | None:
        """The fingers' contact with the object at the last step, or None."""
        return self._contact

    def set_gripper(self, x: float, y: float, z: float, theta: float, *, collide: bool) -> None:
        """Place the closed fingers' block. With ``collide`` and below the object's top it pushes at the next
        step, moving from where it was then; otherwise it goes there through the object."""
        self._target = np.array([x, y, theta], np.float64)
        self._pushing = bool(collide) and z < self._height_m
        if not self._pushing:
            self._block = self._target.copy()
            self._contact = None

    def step(self, n: int) -> None:
        """``n`` quasi-static steps: the first moves the block from where it was to where it is now."""
        for _ in range(n):
            out = self._out
            quasi_static_step(self._pose, self._foot, self._disc_r, self.support, self.limits_n, self._block,
                              self._target, self._half, self._pushing, self._walls, self.mu_pusher, MU_WALL,
                              self._guess, out)
            self._block = self._target.copy()
            self._deepest_m = max(self._deepest_m, float(out[10]))
            moved = out[0] != 0.0 or out[1] != 0.0 or out[2] != 0.0
            if moved:
                self._pose = self._pose + out[:3]
            self._guess = np.array([out[0] * 1e3, out[1] * 1e3, out[2]]) if moved else np.zeros(3)
            self._contact = (ObjectContact(out[4:6].copy(), out[6:8].copy(), float(out[3]), int(out[8]))
                             if out[3] > 0 else None)

    def take_deepest_m(self) -> float:
        """The deepest any contact was pressed in (m) since the last call, which starts the count again: a hair
        (the solver's penalty) for a push, more where the object is squeezed, e.g. against a wall."""
        out, self._deepest_m = self._deepest_m, 0.0
        return out
