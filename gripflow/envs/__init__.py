"""Gymnasium environments over gripflow's workcells (importing this package registers them).

- ``gripflow/GraspCloudGripper-v0``: grasping novel objects as an episodic MDP with the CloudGripper's
  x, y, z, rotation and claw (:mod:`.grasp`).
"""

import gymnasium

from gripflow.envs.grasp import FrameStack, GraspEnv

__all__ = ["FrameStack", "GraspEnv"]

if "gripflow/GraspCloudGripper-v0" not in gymnasium.registry:
    gymnasium.register(id="gripflow/GraspCloudGripper-v0", entry_point="gripflow.envs.grasp:GraspEnv")
