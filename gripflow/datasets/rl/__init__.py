"""The RL task's formats: its card section (the policy that drives the grasping environment) and its dataset's
features (LeRobot's conventions for reinforcement learning: ``next.reward``, ``next.done``, ``next.success``)."""
