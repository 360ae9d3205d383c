"""Recording the grasping environment: the RL task's workcell, one policy-driven episode per MCAP file.

``gripflow collect`` on an ``rl`` card runs the card's policy (``[rl].policy``: random, scripted or
a checkpoint, :mod:`.policies`) in ``gripflow/GraspCloudGripper-v0`` and records every step with the
same writer as every other cell. Frame t is what the policy saw and did at step t, as LeRobot's
rows are: the base camera's image (the objects' and the jaws' outlines seen from under the plate),
the overhead depth observation (16-bit mm on ``/camera/depth/image``, its camera the environment's),
the jaws' state and the commanded pose, and on ``/sim/`` the truth with what followed the action:

=======================  ========  =====================================================
``rl/state``             (7,)      the observation's jaw state (:class:`~.grasp.GraspEnv`)
``rl/objects``           (K, 8)    the observation's objects (:data:`~.grasp.OBJECT_FEATURES`)
``rl/action``            (5,)      the action taken, as the policy gave it (before clipping)
``rl/reward``            (1,)      the reward that followed
``rl/terms``             (6,)      that reward by term (:data:`TERMS`' order)
``rl/terminated``        (1,)      the episode succeeded with this action
``rl/truncated``         (1,)      the step budget ran out with this action
``rl/success``           (1,)      an object was lifted by this step
``rl/collisions``        (1,)      collisions so far
``objects/pose_m``       (K', 7)   every object's true pose (position, quaternion x, y, z, w)
=======================  ========  =====================================================

The card's seed and the episode index fix the scene, the policy's draws and so every byte.

This module is the RL task's ``WORKCELL`` (``gripflow/collectors/rl/``): it lives beside the
environment it records, which sits above the collectors.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np

from gripflow.collectors.imaging import Renderer, sample_appearance
from gripflow.collectors.workcell import SimFrame, Workcell, episode_rng
from gripflow.datasets.frames import GripperCommand, GripperState
from gripflow.datasets.rl.schema import TERM_NAMES
from gripflow.envs.grasp import GraspEnv
from gripflow.envs.policies import make_policy

__all__ = ["PolicyWorkcell", "TERMS", "outlines_frame"]

#: the order of ``rl/terms``
TERMS = TERM_NAMES


class PolicyWorkcell(Workcell):
    """Runs the card's policy in the grasping environment and yields one frame per step."""

    name = "rl"

    def __init__(self, card, seed: int, episode_index: int):
        super().__init__(card, seed, episode_index)
        r = card.rl
        self.env = GraspEnv(card, split=None, image_px=r.image_px, obs_mode="all", max_steps=r.max_steps,
                            max_step_m=r.max_step_m, max_turn_rad=r.max_turn_rad, jaw_friction=r.jaw_friction)
        self.cameras["depth"] = self.env.camera  # the observation's camera, so that the header describes its frames
        self.env_seed = int(episode_rng(seed, episode_index, 0).integers(0, 2**31 - 1))
        self.policy = make_policy(r.policy, episode_rng(seed, episode_index, 1), checkpoint=r.checkpoint or None)
        look_rng = episode_rng(seed, episode_index, 2)
        look = sample_appearance(card, look_rng, {"object": card.grasp_objects.color_rgb,
                                                  "jaws": card.gripper.color_rgb})
        self.renderer = Renderer(self.camera, card, look, look_rng)

    def frames(self) -> Iterator[SimFrame]:
        env = self.env
        t0 = time.perf_counter()
        obs, info = env.reset(seed=self.env_seed)
        self.policy.reset(env, obs)
        t0 = self._clock("physics", t0)
        while True:
            image = self._base_image(env.steps)
            depth_mm = np.clip(np.rint(obs["depth"][..., 0] * 1000.0), 1, 65535).astype(np.uint16)
            state = obs["state"]
            gripper = _gripper_state(state, env)
            t0 = self._clock("render", t0)
            action = np.asarray(self.policy.act(obs), np.float32)
            next_obs, reward, terminated, truncated, info = env.step(action)
            t0 = self._clock("physics", t0)
            command = GripperCommand(float(env.centre[0]), float(env.centre[1]), float(env.centre[2]),
                                     _theta(env.yaw), 0.0 if env.closed else 1.0, env.steps - 1,
                                     "grasp" if env.closed else "approach")
            sim = {"rl/state": state.astype(np.float64), "rl/objects": obs["objects"].astype(np.float64),
                   "rl/action": action.astype(np.float64), "rl/reward": np.array([reward]),
                   "rl/terms": np.array([info["terms"][k] for k in TERMS], np.float64),
                   "rl/terminated": np.array([float(terminated)]), "rl/truncated": np.array([float(truncated)]),
                   "rl/success": np.array([float(info["success"])]),
                   "rl/collisions": np.array([float(info["collisions"])]),
                   "objects/pose_m": self._poses()}
            yield SimFrame(image, gripper, command, sim, images={"depth": depth_mm})
            if terminated or truncated:
                return
            obs = next_obs

    def _poses(self) -> np.ndarray:
        return self.env.scene.poses()

    def _base_image(self, index: int) -> np.ndarray:
        """The base camera's frame: the objects' and the jaws' outlines from under the plate."""
        env = self.env
        return outlines_frame(self.renderer, env.scene.cid, self.camera, index,
                              ((env.scene.bodies, "object"), (env.jaws.bodies, "jaws")))

    def close(self) -> None:
        self.env.close()


def outlines_frame(renderer, cid: int, camera, index: int, groups) -> np.ndarray:
    """A base-camera frame with each group's bodies filled as outlines, in order: ``groups`` holds
    (bodies, the renderer's colour name) pairs."""
    img = renderer.new_frame()
    # an outline the lens cannot map (a body far outside its view, where the distortion runs away) is left out
    reach = 4 * max(camera.width_px, camera.height_px)
    for bodies, colour in groups:
        outlines = [o for o in _outlines_px(cid, bodies, camera) if np.isfinite(o).all() and np.abs(o).max() < reach]
        if outlines:
            renderer.fill_polygons_px(img, outlines, renderer.look.colours_bgr[colour])
    return renderer.finish(img, index)


def _theta(yaw: float) -> float:
    """The gripper's rotation as a CloudGripper's, in [0, π): its fingers close along its y axis, the jaws'
    axis here."""
    return (yaw - math.pi / 2) % math.pi


def _gripper_state(state: np.ndarray, env) -> GripperState:
    x, y, z, s, c, opening, _closed = (float(v) for v in state)
    return GripperState(x, y, z, _theta(math.atan2(s, c)), min(1.0, opening / env.card.grasps.max_width_m))


def _outlines_px(cid: int, bodies, camera) -> list[np.ndarray]:
    import cv2

    from gripflow.collectors.cell import pybullet as p

    out = []
    for b in bodies:
        lo, hi = p.getAABB(b, physicsClientId=cid)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        px = camera.project(corners).astype(np.float32)
        out.append(cv2.convexHull(px).reshape(-1, 2).astype(np.float64))
    return out
