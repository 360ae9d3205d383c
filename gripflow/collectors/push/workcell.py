"""The push workcell: pushes drawn like the MIT push grid, the object's truth on ``/sim/object``."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from gripflow.collectors import motion
from gripflow.collectors.gripper import draw_fingers_px, finger_polygons_m
from gripflow.collectors.imaging import Renderer, densify, sample_appearance
from gripflow.collectors.push.sim import PushSim, block_m
from gripflow.collectors.workcell import SimFrame, Workcell, episode_rng
from gripflow.datasets.frames import GripperCommand, GripperState
from gripflow.datasets.geometry import inside_polygon
from gripflow.datasets.push.card import footprint_m

__all__ = ["PushPlan", "PushWorkcell", "check_object", "object_polygon_m", "object_truth"]

_TRIES = 200
_SHORT_APPROACH_M = 0.005  # where the full approach does not fit, pushes start this close


def object_polygon_m(footprint: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(K, 2) the footprint (in the object's frame) at pose (x, y, θ) on the plate."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return footprint @ np.array([[c, s], [-s, c]]) + pose[:2]


def check_object(polygon_m: np.ndarray, prev_pose, pose: np.ndarray, card, frame_sim_s: float,
                 squeeze_m: float = 0.0) -> str:
    """Why the object's state is unphysical, or ``""``: finite, inside the enclosure's walls (within
    ``sim.penetration_tolerance_m``), not squeezed (no contact pressed deeper than that tolerance this
    frame, ``squeeze_m``: the fingers driving it into a wall), no faster than ``sim.max_speed_m_s``."""
    if not np.isfinite(pose).all():
        return "non-finite object pose"
    ws, tol = card.workspace, card.sim.penetration_tolerance_m
    if squeeze_m > tol:
        return (f"the fingers pressed {squeeze_m * 1e3:.1f} mm into the object: it is jammed (against a wall), "
                "which no push should do")
    for axis, (lo, hi) in enumerate((ws.enclosure_x_m, ws.enclosure_y_m)):
        depth = float(max(lo - polygon_m[:, axis].min(), polygon_m[:, axis].max() - hi))
        if depth > tol:
            return f"object passed {depth * 1e3:.1f} mm into the enclosure wall ({'xy'[axis]} axis)"
    if prev_pose is not None:
        speed = float(np.linalg.norm(pose[:2] - prev_pose[:2]) / frame_sim_s)
        if speed > card.sim.max_speed_m_s:
            return f"object moving at {speed:.2f} m/s (explosion)"
    return ""


def _polygon_gap(a: np.ndarray, b: np.ndarray) -> float:
    """The least distance between two polygons' outlines (0 when a corner of one is inside the other)."""
    if inside_polygon(a, b).any() or inside_polygon(b, a).any():
        return 0.0
    best = math.inf
    for p, q in ((a, b), (b, a)):
        start, d = q, np.roll(q, -1, axis=0) - q
        rel = p[:, None, :] - start[None]
        t = np.clip((rel * d[None]).sum(axis=2) / (d * d).sum(axis=1)[None], 0.0, 1.0)
        best = min(best, float(np.sqrt(((rel - t[..., None] * d[None]) ** 2).sum(axis=2)).min()))
    return best


@dataclass(frozen=True)
class PushPlan:
    """One push: the pusher's start and end (2,) on the plate (m), its heading (rad), its speed (m/s), the
    frames it is recorded in (one per ``1 / fps`` s), and ``params`` (5,): face, place along it (0-1), angle to
    its normal (rad), speed (m/s), length (m)."""

    start: np.ndarray
    end: np.ndarray
    theta: float
    speed_m_s: float
    frames: int
    params: np.ndarray


def object_truth(pose: np.ndarray, footprint_px: np.ndarray, contact, mu_ground: float, mu_pusher: float,
                 com_m: np.ndarray) -> dict:
    """The object's ``/sim/`` truth: pose, footprint in the image, the fingers' contact (NaN and -1 for none),
    this episode's friction and centre of mass."""
    nan2 = np.full(2, np.nan)
    return {"object/pose_m": pose, "object/footprint_px": footprint_px,
            "object/contact_m": contact.point_m if contact else nan2,
            "object/contact_normal": contact.normal if contact else nan2,
            "object/contact_force_n": np.float64(contact.force_n if contact else 0.0),
            "object/sticking": np.int64(contact.sticking if contact else -1),
            "object/mu_ground": np.float64(mu_ground), "object/mu_pusher": np.float64(mu_pusher),
            "object/com_m": com_m}


class PushWorkcell(Workcell):
    """Simulates one episode of pushes of the card's object and renders the base camera.

    Per episode it draws the object's start pose, μ between object and plate and between pusher
    and object (each nominal × (1 ± jitter)) and the centre of mass (nominal + a shift in a disc).
    Truth written per frame (``/sim/...``): ``object/pose_m`` (x, y, θ), ``object/footprint_px``
    (K, 2), ``object/contact_m`` and ``object/contact_normal`` (NaN without contact),
    ``object/contact_force_n``, ``object/sticking`` (1 sticking, 0 sliding, -1 no contact),
    ``object/mu_ground``, ``object/mu_pusher``, ``object/com_m`` (in the object's frame), and
    ``push/params``: face, place along it (0-1), angle to its normal (rad), speed (m/s), length (m)
    of the push under way (NaN between pushes).
    """

    name = "push"

    def __init__(self, card, seed: int, episode_index: int):
        super().__init__(card, seed, episode_index)
        obj = card.push_object
        self.rng = episode_rng(seed, episode_index, 0)
        look_rng = episode_rng(seed, episode_index, 1)
        self.footprint = footprint_m(obj)
        self.mu_ground = obj.mu_ground * (1 + self.rng.uniform(-obj.mu_ground_jitter, obj.mu_ground_jitter))
        self.mu_pusher = obj.mu_pusher * (1 + self.rng.uniform(-obj.mu_pusher_jitter, obj.mu_pusher_jitter))
        self.com = self._sample_com()
        self.reach_m = float(np.linalg.norm(self.footprint, axis=1).max())
        pose0 = self._sample_pose()
        self.sim = PushSim(card, pose0, self.com, self.mu_ground, self.mu_pusher)
        look = sample_appearance(card, look_rng, {"object": obj.color_rgb})
        self.renderer = Renderer(self.camera, card, look, look_rng)
        b = motion.workspace_bounds(card)
        #: free moves pass above the object's top: the fingers never go through it
        self.clear_m = max(card.gripper.lift_m, obj.height_m + 0.01)
        self.pose = GripperState(float(b[0].mean()), float(b[1].mean()), self.clear_m, 0.0, 0.0)
        self.n_pushes = int(self.rng.integers(card.pushes.pushes_min, card.pushes.pushes_max + 1))
        self.params = np.full(5, np.nan)
        self._index = 0
        self._prev = None
        self._violation = ""

    # -- the episode's draws -------------------------------------------------------------------
    def _sample_com(self) -> np.ndarray:
        obj = self.card.push_object
        for _ in range(_TRIES):
            r, a = obj.com_jitter_m * math.sqrt(self.rng.random()), self.rng.uniform(0, 2 * math.pi)
            com = np.asarray(obj.com_m) + r * np.array([math.cos(a), math.sin(a)])
            if inside_polygon(self.footprint, [com])[0]:
                return com
        return np.asarray(obj.com_m, np.float64)

    def _keep_region(self) -> np.ndarray:
        """(2, 2) where the object's origin may be left: the pusher can still get behind it from every side."""
        reach = self.reach_m + self.card.gripper.finger_length_m / 2 + _SHORT_APPROACH_M + 0.002
        b = motion.workspace_bounds(self.card)
        return np.column_stack([b[:, 0] + reach, b[:, 1] - reach])

    def _sample_pose(self) -> np.ndarray:
        keep = self._keep_region()
        return np.array([*self.rng.uniform(keep[:, 0], keep[:, 1]), self.rng.uniform(0, 2 * math.pi)])

    def _plan(self) -> PushPlan | None:
        """A push on the MIT grid that keeps the object clear of the walls and the pusher in the workspace."""
        card, pushes, g = self.card, self.card.pushes, self.card.gripper
        pose = self.sim.pose()
        poly = object_polygon_m(self.footprint, pose)
        ws = card.workspace
        lo = np.array([ws.enclosure_x_m[0], ws.enclosure_y_m[0]]) + pushes.wall_clearance_m
        hi = np.array([ws.enclosure_x_m[1], ws.enclosure_y_m[1]]) - pushes.wall_clearance_m
        bounds = motion.workspace_bounds(card)
        half = g.finger_length_m / 2
        angles = np.linspace(-pushes.angle_max_rad, pushes.angle_max_rad, pushes.angles) if pushes.angles > 1 \
            else np.zeros(1)
        k = len(poly)
        keep = self._keep_region()
        for attempt in range(_TRIES):
            approach = pushes.approach_m if attempt < _TRIES // 2 else min(pushes.approach_m, _SHORT_APPROACH_M)
            face = int(self.rng.integers(0, k))
            frac = (int(self.rng.integers(0, pushes.contact_points)) + 1) / (pushes.contact_points + 1)
            a, b = poly[face], poly[(face + 1) % k]
            edge = b - a
            inward = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)  # counter-clockwise: left is inside
            angle = float(angles[int(self.rng.integers(0, len(angles)))])
            c, s = math.cos(angle), math.sin(angle)
            d = np.array([c * inward[0] - s * inward[1], s * inward[0] + c * inward[1]])
            contact = a + frac * edge
            length = float(self.rng.uniform(*pushes.push_length_m))
            speed = float(self.rng.uniform(*pushes.speed_m_s))
            start = contact - d * (half + approach)
            end = start + d * (approach + length)
            moved = poly + d * length
            centre = pose[:2] + d * length
            if (centre < keep[:, 0]).any() or (centre > keep[:, 1]).any():
                continue  # it would leave the object where no push can reach it
            corners = np.array([start, end])
            if (moved.min(axis=0) < lo).any() or (moved.max(axis=0) > hi).any():
                continue  # it would jam the object against a wall
            if (corners < bounds[:, 0]).any() or (corners > bounds[:, 1]).any():
                continue
            if inside_polygon(poly, [start])[0] or np.linalg.norm(poly - start, axis=1).min() < half:
                continue  # the pusher would land on the object
            theta = math.atan2(d[1], d[0]) % math.pi
            # one frame per 1/fps of the push: the speed is what the frames' timestamps show
            frames = max(1, round((approach + length) * card.fps / speed))
            speed = (approach + length) * card.fps / frames
            return PushPlan(start, end, theta, speed, frames, np.array([face, frac, angle, speed, length]))
        return None

    # -- the episode ---------------------------------------------------------------------------
    def frames(self) -> Iterator[SimFrame]:
        wp = 0
        yield from self._transition(self.pose, GripperCommand(self.pose.x_m, self.pose.y_m, self.pose.z_m,
                                                               self.pose.theta_rad, 0.0, wp, "approach"), 1)
        for _ in range(self.n_pushes):
            if self._violation:
                return
            plan = self._plan()
            if plan is None:
                return  # nowhere left to push from: the episode ends here
            above = replace(self.pose, x_m=float(plan.start[0]), y_m=float(plan.start[1]), z_m=self.clear_m,
                            theta_rad=plan.theta, opening=0.0)
            down = replace(above, z_m=0.001)
            end = replace(down, x_m=float(plan.end[0]), y_m=float(plan.end[1]))
            steps = [(above, "approach", False, 3, None), (down, "lower", False, 2, None),
                     (end, "push", True, plan.frames, plan), (replace(end, z_m=self.clear_m), "lift", False, 2,
                                                                        None)]
            for target, mode, collide, n, push in steps:
                if self._violation:
                    return
                self.params = push.params if push is not None else np.full(5, np.nan)
                command = GripperCommand(target.x_m, target.y_m, target.z_m, target.theta_rad, 0.0, wp, mode)
                yield from self._transition(target, command, n, collide=collide,
                                            speed_m_s=push.speed_m_s if push is not None else None)
                wp += 1

    def _transition(self, target: GripperState, command: GripperCommand, n: int, *, collide: bool = False,
                    speed_m_s: float | None = None) -> Iterator[SimFrame]:
        sim_card = self.card.sim
        for pose in motion.interpolate(self.pose, target, n):
            t0 = time.perf_counter()
            prev = self.pose
            # a push's frames are 1 / fps of simulated time each (its timestamps are true); free moves, the
            # object at rest, a fixed number of steps
            steps = max(1, round(1.0 / (self.card.fps * sim_card.dt_s))) if speed_m_s else sim_card.steps_per_pose
            if self._idle(prev, pose, collide):  # nothing can move the object: the gripper just goes there
                self.sim.set_gripper(*motion.between(prev, pose, 1.0), collide=False)
            else:
                for s in range(1, steps + 1):
                    self.sim.set_gripper(*motion.between(prev, pose, s / steps), collide=collide)
                    self.sim.step(1)
            self.pose = pose
            obj_pose = self.sim.pose()
            poly = object_polygon_m(self.footprint, obj_pose)
            self._violation = check_object(poly, self._prev, obj_pose, self.card, steps * sim_card.dt_s,
                                           self.sim.take_deepest_m())
            self._prev = obj_pose
            t1 = self._clock("physics", t0)
            frame = self._render(obj_pose, poly, command)
            self._clock("render", t1)
            yield frame
            self._index += 1
            if self._violation:
                return

    def _idle(self, prev: GripperState, pose: GripperState, collide: bool) -> bool:
        """Whether this frame's physics can be skipped: the fingers cannot reach the object (they do not collide,
        or stay farther from it than the frame's travel). Stepping would leave it exactly where it is: a
        quasi-static object keeps no speed of its own."""
        if not collide:
            return True
        g = self.card.gripper
        poly = object_polygon_m(self.footprint, self.sim.pose())
        travel = math.hypot(pose.x_m - prev.x_m, pose.y_m - prev.y_m)
        gap = min(_polygon_gap(poly, block_m(g, at.x_m, at.y_m, at.theta_rad)) for at in (prev, pose))
        return gap > travel + 0.002

    def _render(self, obj_pose: np.ndarray, poly_m: np.ndarray, command: GripperCommand) -> SimFrame:
        cam, pose, r = self.camera, self.pose, self.renderer
        fingers_m = finger_polygons_m(self.card.gripper, pose.x_m, pose.y_m, pose.z_m, pose.theta_rad,
                                      pose.opening).reshape(8, 3)
        outline = densify(np.column_stack([poly_m, np.zeros(len(poly_m))]), 8, closed=True)
        px = cam.project(np.concatenate([fingers_m, outline]))
        fingers_px, outline_px = px[:8], px[8:]
        footprint_px = cam.project(poly_m)
        canvas = r.canvas()
        draw_fingers_px(r, canvas, fingers_px.reshape(2, 4, 2), pose.z_m)
        r.fill_polygons_px(canvas, [outline_px], r.look.colours_bgr["object"])
        img = r.finish_canvas(self._index)
        sim = {**object_truth(obj_pose, footprint_px, self.sim.contact(), self.mu_ground, self.mu_pusher, self.com),
               "push/params": self.params}
        return SimFrame(img, pose, command, sim, {"object/footprint_px": footprint_px}, self._violation)
