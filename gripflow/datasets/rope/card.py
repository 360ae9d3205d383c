"""The rope task's card sections: the rope itself and the shape of an episode, with their cross-checks."""

from __future__ import annotations

from dataclasses import dataclass

from gripflow.datasets._spec import spec_field as _f

__all__ = ["EpisodeSpec", "RopeSpec", "check_rope_card"]


@dataclass(frozen=True, kw_only=True)
class RopeSpec:
    """The rope: a chain of ``links`` capsules lying on the plate, and how it is labelled and checked."""

    length_m: float = _f(gt=0.02, max=1.0)
    radius_m: float = _f(gt=0.0002, max=0.02)
    links: int = _f(min=4, max=64)
    mass_kg: float = _f(gt=0.0, max=1.0)
    bend_friction_nm: float = _f(min=0.0, max=1.0)  # torque a joint resists bending with (N m)
    damping: float = _f(min=0.0, max=100.0)  # linear and angular damping (1/s)
    friction: float = _f(min=0.0, max=5.0)
    color_rgb: tuple[int, int, int] = _f(len=3, min=0, max=255)
    color_jitter: float = _f(min=0.0, max=128.0)  # per-episode, per-channel jitter of color_rgb, grey levels
    tape_length_m: float = _f(gt=0.0, max=0.2)
    tape_color_rgb: tuple[int, int, int] = _f(len=3, min=0, max=255)
    gt_nodes: int = _f(min=2, max=1000)  # ground-truth nodes per frame, evenly spaced by arc length
    length_tolerance: float = _f(gt=0.0, max=0.5)  # relative change of length before a frame is unphysical


@dataclass(frozen=True, kw_only=True)
class EpisodeSpec:
    """The shape of one rope episode."""

    waypoints_min: int = _f(min=1, max=10000)
    waypoints_max: int = _f(min=1, max=10000)
    poses_per_transition: int = _f(min=1, max=100)
    push_share: float = _f(min=0.0, max=1.0)  # share of interactions that are pushes
    grasp_waypoints_min: int = _f(min=1, max=1000)  # waypoints followed per grasp
    grasp_waypoints_max: int = _f(min=1, max=1000)
    step_max_m: float = _f(gt=0.0, max=0.5)  # longest move between two waypoints
    rotation_max_rad: float = _f(min=0.0, max=3.1416)  # largest turn between two waypoints


def check_rope_card(card) -> list[str]:
    """Problems of a rope card that involve more than one field (its sections are present)."""
    out = []
    if card.rope.tape_length_m >= card.rope.length_m / 2:
        out.append("rope.tape_length_m: the tape must cover less than half the rope")
    ep = card.episode
    if ep.waypoints_min > ep.waypoints_max:
        out.append("episode.waypoints_min: must not exceed episode.waypoints_max")
    if ep.grasp_waypoints_min > ep.grasp_waypoints_max:
        out.append("episode.grasp_waypoints_min: must not exceed episode.grasp_waypoints_max")
    return out
