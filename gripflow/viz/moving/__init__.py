"""The moving-object task's view layer (:mod:`.view`): the true and observed paths, the controller's predicted pose
and chosen grasp, the observation error as a series."""

VIEW = "gripflow.viz.moving.view:MovingView"
