"""The calibration task's view layer (:mod:`.view`): the cube's true centroid over the image."""

VIEW = "gripflow.viz.calibration.view:CalibrationView"
