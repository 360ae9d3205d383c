"""Policies that drive :class:`~gripflow.envs.grasp.GraspEnv`: random actions, the grasp planner turned into
waypoints, and (in :mod:`gripflow.models.rl`) trained checkpoints.

A policy is called once per episode with :meth:`Policy.reset` (the environment just reset, and its first
observation) and then once per step with :meth:`Policy.act`, which returns the 5 action numbers in
[-1, 1]. Each policy draws its randomness from the generator it is given, so an episode's seed fixes it.

**Scripted** (:class:`ScriptedGrasp`): at the episode's start it plans one grasp on the card's
full-resolution depth camera with the grasp task's depth-image antipodal sampler
(:func:`gripflow.models.grasp.planner.antipodal_candidates`), scored by a GQ-CNN when one is given
(:func:`~gripflow.models.grasp.planner.plan_grasp`'s cross-entropy method), otherwise by how close each
candidate lies to the middle of the object it grasps and how well its axis lies across that object's
footprint. The plan becomes waypoints: over the grasp at a safe height with the jaws turned, down to
the grasp's depth, close (held :data:`CLOSE_STEPS` steps), lift to :data:`LIFT_TO_M`. Each step moves
towards the current waypoint as far as the action allows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripflow.datasets.rl.card import POLICIES

__all__ = ["CLOSE_STEPS", "LIFT_TO_M", "POLICIES", "Plan", "Policy", "RandomPolicy", "ScriptedGrasp", "make_policy"]

CLOSE_STEPS = 3
LIFT_TO_M = 0.2
LIFT_RAMP = 0.25  # the lift's speed grows by this share of the largest step each step
SAFE_ABOVE_M = 0.02  # the jaws' bottom this far above the tallest object on the way over
POSITION_TOL_M = 0.002
ANTIPODAL_WEIGHT = 8.0
CENTRE_SCALE_M = 0.005
LOWEST_BOTTOM_M = 0.003
SAMPLES = 100
TURN_TOL_RAD = 0.05


class Policy:
    """What drives an environment: :meth:`reset` per episode, :meth:`act` per step."""

    name = ""

    def reset(self, env, obs: dict) -> None:
        """A new episode began: ``env`` (unwrapped) has just been reset, ``obs`` is its first observation."""

    def act(self, obs: dict) -> np.ndarray:
        """(5,) float32 action in [-1, 1] for observation ``obs``."""
        raise NotImplementedError


class RandomPolicy(Policy):
    """Uniform actions over the action box."""

    name = "random"

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def act(self, obs):
        return self.rng.uniform(-1.0, 1.0, 5).astype(np.float32)


@dataclass(frozen=True)
class Plan:
    """One planned grasp in the world: the jaws' centre x, y (m), the height of their bottom (m), the jaw axis'
    turn (rad, in (-π/2, π/2]), the tallest object's top (m) and the planner's score."""

    x_m: float
    y_m: float
    bottom_m: float
    yaw_rad: float
    clear_m: float
    score: float


def _wrap_half(a: float) -> float:
    """``a`` as a jaw axis (a half turn is the same axis), in (-π/2, π/2]."""
    a = (a + math.pi / 2) % math.pi - math.pi / 2
    return a if a > -math.pi / 2 else a + math.pi


class ScriptedGrasp(Policy):
    """The grasp planner's plan as waypoints (see the module's docstring); ``model`` is an optional GQ-CNN."""

    name = "scripted"

    def __init__(self, rng: np.random.Generator, model=None, *, samples: int = SAMPLES):
        self.rng, self.model, self.samples = rng, model, samples
        self.plan: Plan | None = None

    # -- planning --------------------------------------------------------------------------------
    def reset(self, env, obs):
        self.env = env
        self.plan = self._plan(env, obs)
        self.phase, self.closed_for, self.lifted_for = "over", 0, 0

    def _plan(self, env, obs) -> Plan | None:
        from gripflow.envs.grasp import object_features
        from gripflow.collectors.grasp.scene import render_depth_m
        from gripflow.models.grasp.planner import antipodal_candidates, plan_grasp

        cam = env.planning_camera
        g = env.card.grasps
        depth, seg = render_depth_m(env.scene.cid, cam)
        feats = object_features(depth, seg, env.scene.bodies, cam)
        depth = np.where(np.isfinite(depth), depth, cam.plane_depth_m(0.0))
        seen = feats[:, 0] > 0
        if not seen.any():
            return None
        clear = float(feats[seen, 3].max())
        usable_m = g.max_width_m - g.finger_thickness_m  # the jaws' inner faces must clear the object
        if self.model is not None:
            planned = plan_grasp(self.model, depth, cam, self.rng, samples=250, elite=50, iterations=3,
                                 max_width_m=usable_m, mu=g.mu)
            cands = [planned] if planned is not None else []
        else:
            cands = antipodal_candidates(depth, cam, self.rng, self.samples, max_width_m=usable_m, mu=g.mu)
        height = _height_map(depth, cam)
        normals = _image_normals(depth)
        h, w = seg.shape
        index = {b: k for k, b in enumerate(env.scene.bodies)}
        found: dict[int, tuple] = {}  # body -> (score, (centre, axis, bottom, top)) of its best grasp
        for c in cands:
            u, v = int(round(c.u_px)), int(round(c.v_px))
            if not (0 <= u < w and 0 <= v < h) or seg[v, u] not in index:
                continue  # a pair of edges with no object between them (a wall's, or two objects')
            k = index[int(seg[v, u])]
            centre, axis, width_m = c.in_world(cam)
            top = float(feats[k, 3])
            bottom = max(min(float(centre[2]), top - 0.008) - 0.004, LOWEST_BOTTOM_M)
            # the open jaws must come down beside the object, not on it or on a neighbour or a wall
            under = _finger_clearance_m(height, cam, centre, axis, env)
            bottom = max(bottom, under + 0.002)
            if bottom > top - 0.006:
                continue
            if self.model is not None:
                score = float(c.quality)
            else:
                score = self._heuristic(centre, axis, feats[k]) + ANTIPODAL_WEIGHT * _antipodality(normals, c)
            if k not in found or score > found[k][0]:
                found[k] = (score, (centre, axis, bottom, top))
        best, best_score = None, -np.inf
        if found:
            # the object nearest the plate's middle that has a grasp (the observation's first object), so that
            # which object is grasped follows from what the policy sees
            mid = env.plate_centre_m
            k = min(found, key=lambda k: math.hypot(feats[k, 1] - mid[0], feats[k, 2] - mid[1]))
            best_score, best = found[k]
        if best is None:  # no antipodal pair on the image: across the nearest object's footprint
            k = int(np.argmin(np.hypot(feats[seen, 1] - env.centre[0], feats[seen, 2] - env.centre[1])))
            f = feats[seen][k]
            psi = 0.5 * math.atan2(f[4], f[5])
            centre = np.array([f[1], f[2], f[3] - 0.01])
            best = (centre, np.array([-math.sin(psi), math.cos(psi), 0.0]), max(f[3] - 0.012, 0.003), f[3])
        centre, axis, bottom, _top = best
        return Plan(float(centre[0]), float(centre[1]), float(bottom), _wrap_half(math.atan2(axis[1], axis[0])),
                    clear, float(best_score))

    @staticmethod
    def _heuristic(centre: np.ndarray, axis: np.ndarray, f: np.ndarray) -> float:
        """Higher for a grasp near its object's middle (``f``: its features) whose axis lies across the object's
        footprint (its short side)."""
        d = math.hypot(f[1] - centre[0], f[2] - centre[1])
        psi = 0.5 * math.atan2(f[4], f[5])  # the long axis; the jaws should close across it
        across = abs(math.sin(math.atan2(axis[1], axis[0]) - psi))  # 1: square across
        elongation = (f[7] - f[6]) / max(f[7], 1e-6)
        return -d / CENTRE_SCALE_M + elongation * 4.0 * across

    # -- acting ----------------------------------------------------------------------------------
    def act(self, obs):
        env = self.env
        state = np.asarray(obs["state"], np.float64)
        if state.ndim == 2:  # frame-stacked: the newest
            state = state[-1]
        here, yaw = state[:3], math.atan2(state[3], state[4])
        plan = self.plan
        if plan is None:
            return np.array([0, 0, 1, 0, -1], np.float32)
        turn = _wrap_half(plan.yaw_rad - yaw)
        grip = -1.0
        if self.phase == "over":
            goal = np.array([plan.x_m, plan.y_m, max(plan.clear_m + SAFE_ABOVE_M, plan.bottom_m)])
            if np.hypot(*(here[:2] - goal[:2])) < POSITION_TOL_M and abs(turn) < TURN_TOL_RAD \
                    and here[2] < goal[2] + 0.03:
                self.phase = "down"
            if here[2] < goal[2] - POSITION_TOL_M and np.hypot(*(here[:2] - goal[:2])) > 0.005:
                goal = np.array([here[0], here[1], goal[2]])  # up first, then across
        if self.phase == "down":
            goal = np.array([plan.x_m, plan.y_m, plan.bottom_m])
            if abs(here[2] - goal[2]) < POSITION_TOL_M or (env.centre[2] <= goal[2] + 1e-9 and here[2] < goal[2] + 0.004):
                self.phase = "close"
        if self.phase == "close":
            goal, grip = np.array([plan.x_m, plan.y_m, plan.bottom_m]), 1.0
            self.closed_for += 1
            if self.closed_for > CLOSE_STEPS:
                self.phase = "lift"
        speed = 1.0
        if self.phase == "lift":
            goal, grip, turn = np.array([plan.x_m, plan.y_m, LIFT_TO_M]), 1.0, 0.0
            self.lifted_for += 1
            speed = min(1.0, LIFT_RAMP * self.lifted_for)  # gently at first, so that the grip is not jerked
        # towards the goal from where the jaws were told to be (they lag a little behind)
        step = np.clip((goal - env.centre) / env.max_step_m, -speed, speed)
        return np.array([*step, np.clip(turn / env.max_turn_rad, -1.0, 1.0), grip], np.float32)


def _height_map(depth_m: np.ndarray, camera) -> np.ndarray:
    """(H, W) the height (m) above the plate of what each pixel sees."""
    v, u = np.mgrid[0:depth_m.shape[0], 0:depth_m.shape[1]].astype(np.float64)
    return camera.unproject(np.stack([u, v], axis=-1), depth_m)[..., 2]


def _image_normals(depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The depth image's gradient (gx, gy), per pixel (m per pixel)."""
    import cv2

    d = np.asarray(depth_m, np.float32)
    return cv2.Sobel(d, cv2.CV_32F, 1, 0, ksize=3) / 8.0, cv2.Sobel(d, cv2.CV_32F, 0, 1, ksize=3) / 8.0


def _antipodality(normals, c) -> float:
    """How squarely the grasp's axis meets the surfaces at its two contacts: the smaller cosine between the
    axis and each contact's inward normal (the strongest depth step within 2 px of it), 1 when square."""
    gx, gy = normals
    h, w = gx.shape
    d = np.array([math.cos(c.angle_rad), math.sin(c.angle_rad)])
    worst = 1.0
    for sign in (-1.0, 1.0):
        p = np.array([c.u_px, c.v_px]) + sign * d * c.width_px / 2
        u0, v0 = int(round(p[0])), int(round(p[1]))
        us, vs = np.clip(np.arange(u0 - 2, u0 + 3), 0, w - 1), np.clip(np.arange(v0 - 2, v0 + 3), 0, h - 1)
        patch_x, patch_y = gx[np.ix_(vs, us)], gy[np.ix_(vs, us)]
        k = np.unravel_index(np.argmax(np.hypot(patch_x, patch_y)), patch_x.shape)
        n = -np.array([patch_x[k], patch_y[k]])
        norm = float(np.hypot(*n))
        if norm == 0:
            return 0.0
        # the contact at -d pushes along +d, the one at +d along -d
        worst = min(worst, float((n / norm) @ (-sign * d)))
    return worst


def _finger_clearance_m(height: np.ndarray, camera, centre: np.ndarray, axis: np.ndarray, env) -> float:
    """The tallest thing (m) under either open jaw's footprint at this grasp (what they would come down on)."""
    g = env.card.grasps
    half_open = g.max_width_m / 2 + g.finger_thickness_m / 2
    across = np.array([-axis[1], axis[0], 0.0])
    s = np.linspace(-0.5, 0.5, 5)
    top = 0.0
    for sign in (-1.0, 1.0):
        mid = centre + sign * half_open * axis
        pts = (mid[None, None] + s[:, None, None] * g.finger_thickness_m * axis
               + s[None, :, None] * g.finger_width_m * across).reshape(-1, 3)
        pts[:, 2] = 0.0
        px = np.rint(camera.project(pts)).astype(int)
        inside = (px[:, 0] >= 0) & (px[:, 0] < height.shape[1]) & (px[:, 1] >= 0) & (px[:, 1] < height.shape[0])
        if not inside.all():
            return np.inf  # beyond the camera's view: not known to be clear
        top = max(top, float(height[px[:, 1], px[:, 0]].max()))
    return top


def make_policy(name: str, rng: np.random.Generator, *, checkpoint: str | None = None) -> Policy:
    """The policy ``name`` (:data:`POLICIES`); ``checkpoint`` is a `gripflow train bc` or `tqc` run for ``"checkpoint"``,
    or a GQ-CNN run that scores the scripted planner's grasps for ``"scripted"``."""
    if name == "random":
        return RandomPolicy(rng)
    if name == "scripted":
        model = None
        if checkpoint:
            from gripflow.models.grasp.evaluate import load_gqcnn_run

            _, model = load_gqcnn_run(checkpoint)
        return ScriptedGrasp(rng, model)
    if name == "checkpoint":
        if not checkpoint:
            raise ValueError("the checkpoint policy needs a checkpoint (a `gripflow train bc` or `tqc` run)")
        from gripflow.models.run import read_run_model

        if read_run_model(checkpoint) == "tqc":
            from gripflow.envs.tqc import load_tqc

            return load_tqc(checkpoint)
        from gripflow.models.rl.bc import load_policy

        return load_policy(checkpoint)
    raise ValueError(f"unknown policy {name!r}; choose among {', '.join(POLICIES)}")
