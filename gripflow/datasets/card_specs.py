"""The typed sections of a dataset card.

Each section is a frozen dataclass; field metadata carries the bounds that
:func:`gripflow.datasets.load_card` checks (``min``/``max`` inclusive, ``gt``
exclusive, ``len`` for fixed-length tuples, ``choices`` for strings).
Units are in the names: ``_m`` metres, ``_s`` seconds, ``_px`` pixels,
``_kg`` kilograms, ``_rgb`` 0-255 colour triples.
"""

from __future__ import annotations

from dataclasses import dataclass

from gripflow.datasets._spec import spec_field as _f
from gripflow.datasets.calibration.card import CalibrationSpec
from gripflow.datasets.grasp.card import GraspObjectsSpec, GraspsSpec
from gripflow.datasets.push.card import PushesSpec, PushObjectSpec
from gripflow.datasets.moving.card import MotionSpec
from gripflow.datasets.rl.card import RLSpec
from gripflow.datasets.rope.card import EpisodeSpec, RopeSpec
from gripflow.datasets.tasks import TASKS

__all__ = ["AppearanceSpec", "CalibrationSpec", "CameraSpec", "Card", "EpisodeSpec", "GraspObjectsSpec",
           "GraspsSpec", "GripperSpec", "OTHER_CAMERAS",
           "PushObjectSpec", "PushesSpec", "RopeSpec", "SimSpec", "WorkspaceSpec"]

#: The cameras a card may add beside the base camera: name (on ``/camera/<name>/image``) → the card's table.
OTHER_CAMERAS = {"top": "top_camera", "depth": "depth_camera"}


@dataclass(frozen=True, kw_only=True)
class CameraSpec:
    """A camera (OpenCV pinhole + plumb-bob distortion): ``[camera]`` is the bottom-up base camera under the
    plate; ``[top_camera]`` and ``[depth_camera]`` look down from above, turned by ``rotation_rpy_rad``."""

    width_px: int = _f(min=32, max=4096)
    height_px: int = _f(min=32, max=4096)
    fx_px: float = _f(gt=0.0)
    fy_px: float = _f(gt=0.0)
    cx_px: float = _f()
    cy_px: float = _f()
    distortion: tuple[float, float, float, float, float] = _f(len=5, min=-5.0, max=5.0)
    position_m: tuple[float, float, float] = _f(len=3, min=-2.0, max=2.0)
    jpeg_quality: int = _f(90, min=10, max=100)
    rotation_rpy_rad: tuple[float, float, float] | None = _f(None, len=3, min=-6.2832, max=6.2832)  # none: not turned


@dataclass(frozen=True, kw_only=True)
class WorkspaceSpec:
    """The enclosure walls and the part of it the gripper may command."""

    enclosure_x_m: tuple[float, float] = _f(len=2, min=-1.0, max=1.0)
    enclosure_y_m: tuple[float, float] = _f(len=2, min=-1.0, max=1.0)
    margin_m: float = _f(min=0.0, max=0.2)  # commanded poses keep this far from the walls
    wall_thickness_m: float = _f(0.005, gt=0.0, max=0.1)
    wall_height_m: float = _f(0.03, gt=0.0, max=0.5)


@dataclass(frozen=True, kw_only=True)
class GripperSpec:
    """The planar gripper's two fingers as the base camera sees them."""

    finger_width_m: float = _f(gt=0.0, max=0.05)
    finger_length_m: float = _f(gt=0.0, max=0.05)
    max_opening_m: float = _f(gt=0.0, max=0.2)
    lift_m: float = _f(gt=0.0, max=0.2)  # finger height above the plate when lifted
    color_rgb: tuple[int, int, int] = _f(len=3, min=0, max=255)


@dataclass(frozen=True, kw_only=True)
class AppearanceSpec:
    """Per-episode appearance randomisation ranges (each a ``[low, high]`` pair)."""

    light: tuple[float, float] = _f(len=2, min=0.1, max=3.0)  # brightness gain
    background_rgb_low: tuple[int, int, int] = _f(len=3, min=0, max=255)
    background_rgb_high: tuple[int, int, int] = _f(len=3, min=0, max=255)
    noise_std: tuple[float, float] = _f(len=2, min=0.0, max=50.0)  # sensor noise, grey levels


@dataclass(frozen=True, kw_only=True)
class SimSpec:
    """PyBullet settings and the physical-validity checks applied to every frame."""

    dt_s: float = _f(gt=0.0, max=0.05)
    steps_per_pose: int = _f(min=1, max=1000)
    solver_iterations: int = _f(min=1, max=500)
    settle_steps: int = _f(min=0, max=10000)
    max_speed_m_s: float = _f(gt=0.0)  # faster than this is an explosion
    penetration_tolerance_m: float = _f(gt=0.0, max=0.05)  # depth into plate or wall allowed


@dataclass(frozen=True, kw_only=True)
class Card:
    """A complete dataset card: everything that defines a simulated dataset.

    ``kind`` picks the task (:data:`gripflow.datasets.tasks.TASKS`), which names the task
    sections it needs: ``"rope"`` needs ``rope`` and ``episode``, ``"calibration"`` needs
    ``calibration``. The other sections are the workcell every task shares.
    """

    name: str = _f()
    kind: str = _f(choices=tuple(TASKS))
    description: str = _f("")
    fps: int = _f(min=1, max=1000)
    real_pose_period_s: float = _f(0.6, gt=0.0)  # robot time per recorded pose on the real cell
    camera: CameraSpec = _f()
    workspace: WorkspaceSpec = _f()
    gripper: GripperSpec = _f()
    appearance: AppearanceSpec = _f()
    sim: SimSpec = _f()
    top_camera: CameraSpec | None = _f(None)  # a colour camera above the plate, on /camera/top/image
    depth_camera: CameraSpec | None = _f(None)  # a depth camera above the plate (mm, 16-bit), on /camera/depth/image
    rope: RopeSpec | None = _f(None)
    episode: EpisodeSpec | None = _f(None)
    calibration: CalibrationSpec | None = _f(None)
    push_object: PushObjectSpec | None = _f(None)
    pushes: PushesSpec | None = _f(None)
    grasp_objects: GraspObjectsSpec | None = _f(None)
    grasps: GraspsSpec | None = _f(None)
    rl: RLSpec | None = _f(None)
    motion: MotionSpec | None = _f(None)
