"""The moving-object task's workcell: an object carried along a path in the grasping environment's cell, seen at
5 Hz with noise, one frame a step. It lives beside the environment it records (:mod:`gripflow.envs.moving_record`),
which stands on the collectors."""

WORKCELL = "gripflow.envs.moving_record:MovingWorkcell"
