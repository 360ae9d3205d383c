"""The paths a moving object follows on the plate: pure functions of the path's parameters and time.

A path gives the object's planar pose at time t (s): its base's x, y (m) and its turn dψ (rad)
from the pose it rested in at t = 0. Four kinds, as the dynamic-grasping benchmark drives objects:

==============  ===========================================================================
``linear``      a straight line at constant speed; the object keeps its orientation
``obstacles``   the same line with obstacles standing beside it (:func:`obstacle_boxes`)
``circular``    an arc of a circle at constant speed; the object turns with it, as on a turntable
``sinusoidal``  forward at constant speed along a line, swaying across it as a sine of the distance
==============  ===========================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["KINDS", "MovingPath", "draw_path", "fits", "obstacle_boxes", "path_bounds", "path_pose", "region_m"]

KINDS = ("linear", "obstacles", "circular", "sinusoidal")


@dataclass(frozen=True)
class MovingPath:
    """One drawn path.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    start_m : (2,) tuple
        Where the object's base is at t = 0 (m).
    heading_rad : float
        The line's direction (linear, obstacles, sinusoidal), or the start's angle about the circle's centre.
    speed_m_s : float
        Along the line (sinusoidal: of the forward motion) or the arc.
    duration_s : float
    radius_m : float
        Circular: the circle's radius (0 otherwise).
    turn : int
        Circular: +1 counter-clockwise, -1 clockwise.
    amplitude_m, wavelength_m : float
        Sinusoidal: the sway's amplitude and its wavelength along the line (0 otherwise).
    """

    kind: str
    start_m: tuple[float, float]
    heading_rad: float
    speed_m_s: float
    duration_s: float
    radius_m: float = 0.0
    turn: int = 1
    amplitude_m: float = 0.0
    wavelength_m: float = 0.0

    def to_array(self) -> np.ndarray:
        """(10,) the path as numbers (an episode's record): kind index, then every field in order."""
        return np.array([KINDS.index(self.kind), *self.start_m, self.heading_rad, self.speed_m_s, self.duration_s,
                         self.radius_m, self.turn, self.amplitude_m, self.wavelength_m], np.float64)

    @classmethod
    def from_array(cls, a) -> "MovingPath":
        a = [float(v) for v in np.asarray(a, np.float64).reshape(-1)]
        return cls(KINDS[int(round(a[0]))], (a[1], a[2]), a[3], a[4], a[5], a[6], int(round(a[7])), a[8], a[9])


def path_pose(path: MovingPath, t_s) -> np.ndarray:
    """(N, 3) the object's x, y (m) and turn dψ (rad) at times ``t_s`` (N,) s (clamped to the path's duration).

    Examples
    --------
    >>> line = MovingPath("linear", (0.05, 0.08), 0.0, 0.02, 5.0)
    >>> path_pose(line, [0.0, 1.0]).round(3).tolist()
    [[0.05, 0.08, 0.0], [0.07, 0.08, 0.0]]
    """
    t = np.clip(np.atleast_1d(np.asarray(t_s, np.float64)), 0.0, path.duration_s)
    x0, y0 = path.start_m
    if path.kind == "circular":
        cx = x0 - path.radius_m * math.cos(path.heading_rad)
        cy = y0 - path.radius_m * math.sin(path.heading_rad)
        turned = path.turn * path.speed_m_s * t / path.radius_m
        a = path.heading_rad + turned
        return np.stack([cx + path.radius_m * np.cos(a), cy + path.radius_m * np.sin(a), turned], axis=1)
    u = np.array([math.cos(path.heading_rad), math.sin(path.heading_rad)])
    s = path.speed_m_s * t
    lateral = np.zeros_like(s)
    if path.kind == "sinusoidal":
        lateral = path.amplitude_m * np.sin(2 * math.pi * s / path.wavelength_m)
    xy = np.array([x0, y0]) + s[:, None] * u + lateral[:, None] * np.array([-u[1], u[0]])
    return np.concatenate([xy, np.zeros((len(t), 1))], axis=1)


def path_bounds(path: MovingPath, samples: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """The (2,) low and high corners (m) of what the object's base sweeps over the whole path."""
    xy = path_pose(path, np.linspace(0.0, path.duration_s, samples))[:, :2]
    return xy.min(axis=0), xy.max(axis=0)


def region_m(workspace, clearance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The (2,) corners of where an object's base may go: the enclosure less ``clearance_m`` each side."""
    lo = np.array([workspace.enclosure_x_m[0], workspace.enclosure_y_m[0]]) + clearance_m
    hi = np.array([workspace.enclosure_x_m[1], workspace.enclosure_y_m[1]]) - clearance_m
    return lo, hi


def fits(path: MovingPath, region) -> bool:
    """Whether the whole path stays inside ``region`` ((2,) low, (2,) high corners)."""
    lo, hi = path_bounds(path)
    return bool(np.all(lo >= region[0] - 1e-9) and np.all(hi <= region[1] + 1e-9))


def obstacle_boxes(path: MovingPath, n: int, offset_m: float, size_m: float, region) -> np.ndarray:
    """(n, 2) the centres (m) of ``n`` square obstacles of side ``size_m`` standing beside the line ``offset_m`` from
    it, spread along the path (at 1/(n+1), 2/(n+1), ... of it), alternating sides where both fit in ``region``."""
    u = np.array([math.cos(path.heading_rad), math.sin(path.heading_rad)])
    normal = np.array([-u[1], u[0]])
    length = path.speed_m_s * path.duration_s
    out = []
    lo, hi = np.asarray(region[0]), np.asarray(region[1])
    for k in range(n):
        base = np.asarray(path.start_m) + u * length * (k + 1) / (n + 1)
        sides = (1, -1) if k % 2 == 0 else (-1, 1)
        for side in sides:
            c = base + side * offset_m * normal
            if np.all(c - size_m / 2 >= lo) and np.all(c + size_m / 2 <= hi):
                out.append(c)
                break
        else:
            out.append(base + sides[0] * offset_m * normal)  # the caller checks the result against its walls
    return np.asarray(out, np.float64).reshape(n, 2)


def draw_path(kind: str, motion, region, rng: np.random.Generator, *, tries: int = 500) -> MovingPath:
    """A path of ``kind`` with the card's ``[motion]`` ranges, placed so that it stays inside ``region``.

    Its speed, radius, amplitude and wavelength are drawn in the card's ranges, its heading
    uniformly; the start is drawn where the whole path fits. Raises ``ValueError`` after ``tries``
    draws none of which fit (the card's check refuses such cards before this).
    """
    lo, hi = np.asarray(region[0], np.float64), np.asarray(region[1], np.float64)
    for _ in range(tries):
        speed = float(rng.uniform(*motion.speed_m_s))
        heading = float(rng.uniform(-math.pi, math.pi))
        extra = {}
        if kind == "circular":
            extra = {"radius_m": float(rng.uniform(*motion.radius_m)), "turn": int(rng.choice([-1, 1]))}
        elif kind == "sinusoidal":
            extra = {"amplitude_m": float(rng.uniform(*motion.amplitude_m)),
                     "wavelength_m": float(rng.uniform(*motion.wavelength_m))}
        probe = MovingPath(kind, (0.0, 0.0), heading, speed, motion.duration_s, **extra)
        plo, phi = path_bounds(probe)
        room_lo, room_hi = lo - plo, hi - phi  # where the start may go
        if np.any(room_hi < room_lo):
            continue
        start = rng.uniform(room_lo, room_hi)
        path = MovingPath(kind, (float(start[0]), float(start[1])), heading, speed, motion.duration_s, **extra)
        if kind == "obstacles":
            boxes = obstacle_boxes(path, motion.obstacles, motion.obstacle_offset_m, motion.obstacle_size_m,
                                   _walls(motion, region))
            walls = _walls(motion, region)
            if not (np.all(boxes - motion.obstacle_size_m / 2 >= walls[0]) and
                    np.all(boxes + motion.obstacle_size_m / 2 <= walls[1])):
                continue
        return path
    raise ValueError(f"no {kind} path with these ranges fits the {hi[0] - lo[0]:.3f} x {hi[1] - lo[1]:.3f} m "
                     f"region in {tries} draws")


def _walls(motion, region):
    """The enclosure itself (the region grown back by the clearance): where an obstacle may stand."""
    return (np.asarray(region[0]) - motion.clearance_m, np.asarray(region[1]) + motion.clearance_m)
