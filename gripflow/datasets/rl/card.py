"""The RL task's card section: which policy drives ``gripflow/GraspCloudGripper-v0`` while ``gripflow collect``
records it, and the environment's settings. Its scenes are the grasp task's (``[grasp_objects]``, ``[grasps]``).

``policy = "random"`` draws uniform actions; ``"scripted"`` turns the grasp planner's plan into waypoints
(with ``checkpoint`` a GQ-CNN run that scores the plans); ``"checkpoint"`` runs a `gripflow train bc` run
named by ``checkpoint``.
"""

from __future__ import annotations

from dataclasses import dataclass

from gripflow.datasets._spec import spec_field as _f

__all__ = ["POLICIES", "RLSpec", "check_rl_card"]

POLICIES = ("random", "scripted", "checkpoint")


@dataclass(frozen=True, kw_only=True)
class RLSpec:
    """The policy recorded and the environment it acts in."""

    policy: str = _f("scripted", choices=POLICIES)
    checkpoint: str = _f("")  # a run folder: BC for "checkpoint", an optional GQ-CNN for "scripted"
    max_steps: int = _f(100, min=1, max=10000)  # the seed's 100
    image_px: int = _f(64, min=16, max=640)  # observation columns (rows follow the enclosure's aspect)
    max_step_m: float = _f(0.01, gt=0.0, max=0.1)  # an action of 1 moves this far
    max_turn_rad: float = _f(0.2, gt=0.0, max=3.2)
    jaw_friction: float = _f(2.0, gt=0.0, max=10.0)  # the pads' coefficient (PyBullet multiplies the object's)


def check_rl_card(card) -> list[str]:
    """Problems of an RL card that involve more than one field (its sections are present)."""
    from gripflow.datasets.grasp.card import check_grasp_card

    out = check_grasp_card(card)
    if card.rl.policy == "checkpoint" and not card.rl.checkpoint:
        out.append("rl.checkpoint: the checkpoint policy needs a `gripflow train bc` run folder here "
                   "(or choose policy = \"scripted\")")
    return out
