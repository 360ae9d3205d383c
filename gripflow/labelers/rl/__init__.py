"""The RL task's labeller: a recorded episode's steps become LeRobot rows with ``next.reward``, ``next.done``
and ``next.success`` (episode), as ``gripflow label`` runs it (labeller). The truth the environment
recorded is the label: nothing is estimated, so no calibration is needed."""

LABELLER = "gripflow.labelers.rl.labeller:RLLabeller"
