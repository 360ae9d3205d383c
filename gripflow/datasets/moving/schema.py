"""The moving-object dataset's features, written down once: a row per 40 ms step of an episode.

==================================  ======  =======  ==============================================
feature                             dtype   shape    meaning (units)
==================================  ======  =======  ==============================================
``observation.images.base``         video   (H,W,3)  the base camera, AV1
``observation.state``               float32 (7,)     the jaws' centre x, y, z (m), sin φ, cos φ,
                                                     opening (m), closed (0/1)
``observation.object_pose``         float32 (3,)     the last observed x, y (m) and turn dψ (rad,
                                                     from the rest pose, unwrapped): noisy, 5 Hz,
                                                     held between observations
``observation.object_observed``     bool    (1,)     a new observation arrived at this step
``observation.object_age_s``        float32 (1,)     how old the last observation is (s)
``action``                          float32 (5,)     dx, dy, dz, dφ, grip in [-1, 1] (zeros: parked)
``label.object_pose``               float32 (4,)     the true x, y, z (m) and dψ (rad)
``label.path``                      float32 (10,)    the path: kind index (linear, obstacles,
                                                     circular, sinusoidal), start x, y (m), heading
                                                     (rad), speed (m/s), duration (s), radius (m),
                                                     turn (±1), amplitude, wavelength (m)
``label.carried``                   bool    (1,)     still on its carrier (not yet taken off it)
``label.predicted_pose``            float32 (3,)     the controller's predicted x, y, dψ for its
                                                     grasp's time (NaN: no controller)
``label.grasp``                     float32 (5,)     the controller's chosen grasp: x, y, z (m), the
                                                     jaws' yaw (rad), width (m) (NaN: none)
``next.success``                    bool    (1,)     the object was lifted 12.5 cm by this step's action
``label.ok``                        bool    (1,)     the row is usable (its image decoded)
==================================  ======  =======  ==============================================
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gripflow.datasets.schema import ACTION, OK, STATE, VIDEO

if TYPE_CHECKING:
    from gripflow.datasets.lerobot import Feature

__all__ = ["ACTION", "AGE", "CARRIED", "GRASP", "OBSERVED", "OBSERVED_POSE", "OK", "PATH", "PREDICTED", "REQUIRED",
           "STATE", "SUCCESS", "TRUE_POSE", "VIDEO", "moving_features"]

OBSERVED_POSE = "observation.object_pose"
OBSERVED = "observation.object_observed"
AGE = "observation.object_age_s"
TRUE_POSE = "label.object_pose"
PATH = "label.path"
CARRIED = "label.carried"
PREDICTED = "label.predicted_pose"
GRASP = "label.grasp"
SUCCESS = "next.success"

#: what a pose predictor's loader needs
REQUIRED = (OBSERVED_POSE, OBSERVED, AGE, TRUE_POSE, PATH)


def moving_features(height_px: int, width_px: int) -> dict[str, Feature]:
    """The features of a moving-object dataset whose base camera is ``height_px`` by ``width_px``.

    Examples
    --------
    >>> f = moving_features(480, 640)
    >>> f[TRUE_POSE].shape, f[PATH].names[0], f[OBSERVED].dtype
    ((4,), 'kind', 'bool')
    """
    from gripflow.datasets.lerobot import Feature

    f32 = "float32"
    return {
        VIDEO: Feature("video", (height_px, width_px, 3), ("height", "width", "channels")),
        STATE: Feature(f32, (7,), ("x_m", "y_m", "z_m", "sin_phi", "cos_phi", "opening_m", "closed")),
        OBSERVED_POSE: Feature(f32, (3,), ("x_m", "y_m", "dpsi_rad")),
        OBSERVED: Feature("bool", (1,), ("observed",)),
        AGE: Feature(f32, (1,), ("age_s",)),
        ACTION: Feature(f32, (5,), ("dx", "dy", "dz", "dphi", "grip")),
        TRUE_POSE: Feature(f32, (4,), ("x_m", "y_m", "z_m", "dpsi_rad")),
        PATH: Feature(f32, (10,), ("kind", "start_x_m", "start_y_m", "heading_rad", "speed_m_s", "duration_s",
                                   "radius_m", "turn", "amplitude_m", "wavelength_m")),
        CARRIED: Feature("bool", (1,), ("carried",)),
        PREDICTED: Feature(f32, (3,), ("x_m", "y_m", "dpsi_rad")),
        GRASP: Feature(f32, (5,), ("x_m", "y_m", "z_m", "yaw_rad", "width_m")),
        SUCCESS: Feature("bool", (1,), ("success",)),
        OK: Feature("bool", (1,), ("ok",)),
    }
