"""``gripflow/MovingGraspCloudGripper-v0``: grasping an object that moves along a path it does not announce (the
grasping project's Task II), in the grasping environment's cell.

Each episode settles one of the card's objects, carries it to the start of a path of the card's
``[motion]`` (linear, linear beside obstacles, circular, sinusoidal, :mod:`gripflow.datasets.moving.paths`)
and moves it along that path: a carrier (a conveyor, a turntable) pulls its base towards the
path's pose with at most ``carrier_force_n``, at every physics step. When the claw closes with both
jaws on the object the carrier lets go, as a belt does when an object is picked off it.

Its pose is observed ``observe_hz`` times a second with Gaussian noise, and each observation reaches
the controller ``latency_s`` after it was made; between arrivals the observation holds the last one. Actions, rewards and success are the grasping environment's
(:class:`~gripflow.envs.grasp.GraspEnv`); an episode lasts the path's duration.

**Observations** (a dict): ``state`` (7,) the jaws' (as the grasping environment's), ``object_pose`` (3,)
the last observed x, y (m) and turn dψ (rad, from the pose it rested in, unwrapped), ``observed``
(1,) 1 on the step a new observation arrived, and ``object_age_s`` (1,) how old the last one is.
``info`` adds the truth: ``true_pose`` (4,) x, y, z (m) and dψ, ``carried`` (still on the carrier), the
``path`` and the ``obstacles`` (n, 2) centres (m).
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from gripflow.collectors.cell import OBJECT, SOLID, pybullet as p
from gripflow.datasets.card import load_card
from gripflow.datasets.moving.paths import KINDS, MovingPath, draw_path, path_pose, region_m
from gripflow.envs.grasp import JAW_FRICTION, REWARDS, SUBSTEPS, GraspEnv

__all__ = ["MovingGraspEnv", "relative_yaw"]


def relative_yaw(q_xyzw, q0_xyzw) -> float:
    """The turn about z (rad) that takes orientation ``q0`` to ``q`` (both quaternions x, y, z, w)."""
    r = np.asarray(p.getMatrixFromQuaternion(q_xyzw)).reshape(3, 3)
    r0 = np.asarray(p.getMatrixFromQuaternion(q0_xyzw)).reshape(3, 3)
    rel = r @ r0.T
    return math.atan2(rel[1, 0], rel[0, 0])


class MovingGraspEnv(GraspEnv):
    """See the module's docstring. ``card`` is a moving-object card's name (or a Card)."""

    def __init__(self, card="moving-primitives", *, split: str | None = None, image_px: int = 64,
                 obs_mode: str = "state", max_step_m: float = 0.01, max_turn_rad: float = 0.2,
                 jaw_friction: float | None = None, render_mode: str | None = None):
        base = load_card(card) if isinstance(card, str) else card
        if base.kind != "moving" or base.motion is None:
            raise ValueError(f"{base.name}: a {base.kind} card; MovingGraspCloudGripper needs a moving card")
        self.motion = base.motion
        steps = int(round(base.motion.duration_s * base.fps))
        super().__init__(base, split=split, image_px=image_px, rgb=False, obs_mode=obs_mode, max_steps=steps,
                         max_step_m=max_step_m, max_turn_rad=max_turn_rad,
                         jaw_friction=JAW_FRICTION if jaw_friction is None else jaw_friction, render_mode=render_mode)
        obs = dict(self.observation_space.spaces)
        obs.pop("objects", None)
        obs["object_pose"] = spaces.Box(-np.inf, np.inf, (3,), np.float32)
        obs["observed"] = spaces.Box(0.0, 1.0, (1,), np.float32)
        obs["object_age_s"] = spaces.Box(0.0, np.inf, (1,), np.float32)
        self.observation_space = spaces.Dict(obs)
        self.path: MovingPath | None = None
        self.obstacle_bodies: list[int] = []
        self.obstacles_m = np.zeros((0, 2))

    @property
    def step_s(self) -> float:
        """Seconds per action."""
        return SUBSTEPS * self._dt

    def reset(self, *, seed: int | None = None, options=None):
        """``options["path"]`` picks the path kind (else drawn among the card's ``paths``)."""
        self.path = None
        super().reset(seed=seed)
        m, cid = self.motion, self.scene.cid
        rng = np.random.default_rng(int(self.np_random.integers(0, 2**31 - 1)))
        kind = (options or {}).get("path") or str(rng.choice(list(m.paths)))
        if kind not in KINDS:
            raise ValueError(f"options['path'] must be one of {', '.join(KINDS)}, got {kind!r}")
        region = region_m(self.card.workspace, m.clearance_m)
        self.path = draw_path(kind, m, region, rng)
        self.body = self.scene.bodies[0]
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=cid)
        self._rest_z, self._q0 = pos[2], orn
        x, y, _ = path_pose(self.path, 0.0)[0]
        p.resetBasePositionAndOrientation(self.body, [x, y, pos[2]], orn, physicsClientId=cid)
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        self._z0 = {self.body: pos[2]}
        self._build_obstacles()
        self._carrier = p.createConstraint(self.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                           [x, y, pos[2]], childFrameOrientation=orn, physicsClientId=cid)
        p.changeConstraint(self._carrier, maxForce=m.carrier_force_n, physicsClientId=cid)
        self.carried = True
        self._noise_rng = np.random.default_rng(int(rng.integers(0, 2**31 - 1)))
        self._last_yaw = 0.0
        self._observed_at = -1
        self._pending: list[tuple[float, np.ndarray]] = []
        self._observe_pose(0.0, force=True)
        return self._observe(), self._info({k: 0.0 for k in REWARDS})

    def _build_obstacles(self) -> None:
        cid, m = self.scene.cid, self.motion
        self.obstacle_bodies = []
        self.obstacles_m = np.zeros((0, 2))
        if self.path.kind != "obstacles" or m.obstacles == 0:
            return
        from gripflow.datasets.moving.paths import obstacle_boxes

        region = region_m(self.card.workspace, m.clearance_m)
        walls = (region[0] - m.clearance_m, region[1] + m.clearance_m)
        self.obstacles_m = obstacle_boxes(self.path, m.obstacles, m.obstacle_offset_m, m.obstacle_size_m, walls)
        half = [m.obstacle_size_m / 2, m.obstacle_size_m / 2, m.obstacle_height_m / 2]
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        for cx, cy in self.obstacles_m:
            body = p.createMultiBody(0, shape, basePosition=[cx, cy, m.obstacle_height_m / 2], physicsClientId=cid)
            p.setCollisionFilterGroupMask(body, -1, SOLID, OBJECT, physicsClientId=cid)
            self.obstacle_bodies.append(body)

    def _solids(self) -> list[int]:
        return [*super()._solids(), *self.obstacle_bodies]

    def _before_substep(self, t_s: float) -> None:
        if not self.carried:
            return
        x, y, dpsi = path_pose(self.path, t_s)[0]
        orn = p.getQuaternionFromEuler([0, 0, dpsi])
        _, q = p.multiplyTransforms([0, 0, 0], orn, [0, 0, 0], self._q0)
        p.changeConstraint(self._carrier, [x, y, self._rest_z], q, maxForce=self.motion.carrier_force_n,
                           physicsClientId=self.scene.cid)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        if self.carried and self.closed and all(self.jaws.touching(self.body)):
            p.removeConstraint(self._carrier, physicsClientId=self.scene.cid)
            self.carried = False
        self._observe_pose(self.steps * self.step_s)
        return self._observe(), reward, terminated, truncated, self._info(info["terms"])

    # -- what is seen ------------------------------------------------------------------------------
    def true_pose(self) -> np.ndarray:
        """(4,) the object's x, y, z (m) and its turn dψ (rad) since it rested, unwrapped."""
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.scene.cid)
        yaw = relative_yaw(orn, self._q0)
        yaw = self._last_yaw + (yaw - self._last_yaw + math.pi) % (2 * math.pi) - math.pi
        self._last_yaw = yaw
        return np.array([pos[0], pos[1], pos[2], yaw])

    def _observe_pose(self, t_s: float, *, force: bool = False) -> None:
        """A new noisy observation when the observer's clock has ticked since the last one; it is delivered
        ``latency_s`` later (the first one, made at the reset, at once: the controller starts from it)."""
        m = self.motion
        self._truth = self.true_pose()
        tick = int(math.floor(t_s * m.observe_hz + 1e-9))
        if force or tick != self._observed_at:
            self._observed_at = tick
            noise = self._noise_rng.normal(0.0, 1.0, 3) * np.array([m.noise_m, m.noise_m, m.noise_rad])
            self._pending.append((t_s, self._truth[[0, 1, 3]] + noise))
        self.fresh = False
        while self._pending and (force or self._pending[0][0] + m.latency_s <= t_s + 1e-9):
            self.observed_t_s, self.observed_pose = self._pending.pop(0)
            self.fresh = True

    def _observe(self) -> dict:
        obs = {"state": self._state()}
        if self.obs_mode != "state":
            full = super()._observe()
            obs.update({k: v for k, v in full.items() if k in ("depth", "rgb")})
        if self.path is None:  # the base class's reset observes before the path is drawn
            return obs
        obs["object_pose"] = np.asarray(self.observed_pose, np.float32)
        obs["observed"] = np.array([float(self.fresh)], np.float32)
        obs["object_age_s"] = np.array([self.steps * self.step_s - self.observed_t_s], np.float32)
        return obs

    def _info(self, terms: dict) -> dict:
        out = super()._info(terms)
        if self.path is not None and hasattr(self, "_truth"):
            out.update(true_pose=self._truth.copy(), carried=self.carried, path=self.path,
                       obstacles=self.obstacles_m.copy(), t_s=self.steps * self.step_s)
        return out

    def close(self):
        super().close()
        self.obstacle_bodies = []
