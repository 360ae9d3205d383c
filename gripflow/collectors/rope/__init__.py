"""The rope workcell: a CloudGripper cell grasping and pushing one rope.

Its story: the rope's shape (:mod:`.shape`), its physics in the shared cell
(:mod:`.sim`), how it is drawn (:mod:`.draw`) and the episode that ties them
together (:mod:`.workcell`, the task's :data:`WORKCELL`).
"""

WORKCELL = "gripflow.collectors.rope.workcell:RopeWorkcell"
