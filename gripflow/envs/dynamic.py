"""Grasping a moving object (the grasping project's Task II): a grasp database, pose prediction, reachability and
closing while moving with the object, in ``gripflow/MovingGraspCloudGripper-v0``.

The seed's dynamic grasping loop, on the CloudGripper's gantry:

1. **Grasp database** (:class:`GraspDatabase`): 5,000 top-down antipodal samples on the object's mesh
   (the grasp task's sampler and its force-closure test), each scored with the grasp task's robust
   Ferrari–Canny metric; the 100 best are kept, in the object's own frame.
2. **Prediction**: every observation updates the predictor (the Kalman filter, or a trained MLP or
   LSTM); each step asks it where the object will be when the command takes effect.
3. **Filtering and choice** (:meth:`DynamicGrasp.choose`): the database's grasps at the predicted
   pose (it holds only grasps whose pads clear the plate), kept where the gantry reaches them (inside
   its travel) and the open jaws clear the walls and the obstacles at the predicted poses over the next
   0.6 s (:data:`LOOK_S`);
   ranked by quality, by closing across the motion (a jaw ahead of the object would be run into),
   by the turn and travel the gantry needs, and by staying with the grasp already chosen (the
   seed's trajectory seeding).
4. **Motion**: over the grasp at a hover height, following it; down once aligned (and once the
   predictor has seen a second of the track); close while moving with the object; lift. The carrier
   lets the object go when both jaws hold it. A network predictor's full history is waited for (2 s);
   the Kalman filter's first :data:`MIN_OBSERVATIONS`.

:func:`dynamic_trials` runs seeded trials per path kind and predictor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripflow.datasets.grasp.objects import KINDS as OBJECT_KINDS

__all__ = ["DB_KEEP", "DB_SAMPLES", "DynamicGrasp", "GraspDatabase", "TrialResult", "dynamic_trials",
           "make_predictor"]

DB_SAMPLES = 5000  # the seed's stable grasps sampled per object
DB_KEEP = 100  # ... of which the most reliable are kept
MIN_OBSERVATIONS = 6  # what a predictor without a history (the Kalman filter) sees before the jaws go down
HOVER_M = 0.03  # the jaws' bottom this far above the grasp while following it
POSITION_TOL_M = 0.003
TURN_TOL_RAD = 0.06
CLOSE_STEPS = 4
LIFT_TO_M = 0.2
LIFT_RAMP = 0.25
LOWEST_BOTTOM_M = 0.003
CLEAR_M = 0.003  # the open jaws' margin from walls and obstacles
LOOK_S = (0.0, 0.3, 0.6)  # the predicted poses the open jaws must clear the obstacles at
W_ACROSS, W_TURN, W_TRAVEL_M, W_STAY = 0.5, 0.3, 0.05, 0.5
W_CENTRE_PER_M = 200.0  # the ranking's penalty per metre between a grasp's centre and the object's centre of mass


def _wrap_half(a):
    """An angle of a parallel grasp's axis (a half turn is the same grasp) into [-π/2, π/2)."""
    return (np.asarray(a) + math.pi / 2) % math.pi - math.pi / 2


@dataclass(frozen=True)
class GraspDatabase:
    """An object's best top-down grasps in its own frame (its base at the origin at rest; heights above the plate).

    Attributes
    ----------
    centre_m : (N, 3) float64
        Each grasp's centre: x, y from the object's base at rest, z above the plate.
    yaw_rad : (N,) float64
        The jaws' closing axis at rest, in [-π/2, π/2).
    width_m, quality : (N,) float64
        The contacts' distance and the robust Ferrari–Canny quality, best first.
    sampled, force_closure : int
        Surface samples drawn, and how many passed the sampler's checks.
    """

    centre_m: np.ndarray
    yaw_rad: np.ndarray
    width_m: np.ndarray
    quality: np.ndarray
    sampled: int
    force_closure: int

    def __len__(self) -> int:
        return len(self.yaw_rad)

    @classmethod
    def build(cls, mesh, base_m, gripper, rng: np.random.Generator, *, samples: int = DB_SAMPLES,
              keep: int = DB_KEEP) -> "GraspDatabase":
        """Sample ``samples`` top-down antipodal grasps on ``mesh`` (the object at rest, in the world) and keep the
        ``keep`` of highest robust Ferrari–Canny quality that the jaws reach above the plate."""
        from gripflow.labelers.grasp.robust import GraspNoise, robust_ferrari_canny
        from gripflow.labelers.grasp.sampling import antipodal_grasps, jaw_collision

        base = np.asarray(base_m, np.float64)
        grasps, _ = antipodal_grasps(mesh, gripper, samples, rng, top_down=True)
        none = np.zeros((0, 3))
        grasps = [g for g in grasps if not jaw_collision(g, gripper, none)]
        noise = GraspNoise(samples=10)
        q = np.array([robust_ferrari_canny(mesh, g, gripper, rng, com_m=base, noise=noise) for g in grasps])
        order = np.argsort(-q, kind="stable")[:keep] if len(q) else np.zeros(0, np.int64)
        centres = np.array([grasps[i].centre_m - [base[0], base[1], 0.0] for i in order]).reshape(-1, 3)
        yaws = _wrap_half(np.array([math.atan2(grasps[i].axis[1], grasps[i].axis[0]) for i in order]))
        return cls(centres, np.asarray(yaws, np.float64).reshape(-1),
                   np.array([grasps[i].width_m for i in order]).reshape(-1), q[order].reshape(-1), samples,
                   len(grasps))

    def at(self, pose) -> tuple[np.ndarray, np.ndarray]:
        """(centres (N, 3) m, yaws (N,) rad) with the object at ``pose`` (x, y, dψ)."""
        x, y, dpsi = (float(v) for v in pose)
        c, s = math.cos(dpsi), math.sin(dpsi)
        xy = self.centre_m[:, :2] @ np.array([[c, s], [-s, c]]) + [x, y]
        return np.concatenate([xy, self.centre_m[:, 2:]], axis=1), _wrap_half(self.yaw_rad + dpsi)


def object_mesh(env):
    """The scene's object's mesh in the world, as it rests now (the grasp task's meshes)."""
    from gripflow.labelers.grasp.scene import scene_meshes

    obj = env.scene.objects[0]
    sim = {"objects/pose_m": env.scene.poses()[:1], "objects/kind": np.array([OBJECT_KINDS[obj.kind]]),
           "objects/dims_m": np.array([obj.dims_m]), "objects/urdf": np.array([obj.urdf])}
    meshes, reasons = scene_meshes(sim)
    if meshes[0] is None:
        raise ValueError(reasons[0])
    return meshes[0]


def gripper_of(card):
    """The grasp task's sampler's gripper for the card's jaws."""
    from gripflow.labelers.grasp.sampling import Gripper

    g = card.grasps
    return Gripper(max_width_m=g.max_width_m, finger_thickness_m=g.finger_thickness_m,
                   finger_width_m=g.finger_width_m, mu=g.mu)


def make_predictor(name: str, checkpoint: str | None = None):
    """The predictor ``name`` ("kalman", "mlp", "lstm"): from a `gripflow train pose` run where ``checkpoint`` names
    one (the Kalman filter as that run tuned it), else the default Kalman filter."""
    from gripflow.models.moving.train import make_run_predictor

    return make_run_predictor(name, checkpoint)


class DynamicGrasp:
    """The dynamic grasping controller (see the module's docstring): ``reset(env, obs, info)``, then ``act(obs, info)``
    each step. ``prediction`` and ``grasp`` hold its latest predicted pose and chosen grasp (x, y, z, yaw, width)."""

    def __init__(self, predictor, rng: np.random.Generator, *, samples: int = DB_SAMPLES, keep: int = DB_KEEP,
                 cache: dict | None = None):
        self.predictor, self.rng = predictor, rng
        self.samples, self.keep = samples, keep
        self.cache = cache  # object key -> GraspDatabase, shared across trials of the same scenes
        self.prediction = np.full(3, np.nan)
        self.grasp = np.full(5, np.nan)

    # -- the episode -----------------------------------------------------------------------------
    def reset(self, env, obs, info) -> None:
        self.env = env
        self.predictor.reset()
        self.observations = 0
        self.phase, self.choice, self.closed_for, self.lifted_for = "follow", None, 0, 0
        self.db = self._database(env)
        half_open = env._half_open + env.card.grasps.finger_thickness_m / 2
        self._jaw_reach_m = half_open  # the open jaws' outer faces from the grasp centre, along the axis
        self._update(obs)

    def _database(self, env) -> GraspDatabase:
        obj = env.scene.objects[0]
        pose = env.scene.poses()[0]
        key = (obj, tuple(np.round(pose[2:], 4)))  # the same object resting the same way: the same grasps
        if self.cache is not None and key in self.cache:
            return self.cache[key]
        db = GraspDatabase.build(object_mesh(env), pose[:3], gripper_of(env.card), self.rng, samples=self.samples,
                                 keep=self.keep)
        if self.cache is not None:
            self.cache[key] = db
        return db

    def _update(self, obs) -> None:
        if obs["observed"][0] > 0:
            t = self.env.steps * self.env.step_s - float(obs["object_age_s"][0])
            self.predictor.update(t, obs["object_pose"])
            self.observations += 1

    # -- choosing --------------------------------------------------------------------------------
    def choose(self, t_s: float) -> int | None:
        """The index of the best reachable, collision-free grasp of the database with the object where the predictor
        puts it at ``t_s``, or None."""
        env, db = self.env, self.db
        if len(db) == 0:
            return None
        poses = self.predictor.predict(t_s + np.asarray(LOOK_S))
        centres, yaws = db.at(poses[0])
        ok = np.ones(len(db), bool)
        lo, hi = env.bounds
        ok &= np.all((centres[:, :2] >= lo[:2]) & (centres[:, :2] <= hi[:2]), axis=1)
        for pose in poses:
            c, y = db.at(pose)
            ok &= self._jaws_clear(c, y)
        if not ok.any():
            return None
        heading = poses[-1, :2] - poses[0, :2]
        across = (np.abs(np.sin(yaws - math.atan2(heading[1], heading[0]))) if np.hypot(*heading) > 1e-3
                  else np.ones(len(db)))
        turn = np.abs(_wrap_half(yaws - env.yaw))
        travel = np.hypot(*(centres[:, :2] - env.centre[:2]).T)
        off_centre = np.hypot(*db.centre_m[:, :2].T)  # from the object's centre of mass: the torque a slip needs
        score = (db.quality / max(db.quality.max(), 1e-12) + W_ACROSS * across - W_TURN * turn
                 - travel / W_TRAVEL_M * 0.1 - W_CENTRE_PER_M * off_centre)
        if self.choice is not None:
            score[self.choice] += W_STAY
        score[~ok] = -np.inf
        return int(np.argmax(score))

    def _jaws_clear(self, centres: np.ndarray, yaws: np.ndarray) -> np.ndarray:
        """(N,) whether the open jaws at each grasp stay inside the walls and clear of the obstacles."""
        env = self.env
        g = env.card.grasps
        axis = np.stack([np.cos(yaws), np.sin(yaws)], axis=1)
        across = np.stack([-axis[:, 1], axis[:, 0]], axis=1)
        ws = env.card.workspace
        lo = np.array([ws.enclosure_x_m[0], ws.enclosure_y_m[0]]) + CLEAR_M
        hi = np.array([ws.enclosure_x_m[1], ws.enclosure_y_m[1]]) - CLEAR_M
        ok = np.ones(len(yaws), bool)
        half_obstacle = env.motion.obstacle_size_m / 2 + CLEAR_M
        for side in (-1.0, 1.0):
            jaw = centres[:, :2] + side * (self._jaw_reach_m - g.finger_thickness_m / 2) * axis
            for du in (-g.finger_thickness_m / 2, g.finger_thickness_m / 2):
                for dv in (-g.finger_width_m / 2, g.finger_width_m / 2):
                    corner = jaw + du * axis + dv * across
                    ok &= np.all((corner >= lo) & (corner <= hi), axis=1)
            for ob in env.obstacles_m:
                # the jaw's rectangle against the obstacle's square (grown by the margin): separated along one of the
                # rectangle's axes or the square's
                rel = ob - jaw
                r_u = np.abs(np.einsum("nk,nk->n", rel, axis))
                r_v = np.abs(np.einsum("nk,nk->n", rel, across))
                proj = half_obstacle * (np.abs(axis).sum(axis=1))  # the square's half extent along the jaw's axis
                proj_v = half_obstacle * (np.abs(across).sum(axis=1))
                apart = (r_u > g.finger_thickness_m / 2 + proj) | (r_v > g.finger_width_m / 2 + proj_v)
                ex = np.abs(rel[:, 0]) > half_obstacle + 0.5 * (np.abs(axis[:, 0]) * g.finger_thickness_m
                                                                + np.abs(across[:, 0]) * g.finger_width_m)
                ey = np.abs(rel[:, 1]) > half_obstacle + 0.5 * (np.abs(axis[:, 1]) * g.finger_thickness_m
                                                                + np.abs(across[:, 1]) * g.finger_width_m)
                ok &= apart | ex | ey
        return ok

    # -- acting ----------------------------------------------------------------------------------
    def act(self, obs, info) -> np.ndarray:
        env = self.env
        if env.steps > 0:
            self._update(obs)
        state = np.asarray(obs["state"], np.float64)
        here = state[:3]
        t_next = (env.steps + 1) * env.step_s  # where the object will be when this step's command has moved the jaws
        grip, speed = -1.0, 1.0
        if self.phase in ("follow", "down") or self.choice is None:
            if self.phase == "follow" or self.choice is None:
                self.choice = self.choose(t_next)
        pose = self.predictor.predict(t_next)
        self.prediction = np.asarray(pose, np.float64)
        if self.choice is None:  # nothing reachable yet: wait above the plate's middle, open
            self.grasp = np.full(5, np.nan)
            goal = np.array([*env.plate_centre_m, 0.1])
            step = np.clip((goal - env.centre) / env.max_step_m, -1.0, 1.0)
            return np.array([*step, 0.0, -1.0], np.float32)
        centres, yaws = self.db.at(pose)
        centre, yaw = centres[self.choice], float(yaws[self.choice])
        bottom = max(centre[2] - 0.008, LOWEST_BOTTOM_M)
        self.grasp = np.array([centre[0], centre[1], bottom, yaw, self.db.width_m[self.choice]])
        turn = float(_wrap_half(yaw - env.yaw))
        if self.phase == "follow":
            goal = np.array([centre[0], centre[1], bottom + HOVER_M])
            aligned = np.hypot(*(env.centre[:2] - goal[:2])) < POSITION_TOL_M and abs(turn) < TURN_TOL_RAD
            if aligned and abs(env.centre[2] - goal[2]) < 0.01 and \
                    self.observations >= getattr(self.predictor, "history", MIN_OBSERVATIONS):
                self.phase = "down"
        if self.phase == "down":
            goal = np.array([centre[0], centre[1], bottom])
            if abs(env.centre[2] - bottom) < 1e-4 and here[2] < bottom + 0.004:
                self.phase = "close"
        if self.phase == "close":
            goal, grip = np.array([centre[0], centre[1], bottom]), 1.0
            self.closed_for += 1
            if self.closed_for > CLOSE_STEPS:
                self.phase = "lift"
                self._lift_xy = env.centre[:2].copy()
        if self.phase == "lift":
            goal, grip, turn = np.array([*self._lift_xy, LIFT_TO_M]), 1.0, 0.0
            self.lifted_for += 1
            speed = min(1.0, LIFT_RAMP * self.lifted_for)
        step = np.clip((goal - env.centre) / env.max_step_m, -speed, speed)
        return np.array([*step, np.clip(turn / env.max_turn_rad, -1.0, 1.0), grip], np.float32)


@dataclass(frozen=True)
class TrialResult:
    """Dynamic grasping trials of one predictor on one path kind."""

    kind: str
    predictor: str
    trials: int
    successes: int
    mean_time_s: float  # of the successful trials: from the start to the lift's end

    @property
    def success_rate(self) -> float:
        return self.successes / max(self.trials, 1)


def dynamic_trials(card, predictor, kind: str, *, trials: int = 100, seed: int = 0, cache: dict | None = None,
                   progress=None) -> TrialResult:
    """Run ``trials`` seeded trials of the controller with ``predictor`` (a name for :func:`make_predictor`, or a
    predictor) on ``kind`` paths of ``card``; trial i's scene and path are the same for every predictor."""
    from gripflow.envs.moving import MovingGraspEnv

    pred = make_predictor(predictor) if isinstance(predictor, str) else predictor
    env = MovingGraspEnv(card)
    won, times = 0, []
    try:
        for i in range(trials):
            rng = np.random.default_rng([seed, i])
            obs, info = env.reset(seed=int(rng.integers(0, 2**31 - 1)), options={"path": kind})
            ctl = DynamicGrasp(pred, np.random.default_rng([seed, i, 1]), cache=cache)
            ctl.reset(env, obs, info)
            while True:
                obs, _r, terminated, truncated, info = env.step(ctl.act(obs, info))
                if terminated or truncated:
                    break
            if info["success"]:
                won += 1
                times.append(info["t_s"])
            if progress is not None:
                progress(1)
    finally:
        env.close()
    return TrialResult(kind, getattr(pred, "name", str(predictor)), trials, won,
                       float(np.mean(times)) if times else float("nan"))
