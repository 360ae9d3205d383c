"""The RL dataset's features, written down once: LeRobot's reinforcement-learning conventions.

Row t is step t of an episode: what the policy observed, the action it took, and what followed
(``next.*``: the reward for that action, whether the episode ended with it, whether it succeeded).

==================================  ======  =======  ==============================================
feature                             dtype   shape    meaning (units)
==================================  ======  =======  ==============================================
``observation.images.base``         video   (H,W,3)  the base camera, AV1
``observation.state``               float32 (7,)     the jaws' centre x, y, z (m), sin φ, cos φ,
                                                     opening (m), closed (0/1): the environment's
``observation.environment_state``   float32 (8K,)    the K objects as the overhead camera sees
                                                     them, 8 numbers each (present, x, y, top z (m),
                                                     sin 2ψ, cos 2ψ, width, length (m)), zeros where absent
``action``                          float32 (5,)     dx, dy, dz, dφ, grip in [-1, 1], as the policy gave it
``next.reward``                     float32 (1,)     the reward that followed the action (the seed's)
``next.done``                       bool    (1,)     the episode ended with this action (success or
                                                     out of steps)
``next.success``                    bool    (1,)     an object was lifted 12.5 cm by this action
``label.reward.terms``              float32 (6,)     that reward by term: reach, touch, grasp, lift,
                                                     collision, step
``label.ok``                        bool    (1,)     the row is usable (its image decoded)
==================================  ======  =======  ==============================================
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gripflow.datasets.schema import ACTION, OK, STATE, VIDEO

if TYPE_CHECKING:
    from gripflow.datasets.lerobot import Feature

__all__ = ["ACTION", "DONE", "ENV_STATE", "OK", "REQUIRED", "REWARD", "REWARDS", "STATE", "SUCCESS", "TERMS", "TERM_NAMES",
           "VIDEO", "rl_features"]

ENV_STATE = "observation.environment_state"
REWARD = "next.reward"
DONE = "next.done"
SUCCESS = "next.success"
TERMS = "label.reward.terms"
#: the seed's shaped reward: each stage once per episode, a collision, a step (the terms' order)
REWARDS = {"reach": 1.0, "touch": 7.0, "grasp": 49.0, "lift": 343.0, "collision": -1.0, "step": -0.005}
TERM_NAMES = tuple(REWARDS)
STATE_NAMES = ("x_m", "y_m", "z_m", "sin_phi", "cos_phi", "opening_m", "closed")
OBJECT_NAMES = ("present", "x_m", "y_m", "top_z_m", "sin_2psi", "cos_2psi", "width_m", "length_m")
ACTION_NAMES = ("dx", "dy", "dz", "dphi", "grip")

#: What a policy's loader needs: a dataset without them is not an RL dataset.
REQUIRED = (STATE, ENV_STATE, ACTION, REWARD, DONE, SUCCESS)


def rl_features(max_objects: int, height_px: int, width_px: int) -> dict[str, Feature]:
    """The features of an RL dataset whose scenes hold at most ``max_objects`` objects.

    Examples
    --------
    >>> f = rl_features(3, 480, 640)
    >>> f[ENV_STATE].shape, f[ACTION].names[-1], f[REWARD].dtype
    ((24,), 'grip', 'float32')
    """
    from gripflow.datasets.lerobot import Feature  # the writer's type; the names above stay light to import

    f32 = "float32"
    return {
        VIDEO: Feature("video", (height_px, width_px, 3), ("height", "width", "channels")),
        STATE: Feature(f32, (7,), STATE_NAMES),
        ENV_STATE: Feature(f32, (8 * max_objects,), tuple(f"{n}_{k}" for k in range(max_objects) for n in OBJECT_NAMES)),
        ACTION: Feature(f32, (5,), ACTION_NAMES),
        REWARD: Feature(f32, (1,), ("reward",)),
        DONE: Feature("bool", (1,), ("done",)),
        SUCCESS: Feature("bool", (1,), ("success",)),
        TERMS: Feature(f32, (6,), TERM_NAMES),
        OK: Feature("bool", (1,), ("ok",)),
    }
