"""The grasp dataset's features, written down once: one row per sampled grasp, Dex-Net 2.0's datapoint.

A scene (one episode, one frame) gives as many rows as grasps were sampled on it; each
row repeats the scene's base image (LeRobot gives every row a video frame, and identical
frames cost almost nothing to store). Depth is in metres, positions in the plate's frame
(m), the grasp axis a unit vector from jaw 1 to jaw 2, horizontal (top-down grasps).

=================================  ======  ========  ===============================================
feature                            dtype   shape     meaning (units)
=================================  ======  ========  ===============================================
``observation.images.base``        video   (H,W,3)   the base camera (the scene's one frame, repeated)
``observation.depth.crop``         float32 (1024,)   Dex-Net's crop: 96 x 96 px about the grasp centre,
                                                     its axis along image x, resized to 32 x 32, row-major
                                                     (m from the depth camera)
``observation.depth.intrinsics``   float32 (4,)      fx, fy, cx, cy of the depth camera (px)
``observation.depth.pose``         float32 (7,)      its position (m) and orientation (w, x, y, z)
``label.grasp.hand_pose``          float32 (7,)      Dex-Net's: row, column (px), depth (m), angle (rad),
                                                     row - cy, column - cx, jaw width (px)
``label.grasp.pose``               float32 (7,)      the grasp centre x, y, z (m), axis (unit), width (m)
``label.grasp.contacts``           float32 (12,)     both jaws' contacts (m) and inward normals
``label.grasp.force_closure``      bool    (1,)      Nguyen's two-contact test
``label.grasp.ferrari_canny``      float32 (1,)      Ferrari–Canny L1, soft fingers, torques x 1000/m
``label.grasp.robust_ferrari_canny`` float32 (1,)    its mean over Dex-Net's pose and friction noise
``label.grasp.max_force_n``        float32 (1,)      the SOCP's smallest largest contact force that holds
                                                     the object against gravity (N); NaN: infeasible
``label.grasp.collision_free``     bool    (1,)      the open jaws reach the grasp without hitting
                                                     the table or another object
``label.grasp.object``             int64   (2,)      the object's index in the scene, and its identity
                                                     (the ``random_urdfs`` number, or 1000 + primitive
                                                     kind): the object-wise split's key
``label.ok``                       bool    (1,)      the crop lies inside the depth image
=================================  ======  ========  ===============================================
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gripflow.datasets.schema import OK, VIDEO

if TYPE_CHECKING:
    from gripflow.datasets.lerobot import Feature

__all__ = ["CLOSURE", "COLLISION_FREE", "CONTACTS", "CROP", "CROP_PX", "FERRARI_CANNY", "HAND_POSE", "INTRINSICS",
           "MAX_FORCE", "METRICS", "OBJECT", "OK", "POSE", "PRIMITIVE_ID_BASE", "REQUIRED", "ROBUST",
           "SENSOR_POSE", "VIDEO", "grasp_features"]

CROP = "observation.depth.crop"
INTRINSICS = "observation.depth.intrinsics"
SENSOR_POSE = "observation.depth.pose"
HAND_POSE = "label.grasp.hand_pose"
POSE = "label.grasp.pose"
CONTACTS = "label.grasp.contacts"
CLOSURE = "label.grasp.force_closure"
FERRARI_CANNY = "label.grasp.ferrari_canny"
ROBUST = "label.grasp.robust_ferrari_canny"
MAX_FORCE = "label.grasp.max_force_n"
COLLISION_FREE = "label.grasp.collision_free"
OBJECT = "label.grasp.object"

CROP_PX = 32
#: Primitive objects' identity in ``label.grasp.object``: this plus their kind (0 box, 1 cylinder, 2 sphere).
PRIMITIVE_ID_BASE = 1000
#: The quality metrics, as Dex-Net's tensor fields name them.
METRICS = {ROBUST: "robust_ferrari_canny", FERRARI_CANNY: "ferrari_canny", CLOSURE: "force_closure"}
#: What the Dex-Net export and the grasp loaders need: a dataset without them is not a grasp dataset.
REQUIRED = (CROP, INTRINSICS, SENSOR_POSE, HAND_POSE, POSE, CLOSURE, FERRARI_CANNY, ROBUST, COLLISION_FREE, OBJECT)


def grasp_features(height_px: int, width_px: int) -> dict[str, Feature]:
    """The features of a labelled grasp dataset whose base camera is ``height_px`` x ``width_px``.

    Examples
    --------
    >>> f = grasp_features(480, 640)
    >>> f[CROP].shape, f[HAND_POSE].names[:2]
    ((1024,), ('row_px', 'column_px'))
    """
    from gripflow.datasets.lerobot import Feature  # the writer's type; the names above stay light to import

    f32 = "float32"
    return {
        VIDEO: Feature("video", (height_px, width_px, 3), ("height", "width", "channels")),
        CROP: Feature(f32, (CROP_PX * CROP_PX,), None),
        INTRINSICS: Feature(f32, (4,), ("fx_px", "fy_px", "cx_px", "cy_px")),
        SENSOR_POSE: Feature(f32, (7,), ("x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")),
        HAND_POSE: Feature(f32, (7,), ("row_px", "column_px", "depth_m", "angle_rad", "row_from_cy_px",
                                       "column_from_cx_px", "width_px")),
        POSE: Feature(f32, (7,), ("x_m", "y_m", "z_m", "axis_x", "axis_y", "axis_z", "width_m")),
        CONTACTS: Feature(f32, (12,), tuple(f"{w}{j}_{a}" for w in ("p", "n") for j in (1, 2) for a in "xyz")),
        CLOSURE: Feature("bool", (1,), ("force_closure",)),
        FERRARI_CANNY: Feature(f32, (1,), ("ferrari_canny",)),
        ROBUST: Feature(f32, (1,), ("robust_ferrari_canny",)),
        MAX_FORCE: Feature(f32, (1,), ("max_force_n",)),
        COLLISION_FREE: Feature("bool", (1,), ("collision_free",)),
        OBJECT: Feature("int64", (2,), ("in_scene", "object_id")),
        OK: Feature("bool", (1,), ("ok",)),
    }
