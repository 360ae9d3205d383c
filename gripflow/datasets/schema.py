"""The features every task's LeRobot dataset shares, written down once (each task's schema adds its own).

=================================  ======  =========  ==========================================
feature                            dtype   shape      meaning (units)
=================================  ======  =========  ==========================================
``observation.images.base``        video   (H, W, 3)  the base camera, AV1
``observation.state``              float32 (4,)       gripper x, y, θ (normalised), opening (0-1)
``action``                         float32 (3,)       the commanded next pose x, y, θ (normalised)
``command.waypoint``               float32 (3,)       the current waypoint x, y, θ (normalised)
``label.ok``                       bool    (1,)       the label passed every check
=================================  ======  =========  ==========================================

Plate coordinates are normalised to [0, 1] over the enclosure (the dataset's
``meta/gripflow.json`` records the enclosure in metres); θ is normalised to [0, 1) over π.
"""

from __future__ import annotations

__all__ = ["ACTION", "OK", "STATE", "VIDEO", "WAYPOINT"]

VIDEO = "observation.images.base"
STATE = "observation.state"
ACTION = "action"
WAYPOINT = "command.waypoint"
OK = "label.ok"
