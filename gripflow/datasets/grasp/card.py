"""The grasp task's card sections: the objects dropped into each scene and the parallel-jaw gripper whose grasps
are sampled on them, with their cross-checks.

Objects come from ``source = "primitives"`` (boxes, cylinders, spheres and the 30 mm CloudGripper
cube, sizes drawn per object) or ``"random_urdfs"`` (pybullet_data's 1,000 procedural meshes,
scaled; ``split = "test"`` takes those whose name ends in 0, ``"train"`` the others, as
KukaDiverseObjectEnv does). Each scene draws its objects' mass and friction in the given ranges.
"""

from __future__ import annotations

from dataclasses import dataclass

from gripflow.datasets._spec import spec_field as _f

__all__ = ["JAW_CLEARANCE_M", "PRIMITIVES", "GraspObjectsSpec", "GraspsSpec", "check_grasp_card"]

PRIMITIVES = ("box", "cylinder", "sphere", "cube30")
#: the open jaws stand this far outside the contacts (m): a grasp is at most the opening less twice this wide
JAW_CLEARANCE_M = 0.002


@dataclass(frozen=True, kw_only=True)
class GraspObjectsSpec:
    """What each scene drops onto the plate, and how it settles."""

    source: str = _f(choices=("primitives", "random_urdfs"))
    shapes: tuple[str, ...] = _f(PRIMITIVES, min_len=1, max_len=4)  # primitives: drawn among these
    size_m: tuple[float, float] = _f((0.015, 0.035), len=2, gt=0.002, max=0.2)  # primitives' sides and diameters
    split: str = _f("train", choices=("train", "test", "all"))  # random_urdfs
    scale: tuple[float, float] = _f((0.25, 0.35), len=2, gt=0.0, max=5.0)  # random_urdfs: globalScaling
    per_scene: tuple[int, int] = _f((1, 3), len=2, min=1, max=20)
    mass_kg: tuple[float, float] = _f((0.02, 0.1), len=2, gt=0.0, max=5.0)
    mu: tuple[float, float] = _f((0.4, 0.6), len=2, gt=0.0, max=2.0)  # object friction (plate and jaws)
    drop_height_m: float = _f(0.05, gt=0.0, max=0.5)  # above the plate, each object above the last
    settle_steps: int = _f(600, min=1, max=100000)  # at most; the scene ends when all are at rest
    rest_speed_m_s: float = _f(0.002, gt=0.0, max=1.0)
    color_rgb: tuple[int, int, int] = _f((200, 28, 30), len=3, min=0, max=255)


@dataclass(frozen=True, kw_only=True)
class GraspsSpec:
    """The parallel-jaw gripper whose grasps are sampled, and the depth camera's height per scene."""

    max_width_m: float = _f(0.05, gt=0.0, max=0.3)
    finger_thickness_m: float = _f(0.006, gt=0.0, max=0.05)
    finger_width_m: float = _f(0.012, gt=0.0, max=0.1)
    mu: float = _f(0.5, gt=0.0, max=2.0)  # the jaws' friction (Dex-Net 2.0: 0.5)
    per_scene: int = _f(50, min=1, max=100000)  # grasps sampled per scene
    camera_height_m: tuple[float, float] = _f((0.65, 0.75), len=2, gt=0.05, max=3.0)  # above the plate
    depth_noise_mm: float = _f(0.5, min=0.0, max=50.0)
    # the robust metric's uncertainty (Dex-Net 2.0's by default): grasp and object translation σ per axis
    grasp_sigma_m: float = _f(0.005, min=0.0, max=0.1)
    object_sigma_m: float = _f(0.01, min=0.0, max=0.1)

    @property
    def usable_width_m(self) -> float:
        """The widest grasp the labeller samples (m): the opening less :data:`JAW_CLEARANCE_M` either side. A
        GQ-CNN trained on this card's grasps has seen none wider, so its planner is best kept within it."""
        return self.max_width_m - 2 * JAW_CLEARANCE_M


def check_grasp_card(card) -> list[str]:
    """Problems of a grasp card that involve more than one field (its sections are present)."""
    obj, grasps = card.grasp_objects, card.grasps
    out = []
    bad = [s for s in obj.shapes if s not in PRIMITIVES]
    if bad:
        out.append(f"grasp_objects.shapes: unknown {', '.join(bad)}; choose among {', '.join(PRIMITIVES)}")
    for name in ("size_m", "scale", "per_scene", "mass_kg", "mu"):
        lo, hi = getattr(obj, name)
        if lo > hi:
            out.append(f"grasp_objects.{name}: low must not exceed high")
    lo, hi = grasps.camera_height_m
    if lo > hi:
        out.append("grasps.camera_height_m: low must not exceed high")
    if card.depth_camera is None:
        out.append("depth_camera: a grasp card needs the overhead depth camera ([depth_camera])")
    return out
