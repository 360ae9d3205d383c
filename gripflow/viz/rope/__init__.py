"""The rope task's view layer (:mod:`.view`: nodes, truth, grasped node, rope length, GraphDLO's predictions)
and its report (:mod:`.stats`: rope length per rope, episode lengths, flags, node error)."""

VIEW = "gripflow.viz.rope.view:RopeView"
STATS = "gripflow.viz.rope.stats"
