"""The rope workcell: a CloudGripper cell grasping and pushing one rope."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np

from gripflow.collectors import motion
from gripflow.collectors.depth import DepthRenderer
from gripflow.collectors.gripper import draw_fingers, draw_fingers_px, finger_polygons_m
from gripflow.collectors.imaging import Renderer, sample_appearance
from gripflow.collectors.rope.draw import ROPE_COLOURS, RopePainter, rope_points_m
from gripflow.collectors.rope.plan import RopePlanner
from gripflow.collectors.rope.shape import START_BEND_RAD, sample_rope_shape
from gripflow.collectors.rope.sim import RopeSim
from gripflow.collectors.workcell import SimFrame, Workcell, episode_rng
from gripflow.datasets.frames import GripperCommand, GripperState
from gripflow.datasets.geometry import resample_polyline

__all__ = ["RopeWorkcell", "check_rope"]

_REST_M = 1e-4  # a rope that moved less than this (0.3 px) in a frame is at rest


def check_rope(centre_m: np.ndarray, prev_m: np.ndarray | None, card, frame_sim_s: float, length_m: float) -> str:
    """Why a rope state is unphysical, or ``""`` when it passes every check.

    Checks: finite values; resting on the plate; the capsules inside the
    enclosure walls (within ``sim.penetration_tolerance_m``); length within
    ``rope.length_tolerance``; no point faster than ``sim.max_speed_m_s`` (an explosion).

    Parameters
    ----------
    centre_m : (links + 1, 3) array
        The rope's joint positions (capsule ends), metres.
    prev_m : (links + 1, 3) array or None
        The previous frame's, for the speed check.
    """
    sim, ws, r = card.sim, card.workspace, card.rope.radius_m
    if not np.isfinite(centre_m).all():
        return "non-finite rope coordinates"
    tol = sim.penetration_tolerance_m
    z_err = float(np.abs(centre_m[:, 2] - r).max())
    if z_err > tol:
        return f"rope left the plate by {z_err * 1e3:.1f} mm"
    xy = centre_m[:, :2]
    seg = xy[1:] - xy[:-1]
    seg_len = np.sqrt((seg * seg).sum(axis=1))
    # the capsules' axis ends, inset by the radius from each joint
    inset = (min(r, 0.5 * length_m / max(len(seg), 1)) / np.maximum(seg_len, 1e-12))[:, None] * seg
    axis_pts = np.concatenate([xy[:-1] + inset, xy[1:] - inset])
    lo_pts, hi_pts = axis_pts.min(axis=0), axis_pts.max(axis=0)
    for axis, (lo, hi) in enumerate((ws.enclosure_x_m, ws.enclosure_y_m)):
        depth = float(max(lo + r - lo_pts[axis], hi_pts[axis] - (hi - r)))
        if depth > tol:
            return f"rope passed {depth * 1e3:.1f} mm into the enclosure wall ({'xy'[axis]} axis)"
    d = centre_m[1:] - centre_m[:-1]
    rel = abs(float(np.sqrt((d * d).sum(axis=1)).sum()) / length_m - 1.0)
    if rel > card.rope.length_tolerance:
        return f"rope length changed by {rel * 100:.2f}%"
    if prev_m is not None:
        step = centre_m - prev_m
        speed = float(np.sqrt((step * step).sum(axis=1).max()) / frame_sim_s)
        if speed > sim.max_speed_m_s:
            return f"rope point moving at {speed:.2f} m/s (explosion)"
    return ""


class RopeWorkcell(Workcell):
    """Simulates one rope episode of grasps and pushes and renders the base camera.

    Truth written per frame (``/sim/...``): ``rope/nodes_m`` (N, 3) and
    ``rope/nodes_px`` (N, 2) ground-truth nodes from the taped tip,
    ``rope/centreline_m`` (links + 1, 3) the simulated chain, ``rope/grasped_node``
    (index or -1), ``gripper/pose_px`` (u, v, image angle).
    """

    name = "rope"

    def __init__(self, card, seed: int, episode_index: int):
        super().__init__(card, seed, episode_index)
        self.rng = episode_rng(seed, episode_index, 0)
        look_rng = episode_rng(seed, episode_index, 1)
        angles, start = sample_rope_shape(card, self.rng, max_bend_rad=START_BEND_RAD)
        self.sim = RopeSim(card, angles, start)
        self.sim.step(card.sim.settle_steps)
        rope = card.rope
        look = sample_appearance(card, look_rng, dict(zip(ROPE_COLOURS, (rope.color_rgb, rope.tape_color_rgb))),
                                 jitter=rope.color_jitter, jittered=("rope",))
        self.renderer = Renderer(self.camera, card, look, look_rng, scale_z_m=rope.radius_m)
        self.painter = RopePainter(self.renderer)
        # the other cameras, each from its own stream: a card without them gives the same episode
        self.top = self.top_painter = self.depth = None
        if "top" in self.cameras:
            self.top = Renderer(self.cameras["top"], card, look, episode_rng(seed, episode_index, 2),
                                scale_z_m=rope.radius_m, jpeg_quality=card.top_camera.jpeg_quality)
            self.top_painter = RopePainter(self.top)
        if "depth" in self.cameras:
            self.depth = DepthRenderer(self.cameras["depth"], episode_rng(seed, episode_index, 3))
        b = motion.workspace_bounds(card)
        self.pose = GripperState(float(b[0].mean()), float(b[1].mean()), card.gripper.lift_m, math.pi / 2, 1.0)
        self.planner = RopePlanner(card, self.rng)
        self.n_waypoints = self.planner.n_waypoints
        self.grasped_node = -1
        self._index = 0
        self._prev = None
        self._moving = True
        self._violation = ""

    # -- the episode ---------------------------------------------------------------------------
    def frames(self) -> Iterator[SimFrame]:
        wp = 0
        while wp < self.n_waypoints and not self._violation:
            plan = self.planner.next_plan(self.pose, self._nodes_m(), self.sim.centreline_m())
            for target, mode, collide, action, node in plan:
                if wp >= self.n_waypoints or self._violation:
                    break
                if action == "release":
                    self.sim.release()
                    self.grasped_node = -1
                elif action == "grasp":
                    self.grasped_node = node
                command = GripperCommand(target.x_m, target.y_m, target.z_m, target.theta_rad, target.opening, wp, mode)
                yield from self._transition(target, command, collide)
                if action == "grasp":
                    self.sim.grasp(self._arc(self.grasped_node), (target.x_m, target.y_m), target.theta_rad)
                wp += 1
        if self.sim.grasp_cid is not None:
            self.sim.release()

    def _nodes_m(self) -> np.ndarray:
        return resample_polyline(self.sim.centreline_m(), self.card.rope.gt_nodes)

    def _arc(self, node: int) -> float:
        return self.card.rope.length_m * node / (self.card.rope.gt_nodes - 1)

    def _transition(self, target: GripperState, command: GripperCommand, collide: bool) -> Iterator[SimFrame]:
        for pose in motion.interpolate(self.pose, target, self.card.episode.poses_per_transition):
            t0 = time.perf_counter()
            centre = self._advance(pose, collide)
            t1 = self._clock("physics", t0)
            frame = self._render(centre, command)
            self._clock("render", t1)
            yield frame
            self._index += 1
            if self._violation:
                return

    def _advance(self, pose: GripperState, collide: bool) -> np.ndarray:
        """Move the gripper to ``pose`` over one pose's physics steps; returns the rope's centreline and sets
        :attr:`_violation` when the rope breaks a validity check."""
        steps, dt = self.card.sim.steps_per_pose, self.card.sim.dt_s
        prev = self.pose
        # A rope at rest that nothing touches stays exactly where it is: skip its physics.
        if collide or self.sim.grasp_cid is not None or self._moving:
            self.sim.relax()
            for s in range(1, steps + 1):
                self.sim.set_gripper(*motion.between(prev, pose, s / steps), collide=collide)
                self.sim.step(1)
            centre = self.sim.centreline_m()
        else:
            self.sim.set_gripper(pose.x_m, pose.y_m, pose.z_m, pose.theta_rad, collide=False)
            centre = self._prev
        self.pose = pose
        self._violation = check_rope(centre, self._prev, self.card, steps * dt, self.card.rope.length_m)
        moved = np.abs(centre - self._prev).max() if self._prev is not None else np.inf
        self._moving = bool(moved > _REST_M)
        self._prev = centre
        return centre

    def _render(self, centre: np.ndarray, command: GripperCommand) -> SimFrame:
        cam, rope, pose, r = self.camera, self.card.rope, self.pose, self.renderer
        rope_m, tape = rope_points_m(centre, rope.tape_length_m)
        fingers_m = finger_polygons_m(self.card.gripper, pose.x_m, pose.y_m, pose.z_m, pose.theta_rad,
                                      pose.opening).reshape(8, 3)
        nodes_m = resample_polyline(centre, self.card.rope.gt_nodes)
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        gripper_m = np.array([[pose.x_m, pose.y_m, 0.0], [pose.x_m + 0.01 * c, pose.y_m + 0.01 * s, 0.0]])
        # one projection for everything drawn or recorded in this frame
        px = cam.project(np.concatenate([rope_m, fingers_m, nodes_m, gripper_m]))
        k = len(rope_m)
        rope_px, fingers_px, nodes_px, g_px = px[:k], px[k:k + 8], px[k + 8:-2], px[-2:]
        width_px = 2.0 * rope.radius_m * r.px_per_m(rope_m[:, :2])
        # noise is added only to the tiles drawn on; the rest comes finished from the renderer's bank
        canvas = r.canvas()
        draw_fingers_px(r, canvas, fingers_px.reshape(2, 4, 2), pose.z_m)
        self.painter.draw_px(canvas, rope_px, width_px, tape)
        img = r.finish_canvas(self._index)
        angle_px = math.atan2(g_px[1, 1] - g_px[0, 1], g_px[1, 0] - g_px[0, 0])
        sim = {"rope/nodes_m": nodes_m, "rope/nodes_px": nodes_px, "rope/centreline_m": centre,
               "rope/grasped_node": np.int64(self.grasped_node if self.sim.grasp_cid is not None else -1),
               "gripper/pose_px": np.array([g_px[0, 0], g_px[0, 1], angle_px])}
        return SimFrame(img, pose, command, sim, {"rope/nodes_px": nodes_px}, self._violation,
                        self._other_images(centre, pose))

    def _other_images(self, centre_m: np.ndarray, pose) -> dict:
        """The top camera's colour frame and the depth camera's, when the card has them."""
        out = {}
        if self.top is not None:
            r = self.top
            canvas = r.canvas()
            rope = self.card.rope
            self.top_painter.draw(canvas, centre_m, rope.radius_m, rope.tape_length_m)  # seen from above,
            draw_fingers(r, canvas, pose.x_m, pose.y_m, pose.z_m, pose.theta_rad, pose.opening)  # fingers over it
            out["top"] = r.finish_canvas(self._index)
        if self.depth is not None:
            d = self.depth
            img = d.new_frame()
            d.draw_capsules_m(centre_m, self.card.rope.radius_m, img)
            fingers = finger_polygons_m(self.card.gripper, pose.x_m, pose.y_m, pose.z_m + 0.03, pose.theta_rad,
                                        pose.opening)
            for face in fingers:
                d.fill_polygon_m(img, face)
            out["depth"] = d.finish(img, self._index)
        return out

    def close(self) -> None:
        self.sim.close()
