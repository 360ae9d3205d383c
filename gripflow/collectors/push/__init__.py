"""The push workcell: a red object on the plate, pushed by the gripper's closed, lowered fingers.

Its story: the object's body and its distributed support in the shared cell
(:mod:`.sim`), and the episode of pushes drawn like the MIT push grid, with the
object's truth on ``/sim/object`` (:mod:`.workcell`, the task's :data:`WORKCELL`).
"""

WORKCELL = "gripflow.collectors.push.workcell:PushWorkcell"
