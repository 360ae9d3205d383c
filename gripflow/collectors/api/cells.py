"""Simulated cells driven one command at a time, as the platform's API drives a real CloudGripper.

A :class:`LiveCell` holds one episode of a card (the same ``(card, seed, index)`` gives the
same cell as ``gripflow collect`` starts from) and answers what a real cell answers: move the
gripper to a pose, open or close the claw, wait, show a camera, report the state. It keeps
the cell's clock :attr:`~LiveCell.t_s` (seconds since the episode began): a move takes the
gantry's time, one frame (``1 / fps``) per pose.

Unlike a real cell it can also tell the truth (:meth:`~LiveCell.truth`): what the
workcell writes to ``/sim/`` for the same state.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import replace

import cv2
import numpy as np

from gripflow.collectors import motion
from gripflow.collectors.calibration.workcell import CalibrationWorkcell, cube_polygon_px, grid_points
from gripflow.collectors.gripper import draw_fingers
from gripflow.collectors.imaging import polygon_centroid
from gripflow.collectors.push.workcell import object_polygon_m, object_truth
from gripflow.collectors.push.target import LOWER_S, TRAVEL_M_S, TargetCell, sample_start_target
from gripflow.collectors.rope.workcell import RopeWorkcell
from gripflow.collectors.workcell import episode_rng
from gripflow.datasets.cloudgripper import lift_m
from gripflow.datasets.frames import GripperCommand, GripperState
from gripflow.datasets.push.score import footprint_iou, pose_footprint_px
from gripflow.errors import CollectError

__all__ = ["LIVE_KINDS", "LiveCell", "LiveCalibration", "LivePush", "LiveRope", "make_live_cell"]

_TURN_PER_POSE_RAD = math.pi / 10
_TRAVEL_STEP_M = 0.03  # the longest pose step of fingers that pass over the rope
_SNAP_M = 0.001
_PUSH_M_S = 0.03  # the gantry's speed while its fingers are lowered into an object's height
_START_STREAM = 7  # the episode_rng stream a push episode's start and target come from


class LiveCell(ABC):
    """One simulated episode, driven command by command.

    Attributes
    ----------
    card : Card
    t_s : float
        The cell's clock, seconds since the episode began.
    gripper : GripperState
        Where the gripper is (its commanded claw included).
    """

    kind = ""

    def __init__(self, card, seed: int, index: int):
        self.card, self.seed, self.index = card, int(seed), int(index)
        self._clock_s = 0.0
        self.frame_s = 1.0 / card.fps
        self.bounds = motion.workspace_bounds(card)
        self.lift_m = lift_m(card)

    @property
    def t_s(self) -> float:
        """The cell's clock, seconds since the episode began."""
        return self._clock_s

    def clamp(self, target: GripperState) -> GripperState:
        """The target inside the commandable workspace, the lift and the claw's range."""
        b = self.bounds
        return GripperState(float(np.clip(target.x_m, *b[0])), float(np.clip(target.y_m, *b[1])),
                            float(np.clip(target.z_m, 0.0, self.lift_m)), float(target.theta_rad) % math.pi,
                            float(np.clip(target.opening, 0.0, 1.0)))

    @abstractmethod
    def move(self, target: GripperState) -> None:
        """Move the gripper to ``target`` (clamped), simulating the way there; the clock runs."""

    def wait(self, duration_s: float) -> None:
        """Let ``duration_s`` pass with the gripper still."""
        self._clock_s += max(0.0, float(duration_s))

    @abstractmethod
    def image(self, camera: str = "base") -> np.ndarray:
        """(H, W, 3) uint8 BGR: the named camera (``"base"`` or ``"top"``) now."""

    def raw_image(self, camera: str = "base"):
        """The frame as :meth:`image`, or as a tiled image the JPEG encoder takes tile by tile."""
        return self.image(camera)

    def cameras(self) -> tuple[str, ...]:
        return ("base",)

    def undistorted_base(self) -> np.ndarray:
        """The base camera's frame with the lens's distortion taken out (its pinhole image)."""
        cam = self.camera
        return cv2.undistort(self.image("base"), cam.K, np.asarray(cam.distortion, np.float64))

    @abstractmethod
    def truth(self) -> dict[str, np.ndarray]:
        """What the workcell would write to ``/sim/`` now."""

    @property
    def violation(self) -> str:
        """Why the simulation broke a validity check, or ``""``."""
        return ""

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class LiveRope(LiveCell):
    """A rope cell: the claw grasps the rope where it closes on it at the plate and lets go where it opens.

    A move is split into poses, each simulated as one of ``gripflow collect``'s poses: at most
    ``episode.step_max_m / poses_per_transition`` apart while the lowered, closed fingers push
    the rope (closed narrower than it, below 1 cm), 3 cm while they pass over it (and a tenth of a half turn, and of the lift). A
    client that sends ``collect``'s poses one by one gets ``collect``'s episode.
    """

    kind = "rope"

    def __init__(self, card, seed: int, index: int):
        super().__init__(card, seed, index)
        self.w = RopeWorkcell(card, seed, index)
        self.camera = self.w.camera
        ep = card.episode
        self.push_step_m = ep.step_max_m / ep.poses_per_transition
        self.command = None
        self.waypoint = 0
        self._frame_cache = None
        self._pending = None  # where the claw closed on the rope; it holds from the next move on (as in collect)

    @property
    def gripper(self) -> GripperState:
        return self.w.pose

    def cameras(self) -> tuple[str, ...]:
        return ("base", "top") if self.w.top is not None else ("base",)

    def _grasping(self) -> bool:
        return self.w.sim.grasp_cid is not None

    def move(self, target: GripperState) -> None:
        target = self.clamp(target)
        w, g = self.w, self.card.gripper
        start = w.pose
        closed = min(1.0, 2 * self.card.rope.radius_m / g.max_opening_m)
        if self._pending is not None:  # the claw closed on the rope at the last move's end: it holds it now
            self._grasp(self._pending)
            self._pending = None
        if self._grasping() and target.opening > closed + 0.1:
            w.sim.release()
            w.grasped_node = -1
        # the lowered fingers push the rope only when closed narrower than it: open ones straddle it
        collide = (not self._grasping() and max(start.opening, target.opening) < closed - 0.01
                   and min(start.z_m, target.z_m) < 0.01)
        step_m = self.push_step_m if collide else _TRAVEL_STEP_M
        n = max(1, math.ceil(math.hypot(target.x_m - start.x_m, target.y_m - start.y_m) / step_m - 1e-9),
                math.ceil(abs(target.theta_rad - start.theta_rad) / _TURN_PER_POSE_RAD - 1e-9),
                math.ceil(abs(target.z_m - start.z_m) / (g.lift_m / 10) - 1e-9))
        self.command = GripperCommand(target.x_m, target.y_m, target.z_m, target.theta_rad, target.opening,
                                      self.waypoint, "api")
        self.waypoint += 1
        for pose in motion.interpolate(start, target, n):
            w._advance(pose, collide)
            self._clock_s += self.frame_s
        self._frame_cache = None
        if not self._grasping() and target.z_m <= 0.001 and target.opening <= closed + 0.05:
            self._pending = target

    def _grasp(self, at: GripperState) -> None:
        """Close on the rope at the centreline point nearest the fingers, if it lies between them."""
        centre = self.w.sim.centreline_m()[:, :2]
        p = np.array([at.x_m, at.y_m])
        a, d = centre[:-1], centre[1:] - centre[:-1]
        seg2 = np.maximum((d * d).sum(axis=1), 1e-18)
        f = np.clip(((p - a) * d).sum(axis=1) / seg2, 0.0, 1.0)
        dist = np.linalg.norm(a + f[:, None] * d - p, axis=1)
        k = int(np.argmin(dist))
        if dist[k] > 0.5 * self.card.gripper.max_opening_m:
            return
        lengths = np.sqrt(seg2)
        arc = float(lengths[:k].sum() + f[k] * lengths[k])
        n, length = self.card.rope.gt_nodes, self.card.rope.length_m
        node = int(round(arc / length * (n - 1)))
        if abs(arc - self.w._arc(node)) < _SNAP_M:  # closing on a node (as collect does) holds it exactly there
            arc = self.w._arc(node)
        self.w.grasped_node = node
        self.w.sim.grasp(arc, (at.x_m, at.y_m), at.theta_rad)

    def _frame(self):
        """The frame of the current state, rendered once (every camera's, with the frame's noise index)."""
        if self._frame_cache is None:
            w = self.w
            centre = w._prev if w._prev is not None else w.sim.centreline_m()
            self._frame_cache = w._render(centre, self.command)
            w._index += 1
        return self._frame_cache

    def raw_image(self, camera: str = "base"):
        frame = self._frame()
        return frame.image if camera == "base" else frame.images[camera]

    def image(self, camera: str = "base") -> np.ndarray:
        img = self.raw_image(camera)
        return img.to_array() if hasattr(img, "to_array") else img

    def truth(self) -> dict[str, np.ndarray]:
        """The frame's ``/sim/`` truth, as the workcell writes it (from the frame :meth:`image` shows)."""
        return dict(self._frame().sim)

    @property
    def violation(self) -> str:
        return self.w._violation

    def close(self) -> None:
        self.w.close()


class LivePush(LiveCell):
    """A push cell: the object starts at a pose drawn from ``(seed, index)``, with a target pose beside it.

    The gantry travels at 0.1 m/s, and at 0.03 m/s while its fingers are lowered below the
    object's top; it lowers and lifts in 0.3 s. The fingers are always closed (a pusher).
    """

    kind = "push"

    def __init__(self, card, seed: int, index: int):
        super().__init__(card, seed, index)
        self.start_pose, self.target_pose = sample_start_target(card, episode_rng(seed, index, _START_STREAM))
        self.cell = TargetCell(card, seed, index, self.start_pose)
        self.camera = self.cell.camera
        self.claw = 0.0
        self.on_time = None  # the evaluation's clock listener

    @property
    def gripper(self) -> GripperState:
        return replace(self.cell.gripper, opening=self.claw)

    def move(self, target: GripperState) -> None:
        target = self.clamp(target)
        c = self.cell
        g, h = c.gripper, self.card.push_object.height_m
        low = max(g.z_m, target.z_m) < h
        speed = _PUSH_M_S if low else TRAVEL_M_S
        duration = max(math.hypot(target.x_m - g.x_m, target.y_m - g.y_m) / speed,
                       abs(target.z_m - g.z_m) / c.clear_m * LOWER_S, abs(target.theta_rad - g.theta_rad) / math.pi,
                       1e-3)
        # as the simulated push-to-target runs: lowering and lifting pass through the object (a real gripper would
        # stop on it), moving across with the fingers below its top pushes it
        across = math.hypot(target.x_m - g.x_m, target.y_m - g.y_m) > 1e-6
        c._move(replace(target, opening=0.0), duration, collide=across and min(g.z_m, target.z_m) < h,
                on_time=self._tick)
        self.claw = target.opening

    @property
    def t_s(self) -> float:
        return self.cell.t_s  # the target cell keeps the clock

    def wait(self, duration_s: float) -> None:
        if duration_s > 0:
            self.cell.wait(duration_s, self._tick)

    def _tick(self, t_s: float) -> None:
        if self.on_time is not None:
            self.on_time(t_s)

    def image(self, camera: str = "base") -> np.ndarray:
        return self.cell.image()

    def iou(self, target: np.ndarray | None = None) -> float:
        """The IoU of the object's true footprint with the target's, in the undistorted base image."""
        t = self.target_pose if target is None else target
        return footprint_iou(pose_footprint_px(self.camera, self.cell.footprint, self.cell.pose()),
                             pose_footprint_px(self.camera, self.cell.footprint, t))

    def truth(self) -> dict[str, np.ndarray]:
        """The push workcell's ``/sim/`` truth (but the per-push parameters), and the episode's target pose."""
        c = self.cell
        pose = c.pose()
        footprint_px = self.camera.project(object_polygon_m(c.footprint, pose))
        return {**object_truth(pose, footprint_px, c.sim.contact(), c.mu_ground, c.mu_pusher, c.com),
                "object/target_m": self.target_pose}

    @property
    def violation(self) -> str:
        return self.cell.violation

    def close(self) -> None:
        self.cell.close()


class LiveCalibration(LiveCell):
    """The calibration cell: the gripper carries the red cube; each move puts it down within the card's
    repeatability noise of the commanded point."""

    kind = "calibration"

    def __init__(self, card, seed: int, index: int):
        super().__init__(card, seed, index)
        self.w = CalibrationWorkcell(card, seed, index)
        self.camera = self.w.camera
        cal = card.calibration
        opening = min(1.0, cal.cube_size_m / card.gripper.max_opening_m)
        xy, _ = grid_points(card)
        self.grid_xy, self.grid_index = xy, grid_points(card)[1]
        self.pose = GripperState(float(xy[0, 0]), float(xy[0, 1]), 0.0, 0.0, opening)
        self.cube_xy = np.array(xy[0], np.float64)
        self._frames = 0

    @property
    def gripper(self) -> GripperState:
        return self.pose

    def clamp(self, target: GripperState) -> GripperState:
        # the cube is put down anywhere on the enclosure floor the grid covers, not only inside the margin
        ws, inset = self.card.workspace, self.card.calibration.cube_size_m / 2 + 0.003
        return GripperState(float(np.clip(target.x_m, ws.enclosure_x_m[0] + inset, ws.enclosure_x_m[1] - inset)),
                            float(np.clip(target.y_m, ws.enclosure_y_m[0] + inset, ws.enclosure_y_m[1] - inset)),
                            float(np.clip(target.z_m, 0.0, self.card.gripper.lift_m)), float(target.theta_rad) % math.pi,
                            float(np.clip(target.opening, 0.0, 1.0)))

    def move(self, target: GripperState) -> None:
        target = self.clamp(target)
        noise = self.card.calibration.position_noise_m
        d = math.hypot(target.x_m - self.pose.x_m, target.y_m - self.pose.y_m)
        self.cube_xy = np.array([target.x_m, target.y_m]) + (self.w.rng.normal(0.0, noise, 2) if noise > 0 else 0.0)
        self.pose = target
        self._clock_s += max(self.frame_s, d / TRAVEL_M_S)

    def image(self, camera: str = "base") -> np.ndarray:
        r, p = self.w.renderer, self.pose
        x, y = float(self.cube_xy[0]), float(self.cube_xy[1])
        img = r.new_frame()
        draw_fingers(r, img, x, y, p.z_m, p.theta_rad, p.opening)
        face = cube_polygon_px(self.camera, x, y, p.theta_rad, self.card.calibration.cube_size_m)
        r.fill_polygons_px(img, [face], r.look.colours_bgr["cube"])
        self._frames += 1
        return r.finish(img, self._frames - 1)

    def truth(self) -> dict[str, np.ndarray]:
        x, y = float(self.cube_xy[0]), float(self.cube_xy[1])
        face = cube_polygon_px(self.camera, x, y, self.pose.theta_rad, self.card.calibration.cube_size_m)
        d = np.linalg.norm(self.grid_xy - [self.pose.x_m, self.pose.y_m], axis=1)
        k = int(np.argmin(d))
        ij = self.grid_index[k] if d[k] < 1e-6 else np.array([-1, -1], np.int64)
        return {"cube/position_m": np.array([x, y, 0.0]), "cube/centroid_px": polygon_centroid(face),
                "calibration/grid_index": ij}


LIVE_KINDS = {"rope": LiveRope, "push": LivePush, "calibration": LiveCalibration}


def make_live_cell(card, seed: int, index: int) -> LiveCell:
    """The live cell of a card's task.

    Raises
    ------
    CollectError
        For a task no live cell drives yet (grasp scenes).
    """
    cls = LIVE_KINDS.get(card.kind)
    if cls is None:
        raise CollectError(f"card {card.name!r} is a {card.kind!r} card; gripflow serve drives "
                           f"{', '.join(sorted(LIVE_KINDS))} cards")
    return cls(card, seed, index)
