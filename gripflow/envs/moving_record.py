"""Recording moving-object episodes: the moving-object task's workcell, one episode per MCAP file.

``gripflow collect`` on a ``moving`` card carries the scene's object along a path of the card's
``[motion]`` (episode i takes ``paths[i % len(paths)]``) in ``gripflow/MovingGraspCloudGripper-v0``,
and records every 40 ms step with the same writer as every other cell: the base camera's image
(the object's, the obstacles' and the jaws' outlines from under the plate), the jaws' state and
command, and on ``/sim/`` the truth beside what the observer saw:

========================  ========  =====================================================
``moving/state``          (7,)      the jaws' state (:class:`~.grasp.GraspEnv`)
``moving/observed_pose``  (3,)      the last observation: x, y (m), dψ (rad)
``moving/observed``       (1,)      1 where a new observation arrived at this step
``moving/age_s``          (1,)      how old the last observation is (s)
``moving/true_pose``      (4,)      the truth: x, y, z (m), dψ (rad, unwrapped)
``moving/path``           (10,)     the path (:meth:`~gripflow.datasets.moving.paths.MovingPath.to_array`)
``moving/obstacles``      (n, 2)    the obstacles' centres (m), n = 0 but beside an obstacles path
``moving/carried``        (1,)      the object is still on its carrier
``moving/action``         (5,)      the controller's action (zeros while parked)
``moving/predicted``      (3,)      the controller's predicted pose for its grasp (NaN: none)
``moving/grasp``          (5,)      the controller's chosen grasp x, y, z, yaw, width (NaN: none)
``moving/success``        (1,)      the object has been lifted 12.5 cm by this step's action
``objects/pose_m``        (1, 7)    the object's true pose (position, quaternion x, y, z, w)
========================  ========  =====================================================

``[motion].controller = "none"`` parks the jaws 10 cm above the plate's middle; ``"dynamic"`` runs
the dynamic grasping controller (:mod:`.dynamic`) with the card's predictor. The card's seed and
the episode index fix the scene, the path, the noise and so every byte.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from gripflow.collectors.imaging import Renderer, sample_appearance
from gripflow.collectors.workcell import SimFrame, Workcell, episode_rng
from gripflow.datasets.frames import GripperCommand
from gripflow.envs.moving import MovingGraspEnv
from gripflow.envs.record import _gripper_state, _theta, outlines_frame

__all__ = ["MovingWorkcell", "Parked"]

NAN5 = np.full(5, np.nan)


class Parked:
    """The controller that does nothing: the jaws stay where the reset put them."""

    prediction = np.full(3, np.nan)
    grasp = NAN5

    def reset(self, env, obs, info) -> None:
        pass

    def act(self, obs, info) -> np.ndarray:
        return np.zeros(5, np.float32)


def make_controller(card, rng: np.random.Generator):
    """The card's ``[motion].controller`` with its predictor."""
    m = card.motion
    if m.controller == "none":
        return Parked()
    from gripflow.envs.dynamic import DynamicGrasp, make_predictor

    return DynamicGrasp(make_predictor(m.predictor, m.checkpoint or None), rng)


class MovingWorkcell(Workcell):
    """Carries the object along its path, the card's controller acting, and yields one frame per step."""

    name = "moving"

    def __init__(self, card, seed: int, episode_index: int):
        super().__init__(card, seed, episode_index)
        self.cameras.pop("depth", None)  # the observer reports poses; no depth frames are recorded
        self.env = MovingGraspEnv(card, split=None)
        self.kind = card.motion.paths[episode_index % len(card.motion.paths)]
        self.env_seed = int(episode_rng(seed, episode_index, 0).integers(0, 2**31 - 1))
        self.controller = make_controller(card, episode_rng(seed, episode_index, 1))
        look_rng = episode_rng(seed, episode_index, 2)
        look = sample_appearance(card, look_rng, {"object": card.grasp_objects.color_rgb,
                                                  "jaws": card.gripper.color_rgb, "obstacles": (60, 60, 200)})
        self.renderer = Renderer(self.camera, card, look, look_rng)

    def frames(self) -> Iterator[SimFrame]:
        env = self.env
        t0 = time.perf_counter()
        obs, info = env.reset(seed=self.env_seed, options={"path": self.kind})
        self.controller.reset(env, obs, info)
        path = env.path.to_array()
        obstacles = env.obstacles_m.reshape(-1, 2).astype(np.float64)
        t0 = self._clock("physics", t0)
        while True:
            image = self._base_image(env.steps)
            t0 = self._clock("render", t0)
            state = obs["state"]
            truth = info["true_pose"]
            action = np.asarray(self.controller.act(obs, info), np.float32)
            sim = {"moving/state": state.astype(np.float64),
                   "moving/observed_pose": obs["object_pose"].astype(np.float64),
                   "moving/observed": obs["observed"].astype(np.float64),
                   "moving/age_s": obs["object_age_s"].astype(np.float64),
                   "moving/true_pose": np.asarray(truth, np.float64), "moving/path": path,
                   "moving/obstacles": obstacles, "moving/carried": np.array([float(info["carried"])]),
                   "moving/action": action.astype(np.float64),
                   "moving/predicted": np.asarray(self.controller.prediction, np.float64).reshape(3),
                   "moving/grasp": np.asarray(self.controller.grasp, np.float64).reshape(5),
                   "objects/pose_m": env.scene.poses()}
            gripper = _gripper_state(state, env)
            next_obs, _reward, terminated, truncated, next_info = env.step(action)
            sim["moving/success"] = np.array([float(next_info["success"])])  # what followed the action
            t0 = self._clock("physics", t0)
            command = GripperCommand(float(env.centre[0]), float(env.centre[1]), float(env.centre[2]),
                                     _theta(env.yaw), 0.0 if env.closed else 1.0, env.steps - 1,
                                     "grasp" if env.closed else "approach")
            yield SimFrame(image, gripper, command, sim)
            if terminated or truncated:
                return
            obs, info = next_obs, next_info

    def _base_image(self, index: int) -> np.ndarray:
        """The base camera's frame: the object's, the obstacles' and the jaws' outlines from under the plate."""
        env = self.env
        return outlines_frame(self.renderer, env.scene.cid, self.camera, index,
                              ((env.obstacle_bodies, "obstacles"), (env.scene.bodies, "object"),
                               (env.jaws.bodies, "jaws")))

    def close(self) -> None:
        self.env.close()
