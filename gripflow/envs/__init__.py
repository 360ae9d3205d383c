"""Gymnasium environments over gripflow's workcells (importing this package registers them).

- ``gripflow/GraspCloudGripper-v0``: grasping novel objects as an episodic MDP with the CloudGripper's
  x, y, z, rotation and claw (:mod:`.grasp`).
- ``gripflow/MovingGraspCloudGripper-v0``: the same cell with one object carried along a path it does not
  announce, seen at 5 Hz with noise and latency (:mod:`.moving`; its controller :mod:`.dynamic`).
"""

import gymnasium

from gripflow.envs.grasp import FrameStack, GraspEnv
from gripflow.envs.moving import MovingGraspEnv

__all__ = ["FrameStack", "GraspEnv", "MovingGraspEnv"]

if "gripflow/GraspCloudGripper-v0" not in gymnasium.registry:
    gymnasium.register(id="gripflow/GraspCloudGripper-v0", entry_point="gripflow.envs.grasp:GraspEnv")
if "gripflow/MovingGraspCloudGripper-v0" not in gymnasium.registry:
    gymnasium.register(id="gripflow/MovingGraspCloudGripper-v0", entry_point="gripflow.envs.moving:MovingGraspEnv")
