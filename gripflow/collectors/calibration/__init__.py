"""The calibration workcell: the gripper carries a red cube through a dense grid (:mod:`.workcell`)."""

WORKCELL = "gripflow.collectors.calibration.workcell:CalibrationWorkcell"
