"""The RL task's workcell: the grasping environment driven by the card's policy, one step a frame. It lives
beside the environment it records (:mod:`gripflow.envs.record`), which stands on the collectors."""

WORKCELL = "gripflow.envs.record:PolicyWorkcell"
