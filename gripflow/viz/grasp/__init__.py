"""The grasp task's view layer (:mod:`.view`): scenes' objects, trials' jaws and outcome, a dataset's grasps
coloured by quality, and a GQ-CNN run's plan; its report (:mod:`.stats`)."""

VIEW = "gripflow.viz.grasp.view:GraspView"
STATS = "gripflow.viz.grasp.stats"
