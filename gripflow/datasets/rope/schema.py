"""The rope dataset's features, written down once: names, dtypes, shapes and units.

The features every task shares (video, state, action, waypoint, ok) are
:mod:`gripflow.datasets.schema`'s, named here again for the rope's readers. Every
stage that writes or reads a labelled rope dataset (the labeller, the
GraphDLO loader, the viewer, the reports, the benchmarks) takes the names from
here. Plate coordinates are normalised to [0, 1] over the enclosure (the
dataset's ``meta/gripflow.json`` records the enclosure in metres); θ is
normalised to [0, 1) over π; z is the CloudGripper platform's ``z_norm`` (0 on the plate, 1 at
the gripper's lift height); pixels are the base camera's. Datasets written before the action
had z hold (3,) actions; every reader takes both.

=================================  ======  =========  ==========================================
feature                            dtype   shape      meaning (units)
=================================  ======  =========  ==========================================
``observation.images.base``        video   (H, W, 3)  the base camera, AV1
``observation.state``              float32 (4,)       gripper x, y, θ (normalised), opening (0-1)
``observation.rope.nodes``         float32 (2N,)      labelled nodes from the taped tip (normalised)
``observation.rope.nodes_px``      float32 (2N,)      the same nodes in pixels, NaN when unlabelled
``observation.rope.grasp_node``    int64   (1,)       the node the closed gripper holds, or -1
``action``                         float32 (4,)       the commanded next pose x, y, θ (normalised), z (0-1)
``command.waypoint``               float32 (3,)       the current waypoint x, y, θ (normalised)
``label.ok``                       bool    (1,)       the label passed every check
``label.length_px``                float32 (1,)       the labelled rope's length (pixels)
``label.extrapolated_nodes``       int64   (1,)       nodes mapped past the calibrated region
``sim.rope.nodes``                 float32 (2N,)      simulator truth (normalised), simulated data only
``sim.rope.nodes_px``              float32 (2N,)      simulator truth (pixels), simulated data only
=================================  ======  =========  ==========================================
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gripflow.datasets.schema import ACTION, OK, STATE, VIDEO, WAYPOINT

if TYPE_CHECKING:
    from gripflow.datasets.lerobot import Feature

__all__ = ["ACTION", "EXTRAPOLATED", "GRASP_NODE", "LENGTH_PX", "NODES", "NODES_PX", "OK", "SIM_NODES",
           "SIM_NODES_PX", "STATE", "VIDEO", "WAYPOINT", "rope_features"]

NODES = "observation.rope.nodes"
NODES_PX = "observation.rope.nodes_px"
GRASP_NODE = "observation.rope.grasp_node"
LENGTH_PX = "label.length_px"
EXTRAPOLATED = "label.extrapolated_nodes"
SIM_NODES = "sim.rope.nodes"
SIM_NODES_PX = "sim.rope.nodes_px"


def rope_features(n_nodes: int, height_px: int, width_px: int, *, with_sim: bool) -> dict[str, Feature]:
    """The features of a labelled rope dataset of ``n_nodes`` nodes per frame.

    Examples
    --------
    >>> f = rope_features(16, 480, 640, with_sim=False)
    >>> f[NODES].shape, f[VIDEO].shape, SIM_NODES in f
    ((32,), (480, 640, 3), False)
    """
    from gripflow.datasets.lerobot import Feature  # the writer's type; the names above stay light to import

    xy = tuple(f"{a}{i}" for i in range(n_nodes) for a in ("x", "y"))
    feats = {
        VIDEO: Feature("video", (height_px, width_px, 3), ("height", "width", "channels")),
        STATE: Feature("float32", (4,), ("x", "y", "theta", "opening")),
        NODES: Feature("float32", (2 * n_nodes,), xy),
        NODES_PX: Feature("float32", (2 * n_nodes,), xy),
        GRASP_NODE: Feature("int64", (1,), ("node",)),
        ACTION: Feature("float32", (4,), ("x", "y", "theta", "z")),
        WAYPOINT: Feature("float32", (3,), ("x", "y", "theta")),
        OK: Feature("bool", (1,), ("ok",)),
        LENGTH_PX: Feature("float32", (1,), ("length_px",)),
        EXTRAPOLATED: Feature("int64", (1,), ("nodes",)),
    }
    if with_sim:
        feats[SIM_NODES] = Feature("float32", (2 * n_nodes,), xy)
        feats[SIM_NODES_PX] = Feature("float32", (2 * n_nodes,), xy)
    return feats
