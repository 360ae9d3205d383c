"""Pushing to a target pose in the simulated cell, scored as the RGMC 2026 cloud track scores a run.

A :class:`TargetCell` holds the object (the card's, with this run's friction and centre
of mass), renders the base camera and keeps the run's clock: the gantry travels between
pushes at :data:`TRAVEL_M_S`, lowers and lifts in :data:`LOWER_S`, and pushes at the
push's speed, one frame per ``1 / fps``. :func:`run_to_target` closes the loop: every
:data:`OBSERVE_S` of the run's time it *detects* the object in the rendered image (the
caller's detector: the labeller's pose fit through a calibration) and scores the
detected footprint's IoU with the target in the undistorted image; between pushes it
asks the caller's *pusher* (a model-predictive one, or the straight-line heuristic) for
the next push. The run's score is the IoU's integral over the first 120 s.

The cell checks the physics as the push workcell does (:func:`~gripflow.collectors.push.workcell.check_object`):
an object driven into a wall, jammed between the fingers and a wall, or flung off is
recorded as the cell's :attr:`TargetCell.violation` (the first reason; the run goes on), and
:class:`TargetRun` carries it, so a score earned through broken physics is not taken for a real one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gripflow.collectors import motion
from gripflow.collectors.gripper import draw_fingers_px, finger_polygons_m
from gripflow.collectors.imaging import Renderer, densify, sample_appearance
from gripflow.collectors.push.sim import PushSim
from gripflow.collectors.push.workcell import check_object, object_polygon_m
from gripflow.collectors.workcell import episode_rng
from gripflow.datasets.camera import CameraModel
from gripflow.datasets.frames import GripperState
from gripflow.datasets.geometry import inside_polygon
from gripflow.datasets.push.card import footprint_m
from gripflow.datasets.push.score import HORIZON_S, footprint_iou, iou_integral, pose_footprint_px

__all__ = ["LOWER_S", "OBSERVE_S", "TRAVEL_M_S", "PushCommand", "TargetCell", "TargetRun", "run_to_target",
           "sample_start_target"]

TRAVEL_M_S = 0.1  # the gantry between pushes
LOWER_S = 0.3  # lowering or lifting the fingers
OBSERVE_S = 0.5  # the detector's period
APPROACH_M = 0.004  # the fingers start this far from the object


@dataclass(frozen=True)
class PushCommand:
    """One push: the fingers from ``start`` to ``end`` (2,) on the plate (m), lowered, at ``speed_m_s``."""

    start: np.ndarray
    end: np.ndarray
    speed_m_s: float = 0.03


def sample_start_target(card, rng: np.random.Generator, *, min_distance_m: float = 0.03,
                        max_distance_m: float = 0.07) -> tuple[np.ndarray, np.ndarray]:
    """A start and a target pose (3,) for the card's object, both well inside the enclosure."""
    ws, poly = card.workspace, footprint_m(card.push_object)
    reach = float(np.linalg.norm(poly, axis=1).max()) + card.gripper.finger_length_m + 0.012
    lo = np.array([ws.enclosure_x_m[0], ws.enclosure_y_m[0]]) + reach
    hi = np.array([ws.enclosure_x_m[1], ws.enclosure_y_m[1]]) - reach
    for _ in range(1000):
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if min_distance_m <= np.linalg.norm(b - a) <= max_distance_m:
            return np.array([*a, rng.uniform(0, 2 * math.pi)]), np.array([*b, rng.uniform(0, 2 * math.pi)])
    raise ValueError("no start and target fit the enclosure")


class TargetCell:
    """The simulated cell for one push-to-target run: the object at ``start``, this run's physics drawn from
    ``(seed, index)`` as an episode's are, the base camera, and the run's clock ``t_s``."""

    def __init__(self, card, seed: int, index: int, start: np.ndarray):
        obj = card.push_object
        self.card = card
        rng = episode_rng(seed, index, 0)
        look_rng = episode_rng(seed, index, 1)
        self.footprint = footprint_m(obj)
        self.mu_ground = obj.mu_ground * (1 + rng.uniform(-obj.mu_ground_jitter, obj.mu_ground_jitter))
        self.mu_pusher = obj.mu_pusher * (1 + rng.uniform(-obj.mu_pusher_jitter, obj.mu_pusher_jitter))
        com = np.asarray(obj.com_m, np.float64)
        for _ in range(100):
            r, a = obj.com_jitter_m * math.sqrt(rng.random()), rng.uniform(0, 2 * math.pi)
            c = com + r * np.array([math.cos(a), math.sin(a)])
            if inside_polygon(self.footprint, [c])[0]:
                com = c
                break
        self.com = com
        self.camera = CameraModel.from_spec(card.camera)
        self.sim = PushSim(card, np.asarray(start, np.float64), com, self.mu_ground, self.mu_pusher)
        self.renderer = Renderer(self.camera, card, sample_appearance(card, look_rng, {"object": obj.color_rgb}),
                                 look_rng)
        self.clear_m = max(card.gripper.lift_m, obj.height_m + 0.01)
        self.gripper = GripperState(float(start[0]), float(start[1]), self.clear_m, 0.0, 0.0)
        self.t_s = 0.0
        self._frame = 0
        self.violation = ""  # why the physics broke a validity check (the first reason), or ""

    def pose(self) -> np.ndarray:
        """The object's true pose (x, y, θ), for checks; a pusher sees only what the detector finds."""
        return self.sim.pose()

    def image(self) -> np.ndarray:
        """(H, W, 3) BGR: the base camera now."""
        g, r = self.gripper, self.renderer
        poly = object_polygon_m(self.footprint, self.sim.pose())
        fingers = finger_polygons_m(self.card.gripper, g.x_m, g.y_m, g.z_m, g.theta_rad, 0.0).reshape(8, 3)
        outline = densify(np.column_stack([poly, np.zeros(len(poly))]), 8, closed=True)
        px = self.camera.project(np.concatenate([fingers, outline]))
        img = r.new_frame()
        draw_fingers_px(r, img, px[:8].reshape(2, 4, 2), g.z_m)
        r.fill_polygons_px(img, [px[8:]], r.look.colours_bgr["object"])
        self._frame += 1
        return r.finish(img, self._frame)

    def _move(self, target: GripperState, duration_s: float, *, collide: bool, on_time) -> None:
        """Move the fingers to ``target`` over ``duration_s``, a frame per ``1 / fps``, stepping the physics where
        they push; ``on_time`` hears the clock after every frame."""
        frames = max(1, math.ceil(duration_s * self.card.fps - 1e-9))
        steps = max(1, round(1.0 / (self.card.fps * self.card.sim.dt_s)))
        start = self.gripper
        for k in range(1, frames + 1):
            before = motion.between(start, target, (k - 1) / frames)
            after = motion.between(start, target, k / frames)
            was = self.sim.pose() if collide else None
            if collide:  # the quasi-static object moves only where the fingers push it
                for s in range(1, steps + 1):
                    self.sim.set_gripper(*motion.between(GripperState(*before, 0.0), GripperState(*after, 0.0),
                                                         s / steps), collide=collide)
                    self.sim.step(1)
            else:
                self.sim.set_gripper(*after, collide=False)
            self.gripper = GripperState(*after, 0.0)
            self.t_s += duration_s / frames
            if was is not None:  # the object's speed over the run's clock, which this frame advanced
                self._check(was, duration_s / frames)
            on_time(self.t_s)

    def _check(self, was: np.ndarray, frame_s: float) -> None:
        """Record the first validity check the object's state breaks (see the module's docstring)."""
        pose = self.sim.pose()
        why = check_object(object_polygon_m(self.footprint, pose), was, pose, self.card, frame_s,
                           self.sim.take_deepest_m())
        if why and not self.violation:
            self.violation = f"{why} at {self.t_s:.1f} s"

    def execute(self, push: PushCommand, on_time=lambda t: None) -> None:
        """Travel above the push's start, lower, push to its end, lift: the clock runs throughout."""
        d = np.asarray(push.end, np.float64) - np.asarray(push.start, np.float64)
        theta = math.atan2(d[1], d[0]) % math.pi
        g = self.gripper
        above = GripperState(float(push.start[0]), float(push.start[1]), self.clear_m, theta, 0.0)
        travel = math.hypot(above.x_m - g.x_m, above.y_m - g.y_m) / TRAVEL_M_S
        self._move(GripperState(g.x_m, g.y_m, self.clear_m, g.theta_rad, 0.0), LOWER_S if g.z_m < self.clear_m
                   else 1e-3, collide=False, on_time=on_time)
        self._move(above, max(travel, 1e-3), collide=False, on_time=on_time)
        down = GripperState(above.x_m, above.y_m, 0.001, theta, 0.0)
        self._move(down, LOWER_S, collide=False, on_time=on_time)
        end = GripperState(float(push.end[0]), float(push.end[1]), 0.001, theta, 0.0)
        self._move(end, float(np.linalg.norm(d)) / push.speed_m_s, collide=True, on_time=on_time)
        self._move(GripperState(end.x_m, end.y_m, self.clear_m, theta, 0.0), LOWER_S, collide=False,
                   on_time=on_time)

    def wait(self, duration_s: float, on_time=lambda t: None) -> None:
        """Let the clock run with the fingers still."""
        self._move(self.gripper, duration_s, collide=False, on_time=on_time)

    def close(self) -> None:
        """Nothing to release: the push physics holds no simulator connection."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass(frozen=True)
class TargetRun:
    """A run: the detector's times (s) and IoUs, its score (∫ IoU over 120 s), the pushes, the end error."""

    t_s: np.ndarray
    iou: np.ndarray
    score: float
    pushes: int
    final_error_mm: float
    observations: list = field(default_factory=list)  # (t_s, detected pose or None)
    violation: str = ""  # the cell's first broken validity check, "" when the physics held

    @property
    def late_iou(self) -> float:
        """Mean IoU over the last half of the run (60-120 s)."""
        late = self.t_s >= HORIZON_S / 2
        return float(self.iou[late].mean()) if late.any() else 0.0


def run_to_target(cell: TargetCell, target: np.ndarray, pusher: Callable, detect: Callable, *,
                  horizon_s: float = HORIZON_S) -> TargetRun:
    """Push the cell's object towards ``target`` for ``horizon_s`` of the run's time.

    ``detect(image_bgr) -> pose or None`` finds the object; ``pusher(pose, target, observations) ->
    PushCommand or None`` plans the next push from the latest detection (None: hold still for one
    detector period). The IoU of the detected footprint with the target's is taken every
    :data:`OBSERVE_S`, and holds until the next.
    """
    footprint = cell.footprint
    target_px = pose_footprint_px(cell.camera, footprint, target)
    times, ious, observations = [], [], []
    state = {"next": 0.0}

    def on_time(t):
        while t + 1e-9 >= state["next"] and state["next"] < horizon_s:
            pose = detect(cell.image())
            observations.append((state["next"], pose))
            times.append(state["next"])
            ious.append(0.0 if pose is None else footprint_iou(pose_footprint_px(cell.camera, footprint, pose),
                                                               target_px))
            state["next"] += OBSERVE_S

    on_time(0.0)
    pushes = 0
    while cell.t_s < horizon_s:
        latest = observations[-1][1] if observations else None
        push = pusher(latest, target, observations) if latest is not None else None
        if push is None:
            cell.wait(OBSERVE_S, on_time)
        else:
            cell.execute(push, on_time)
            pushes += 1
    true = cell.pose()
    t, iou = np.asarray(times), np.asarray(ious)
    return TargetRun(t, iou, iou_integral(t, iou, horizon_s=horizon_s), pushes,
                     float(np.linalg.norm(true[:2] - target[:2]) * 1000.0), observations, cell.violation)
