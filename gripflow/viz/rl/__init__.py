"""The RL task's view layer (:mod:`.view`): the reward and its terms, the jaws' state and the objects seen."""

VIEW = "gripflow.viz.rl.view:RLView"
