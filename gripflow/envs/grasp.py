"""``gripflow/GraspCloudGripper-v0``: grasping novel objects as an episodic MDP (the grasping project's Task I).

Each episode drops a new set of the card's objects onto the plate (the grasp task's scenes,
train or test objects), with the CloudGripper's parallel jaws 10 cm above the plate's middle.

**Actions** ``Box(-1, 1, (5,))``: dx, dy, dz (each times ``max_step_m``, 1 cm), a turn dφ about z
(times ``max_turn_rad``, 0.2 rad) and the gripper g (> 0 closes, <= 0 opens). An action outside
the box is clipped and counted in ``info["clipped_actions"]``; a non-finite one is refused
(``ValueError``). The jaws stay inside the enclosure; pushed down, they stop on the plate (a collision).

**Observations** (a dict): ``depth`` (H, W, 1) float32 metres from the overhead camera (the
card's depth camera, scaled to ``image_px``), ``rgb`` (H, W, 3) uint8 from the same camera when
``rgb=True``, and ``state`` (7,) float32: the jaws' centre x, y, z (m), sin φ, cos φ, their
opening (m) and whether they are closed (0/1). :class:`FrameStack` stacks them over time.

**Reward**, as the seed gives it: each stage once per episode, reaching +1 (the jaws' centre within
``reach_m`` of an object, horizontally, and within 5 cm above its top), touching +7 (a jaw touches
an object), grasping +49 (closed, both jaws on one object), lifting +343 (that object 12.5 cm above
the plate: success, the episode ends); -1 for every step that starts a collision of the jaws with
the plate or the walls, and -0.005 a step. At most ``max_steps`` (100) steps. ``info`` carries
``success``, ``collisions``, ``stages`` (which were reached) and ``terms`` (this step's reward by term).

The same seed gives the same scene and, for the same actions, the same observations.
"""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gripflow.collectors.cell import pybullet as p
from gripflow.collectors.grasp.jaws import FINGER_HEIGHT_M, Jaws
from gripflow.collectors.grasp.scene import GraspScene, draw_objects, render_depth_m
from gripflow.collectors.workcell import episode_rng
from gripflow.datasets.camera import CameraModel
from gripflow.datasets.card import load_card

__all__ = ["REWARDS", "FrameStack", "GraspEnv"]

#: the seed's shaped reward: each stage once per episode, a collision, a step
REWARDS = {"reach": 1.0, "touch": 7.0, "grasp": 49.0, "lift": 343.0, "collision": -1.0, "step": -0.005}
LIFT_M = 0.125
GRIP_FORCE_N = 10.0
SUBSTEPS = 10  # physics steps per action (4 ms each: 25 actions a second)
SOLVER_ITERATIONS = 15


class GraspEnv(gym.Env):
    """See the module's docstring. ``card`` is a grasp card's name (or a Card); ``split`` overrides its objects'
    train/test split."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, card="grasp-random-objects", *, split: str | None = "train", image_px: int = 64,
                 rgb: bool = True, max_steps: int = 100, max_step_m: float = 0.01, max_turn_rad: float = 0.2,
                 reach_m: float = 0.02, render_mode: str | None = None):
        base = load_card(card) if isinstance(card, str) else card
        if base.kind != "grasp":
            raise ValueError(f"{base.name}: a {base.kind} card; GraspCloudGripper needs a grasp card")
        if split is not None:
            base = replace(base, grasp_objects=replace(base.grasp_objects, split=split))
        self.card = base
        self.max_steps, self.max_step_m, self.max_turn_rad, self.reach_m = max_steps, max_step_m, max_turn_rad, reach_m
        self.render_mode = render_mode
        depth = CameraModel.from_spec(base.depth_camera)
        k = image_px / depth.width_px
        self.camera = replace(depth, width_px=image_px, height_px=int(round(depth.height_px * k)),
                              fx_px=depth.fx_px * k, fy_px=depth.fy_px * k, cx_px=(image_px - 1) / 2,
                              cy_px=(round(depth.height_px * k) - 1) / 2)
        self._plate_depth = self.camera.plane_depth_m(0.0).astype(np.float32)  # the camera never moves
        h, w = self.camera.height_px, self.camera.width_px
        self.with_rgb = rgb
        obs = {"depth": spaces.Box(0.0, 5.0, (h, w, 1), np.float32),
               "state": spaces.Box(-np.inf, np.inf, (7,), np.float32)}
        if rgb:
            obs["rgb"] = spaces.Box(0, 255, (h, w, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (5,), np.float32)
        self.scene: GraspScene | None = None
        self.jaws: Jaws | None = None
        self._episode = 0

    # -- episode ----------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        self.close()
        draw_seed = int(self.np_random.integers(0, 2**31 - 1))
        rng = episode_rng(draw_seed, 0, 0)
        for _ in range(5):  # a scene that never settles is drawn again
            objects = draw_objects(self.card, rng)
            self.scene = GraspScene(self.card, objects, rng)
            _, rested = self.scene.settle()
            if rested:
                break
            self.scene.close()
        cid = self.scene.cid
        # the scene settled with the card's solver; the episode's contacts need fewer iterations per step
        p.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS, physicsClientId=cid)
        ws = self.card.workspace
        self.bounds = (np.array([ws.enclosure_x_m[0] + 0.01, ws.enclosure_y_m[0] + 0.01, -0.002]),
                       np.array([ws.enclosure_x_m[1] - 0.01, ws.enclosure_y_m[1] - 0.01, 0.2]))
        self.centre = np.array([np.mean(ws.enclosure_x_m), np.mean(ws.enclosure_y_m), 0.1])
        self.yaw, self.closed = 0.0, False
        self.jaws = Jaws(cid, self.card.grasps, friction=1.0, yaw=0.0, collide=True)
        self._half_open = self.card.grasps.max_width_m / 2 + self.card.grasps.finger_thickness_m / 2
        self.jaws.put(self._finger_centre(), self.yaw, self._half_open)
        self.steps, self.collisions, self.clipped = 0, 0, 0
        self.stages = dict.fromkeys(("reach", "touch", "grasp", "lift"), False)
        self._touching_solid = False
        self._z0 = {b: p.getBasePositionAndOrientation(b, physicsClientId=cid)[0][2] for b in self.scene.bodies}
        return self._observe(), self._info({k: 0.0 for k in REWARDS})

    def _finger_centre(self) -> np.ndarray:
        return self.centre + np.array([0.0, 0.0, FINGER_HEIGHT_M / 2])

    def step(self, action):
        a = np.asarray(action, np.float64).reshape(-1)
        if a.shape != (5,) or not np.isfinite(a).all():
            raise ValueError(f"an action is 5 finite numbers (dx, dy, dz, dphi, grip) in [-1, 1], got {action!r}")
        if (np.abs(a) > 1.0).any():
            self.clipped += 1
            a = np.clip(a, -1.0, 1.0)
        cid = self.scene.cid
        self.centre = np.clip(self.centre + a[:3] * self.max_step_m, *self.bounds)
        self.yaw = (self.yaw + a[3] * self.max_turn_rad + math.pi) % (2 * math.pi) - math.pi
        self.closed = bool(a[4] > 0)
        half = self.card.grasps.finger_thickness_m / 2 - 0.002 if self.closed else self._half_open
        for _ in range(SUBSTEPS):
            self.jaws.drive(self._finger_centre(), self.yaw, half, GRIP_FORCE_N if self.closed else 200.0)
            p.stepSimulation(physicsClientId=cid)
        self.steps += 1
        terms = {k: 0.0 for k in REWARDS}
        terms["step"] = REWARDS["step"]
        solid = self._hits_solid()
        if solid and not self._touching_solid:
            self.collisions += 1
            terms["collision"] = REWARDS["collision"]
        self._touching_solid = solid
        for stage, done in self._stages().items():
            if done and not self.stages[stage]:
                self.stages[stage] = True
                terms[stage] = REWARDS[stage]
        terminated = self.stages["lift"]
        truncated = not terminated and self.steps >= self.max_steps
        return self._observe(), float(sum(terms.values())), terminated, truncated, self._info(terms)

    # -- what happened ---------------------------------------------------------------------------
    def _hits_solid(self) -> bool:
        cid = self.scene.cid
        solids = [self.scene.plate, *self.scene.walls]
        return any(p.getContactPoints(f, s, physicsClientId=cid) for f in self.jaws.bodies for s in solids)

    def _stages(self) -> dict[str, bool]:
        cid = self.scene.cid
        mid = self.jaws.positions().mean(axis=0)
        out = dict.fromkeys(self.stages, False)
        for b in self.scene.bodies:
            pos = np.array(p.getBasePositionAndOrientation(b, physicsClientId=cid)[0])
            top = p.getAABB(b, physicsClientId=cid)[1][2]
            if np.hypot(*(mid[:2] - pos[:2])) < self.reach_m and mid[2] - FINGER_HEIGHT_M / 2 < top + 0.05:
                out["reach"] = True
            touch = self.jaws.touching(b)
            if any(touch):
                out["touch"] = True
            if self.closed and all(touch):
                out["grasp"] = True
                if pos[2] - self._z0[b] >= LIFT_M:
                    out["lift"] = True
        return out

    def _observe(self) -> dict:
        depth, seg = render_depth_m(self.scene.cid, self.camera)
        depth = np.where(np.isfinite(depth), depth, self._plate_depth).astype(np.float32)
        obs = {"depth": np.nan_to_num(depth, nan=0.0)[..., None], "state": self._state()}
        if self.with_rgb:
            obs["rgb"] = self._rgb(seg)
        return obs

    def _rgb(self, seg: np.ndarray) -> np.ndarray:
        """Colour by what each pixel sees: the plate grey, objects the card's colour, the jaws dark."""
        img = np.full(seg.shape + (3,), 200, np.uint8)
        objects = np.isin(seg, self.scene.bodies)
        img[objects] = np.asarray(self.card.grasp_objects.color_rgb, np.uint8)
        img[np.isin(seg, self.jaws.bodies)] = (40, 40, 40)
        return img

    def _state(self) -> np.ndarray:
        f = self.jaws.positions()
        mid = f.mean(axis=0)
        opening = max(0.0, float(np.linalg.norm(f[1, :2] - f[0, :2])) - self.card.grasps.finger_thickness_m)
        return np.array([mid[0], mid[1], mid[2] - FINGER_HEIGHT_M / 2, math.sin(self.yaw), math.cos(self.yaw),
                         opening, float(self.closed)], np.float32)

    def _info(self, terms: dict) -> dict:
        return {"success": self.stages["lift"], "collisions": self.collisions, "stages": dict(self.stages),
                "terms": terms, "clipped_actions": self.clipped, "steps": self.steps}

    def render(self):
        if self.render_mode == "rgb_array" and self.scene is not None:
            _, seg = render_depth_m(self.scene.cid, self.camera)
            return self._rgb(seg)
        return None

    def close(self):
        if self.scene is not None:
            self.scene.close()
            self.scene = None
            self.jaws = None


class FrameStack(gym.ObservationWrapper):
    """The last ``k`` observations of every key, stacked on a new leading axis (the seed's stacked observations)."""

    def __init__(self, env: gym.Env, k: int = 4):
        super().__init__(env)
        self.k = int(k)
        self.observation_space = spaces.Dict({
            key: spaces.Box(np.repeat(box.low[None], self.k, 0), np.repeat(box.high[None], self.k, 0),
                            (self.k, *box.shape), box.dtype)
            for key, box in env.observation_space.spaces.items()})
        self._frames: dict[str, list] = {}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._frames = {k: [v] * self.k for k, v in obs.items()}
        return self._stacked(), info

    def observation(self, observation):
        for k, v in observation.items():
            self._frames[k] = self._frames[k][1:] + [v]
        return self._stacked()

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self.observation(obs), reward, terminated, truncated, info

    def _stacked(self) -> dict:
        return {k: np.stack(v) for k, v in self._frames.items()}
