"""The push task's view layer (:mod:`.view`): the object's true footprint, its pose, the fingers' contact."""

VIEW = "gripflow.viz.push.view:PushView"
