"""``gripflow/GraspCloudGripper-v0``: grasping novel objects as an episodic MDP (the grasping project's Task I).

Each episode drops a new set of the card's objects onto the plate (the grasp task's scenes,
train or test objects), with the CloudGripper's parallel jaws 10 cm above the plate's middle.

**Actions** ``Box(-1, 1, (5,))``: dx, dy, dz (each times ``max_step_m``, 1 cm), a turn dφ about z
(times ``max_turn_rad``, 0.2 rad) and the gripper g (> 0 closes, <= 0 opens). An action outside
the box is clipped and counted in ``info["clipped_actions"]``; a non-finite one is refused
(``ValueError``). The jaws stay inside the enclosure; pushed down, they stop on the plate (a collision).

**Observations** (a dict; ``obs_mode`` picks its keys):

- ``depth`` (H, W, 1) float32 metres from the overhead camera: the card's depth camera at its
  height, its focal length set so that the enclosure (plus 1 cm each side) fills the image's
  ``image_px`` columns (3.75 mm a pixel at 64 px), so that a 2-4 cm object spans 5-10 pixels;
- ``rgb`` (H, W, 3) uint8 from the same camera when ``rgb=True``;
- ``state`` (7,) float32: the jaws' centre x, y, z (m), sin φ, cos φ, their opening (m) and whether
  they are closed (0/1);
- ``objects`` (K, 8) float32, K the card's most objects per scene: each object as the overhead camera
  sees it (:func:`object_features`): present (0/1), x, y (m, its seen pixels' centre), top z (m),
  sin 2ψ, cos 2ψ (ψ: the footprint's long axis, ambiguous by a half turn), its footprint's width and
  length (m, from the pixels' second moments); the seen objects nearest the plate's middle first,
  then zero rows (absent or hidden objects).

``obs_mode="image"`` (default) gives depth, rgb and state; ``"state"`` gives state and objects (the
low-dimensional observation TQC trains on); ``"all"`` gives every key (what ``gripflow collect``
records). :class:`FrameStack` stacks them over time.

**The claw** closes at ``JAW_SPEED_M_S`` per jaw and squeezes with at most ``GRIP_FORCE_N``; its pads'
friction is ``jaw_friction`` (:data:`JAW_FRICTION`).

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
from gripflow.collectors.grasp.scene import GraspScene, draw_objects, gl_projection, gl_view, render_depth_m
from gripflow.collectors.workcell import episode_rng
from gripflow.datasets.camera import CameraModel
from gripflow.datasets.card import load_card

__all__ = ["JAW_FRICTION", "OBJECT_FEATURES", "OBS_MODES", "REWARDS", "SUBSTEPS", "FrameStack", "GraspEnv", "object_features", "ordered_objects",
           "zoomed_camera"]

LIFT_M = 0.125
GRIP_FORCE_N = 10.0
#: how fast each jaw moves when the claw closes or opens (m/s): a servo's pace, so that a closing jaw
#: meets a light object without the impact that would fling it
JAW_SPEED_M_S = 0.15
#: the jaws' own friction coefficient; PyBullet multiplies it by the object's (0.4-0.6 on the shipped cards), so
#: 2 gives 0.8-1.2, a rubber pad's. PyBullet touches a flat finger at one point, with no patch to resist a held
#: object's turn; with bare plastic's 0.4-0.6 one grasp in five slipped out while lifting (docs/rl.md).
JAW_FRICTION = 2.0
#: the seed's shaped reward: each stage once per episode, a collision, a step. The RL dataset's schema writes the
#: same table (``datasets/rl/schema.py``; this module is the grasp task's and may not import the RL task's; a
#: test holds the two equal)
REWARDS = {"reach": 1.0, "touch": 7.0, "grasp": 49.0, "lift": 343.0, "collision": -1.0, "step": -0.005}
SUBSTEPS = 10  # physics steps per action (4 ms each: 25 actions a second)
SOLVER_ITERATIONS = 15
#: while the claw is closed the squeeze's contacts need more (with 15, a held object creeps down the jaws)
SOLVER_ITERATIONS_CLOSED = 50
OBS_MODES = ("image", "state", "all")
#: the columns of the ``objects`` observation
OBJECT_FEATURES = ("present", "x_m", "y_m", "top_z_m", "sin_2psi", "cos_2psi", "width_m", "length_m")
VIEW_MARGIN_M = 0.01


def zoomed_camera(depth: CameraModel, workspace, image_px: int) -> CameraModel:
    """``depth`` (a looking-down camera) with ``image_px`` columns whose view spans the enclosure plus
    :data:`VIEW_MARGIN_M` each side, centred over it, rows in the enclosure's aspect (square pixels)."""
    (x0, x1), (y0, y1) = workspace.enclosure_x_m, workspace.enclosure_y_m
    span_x, span_y = x1 - x0 + 2 * VIEW_MARGIN_M, y1 - y0 + 2 * VIEW_MARGIN_M
    height_px = max(8, int(round(image_px * span_y / span_x)))
    height_m = depth.position_m[2]
    f = image_px * height_m / span_x
    return replace(depth, width_px=int(image_px), height_px=height_px, fx_px=f, fy_px=f, cx_px=(image_px - 1) / 2,
                   cy_px=(height_px - 1) / 2, position_m=((x0 + x1) / 2, (y0 + y1) / 2, height_m),
                   distortion=(0.0, 0.0, 0.0, 0.0, 0.0))


def ordered_objects(feats: np.ndarray, centre_m, k: int) -> np.ndarray:
    """(k, 8) the seen objects of ``feats`` (:func:`object_features`) nearest ``centre_m`` (x, y) first, then
    zero rows: the observation's order, which does not depend on the simulator's body order."""
    seen = feats[feats[:, 0] > 0]
    order = np.argsort(np.hypot(seen[:, 1] - centre_m[0], seen[:, 2] - centre_m[1]), kind="stable")
    out = np.zeros((k, feats.shape[1]), np.float32)
    out[:min(k, len(seen))] = seen[order][:k]
    return out


def object_features(depth_m: np.ndarray, seg: np.ndarray, bodies, camera: CameraModel) -> np.ndarray:
    """(len(bodies), 8) each body as a looking-down camera sees it (:data:`OBJECT_FEATURES`).

    Parameters
    ----------
    depth_m : (H, W) float array
        Depth along the optical axis (m), NaN where nothing is seen.
    seg : (H, W) int array
        The body seen at each pixel (-1: none).
    bodies : sequence of int
        The bodies to describe, in order.
    camera : CameraModel
        The camera that saw them.
    """
    out = np.zeros((len(bodies), len(OBJECT_FEATURES)), np.float32)
    v, u = np.nonzero(np.isin(seg, bodies) & np.isfinite(depth_m))
    if len(u) == 0:
        return out
    pts = camera.unproject(np.stack([u, v], axis=1).astype(np.float64), depth_m[v, u])
    ids = seg[v, u]
    for k, b in enumerate(bodies):
        sel = ids == b
        n = int(sel.sum())
        if n < 2:
            continue
        q = pts[sel]
        c = q[:, :2].mean(axis=0)
        d = q[:, :2] - c
        cov = d.T @ d / n
        # each pixel is a square, not a point: its own spread (side² / 12), so that a 2-pixel object is 2 pixels wide
        side_m = (camera.position_m[2] - q[:, 2].max()) / camera.fx_px
        cov = cov + np.eye(2) * side_m ** 2 / 12.0
        evals, evecs = np.linalg.eigh(cov)
        major = evecs[:, 1]
        psi = math.atan2(major[1], major[0])
        out[k] = (1.0, c[0], c[1], q[:, 2].max(), math.sin(2 * psi), math.cos(2 * psi),
                  math.sqrt(12.0 * max(evals[0], 0.0)), math.sqrt(12.0 * max(evals[1], 0.0)))
    return out


def _any_of(seg: np.ndarray, bodies) -> np.ndarray:
    """Where ``seg`` is one of the few ``bodies`` (``np.isin``'s answer, without its sort for a handful)."""
    out = np.zeros(seg.shape, bool)
    for b in bodies:
        out |= seg == b
    return out


class GraspEnv(gym.Env):
    """See the module's docstring. ``card`` is a grasp card's name (or a Card); ``split`` overrides its objects'
    train/test split."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, card="rl-grasp-random-objects", *, split: str | None = "train", image_px: int = 64,
                 rgb: bool = True, obs_mode: str = "image", max_steps: int = 100, max_step_m: float = 0.01,
                 max_turn_rad: float = 0.2, reach_m: float = 0.02, jaw_friction: float = JAW_FRICTION,
                 render_mode: str | None = None):
        base = load_card(card) if isinstance(card, str) else card
        if base.kind not in ("grasp", "rl", "moving") or base.grasp_objects is None or base.grasps is None:
            raise ValueError(f"{base.name}: a {base.kind} card; GraspCloudGripper needs a grasp, rl or moving card")
        if obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {', '.join(OBS_MODES)}, got {obs_mode!r}")
        if split is not None:
            base = replace(base, grasp_objects=replace(base.grasp_objects, split=split))
        self.card = base
        self.max_steps, self.max_step_m, self.max_turn_rad, self.reach_m = max_steps, max_step_m, max_turn_rad, reach_m
        self.jaw_friction = float(jaw_friction)
        self.render_mode, self.obs_mode = render_mode, obs_mode
        #: the card's own depth camera (full resolution), which the scripted planner plans on
        self.planning_camera = CameraModel.from_spec(base.depth_camera)
        self.camera = zoomed_camera(self.planning_camera, base.workspace, image_px)
        self._plate_depth = self.camera.plane_depth_m(0.0).astype(np.float32)  # the camera never moves
        self._gl = (gl_view(self.camera), gl_projection(self.camera))
        h, w = self.camera.height_px, self.camera.width_px
        self.with_rgb = rgb and obs_mode != "state"
        self.max_objects = base.grasp_objects.per_scene[1]
        ws = base.workspace
        self.plate_centre_m = (float(np.mean(ws.enclosure_x_m)), float(np.mean(ws.enclosure_y_m)))
        obs = {}
        if obs_mode != "state":
            obs["depth"] = spaces.Box(0.0, 5.0, (h, w, 1), np.float32)
            if self.with_rgb:
                obs["rgb"] = spaces.Box(0, 255, (h, w, 3), np.uint8)
        obs["state"] = spaces.Box(-np.inf, np.inf, (7,), np.float32)
        if obs_mode != "image":
            obs["objects"] = spaces.Box(-np.inf, np.inf, (self.max_objects, len(OBJECT_FEATURES)), np.float32)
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
        # the overhead camera need not rasterise the plate: where it sees nothing the observation is the plate's exact
        # plane (:meth:`_observe`, the scripted planner), and drawing it was half of every step's render
        p.changeVisualShape(self.scene.plate, -1, rgbaColor=[1.0, 1.0, 1.0, 0.0], physicsClientId=cid)
        # the scene settled with the card's solver; the episode's contacts need fewer iterations per step
        p.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS, physicsClientId=cid)
        ws = self.card.workspace
        self.bounds = (np.array([ws.enclosure_x_m[0] + 0.01, ws.enclosure_y_m[0] + 0.01, -0.002]),
                       np.array([ws.enclosure_x_m[1] - 0.01, ws.enclosure_y_m[1] - 0.01, 0.2]))
        self.centre = np.array([np.mean(ws.enclosure_x_m), np.mean(ws.enclosure_y_m), 0.1])
        self.yaw, self.closed = 0.0, False
        self.jaws = Jaws(cid, self.card.grasps, friction=self.jaw_friction, yaw=0.0, collide=True)
        self._half_open = self.card.grasps.max_width_m / 2 + self.card.grasps.finger_thickness_m / 2
        self.jaws.put(self._finger_centre(), self.yaw, self._half_open)
        self._half = self._half_open
        self._aim = None
        self._dt = p.getPhysicsEngineParameters(physicsClientId=cid)["fixedTimeStep"]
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
        closed = bool(a[4] > 0)
        if closed != self.closed:
            p.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS_CLOSED if closed else SOLVER_ITERATIONS,
                                        physicsClientId=cid)
        self.closed = closed
        target = self.card.grasps.finger_thickness_m / 2 - 0.002 if self.closed else self._half_open
        reach = JAW_SPEED_M_S * self._dt
        centre = self._finger_centre()
        force = GRIP_FORCE_N if self.closed else 200.0
        for k in range(SUBSTEPS):
            self._half += min(max(target - self._half, -reach), reach)
            aim = (*centre, self.yaw, self._half, force)
            if aim != self._aim:  # the constraints keep their last target: re-aim only when it moves
                self.jaws.drive(centre, self.yaw, self._half, force)
                self._aim = aim
            self._before_substep((self.steps * SUBSTEPS + k + 1) * self._dt)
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

    def _before_substep(self, t_s: float) -> None:
        """Called before each physics step with the time it steps to (s since the reset): a subclass moves
        things here (the moving-object environment's carrier)."""

    # -- what happened ---------------------------------------------------------------------------
    def _solids(self) -> list[int]:
        """The bodies a jaw collides with when it touches them (the plate and the walls)."""
        return [self.scene.plate, *self.scene.walls]

    def _hits_solid(self) -> bool:
        cid = self.scene.cid
        solids = self._solids()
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
        depth, seg = render_depth_m(self.scene.cid, self.camera, self._gl)
        obs = {}
        if self.obs_mode != "state":
            filled = np.where(np.isfinite(depth), depth, self._plate_depth).astype(np.float32)
            obs["depth"] = np.nan_to_num(filled, nan=0.0)[..., None]
            if self.with_rgb:
                obs["rgb"] = self._rgb(seg)
        obs["state"] = self._state()
        if self.obs_mode != "image":
            obs["objects"] = ordered_objects(object_features(depth, seg, self.scene.bodies, self.camera),
                                             self.plate_centre_m, self.max_objects)
        return obs

    def _rgb(self, seg: np.ndarray) -> np.ndarray:
        """Colour by what each pixel sees: the plate grey, objects the card's colour, the jaws dark."""
        img = np.full(seg.shape + (3,), 200, np.uint8)
        img[_any_of(seg, self.scene.bodies)] = np.asarray(self.card.grasp_objects.color_rgb, np.uint8)
        img[_any_of(seg, self.jaws.bodies)] = (40, 40, 40)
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
