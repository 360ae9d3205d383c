"""The moving-object task's labeller: a recorded episode's steps become LeRobot rows holding what the observer saw
(noisy, 5 Hz) beside the truth and the path (episode), as ``gripflow label`` runs it (labeller). The
simulator's record is the label, so no calibration is needed."""

LABELLER = "gripflow.labelers.moving.labeller:MovingLabeller"
