"""The typed sections of a dataset card.

Each section is a frozen dataclass; field metadata carries the bounds that
:func:`gripflow.datasets.load_card` checks (``min``/``max`` inclusive, ``gt``
exclusive, ``len`` for fixed-length tuples, ``choices`` for strings).
Units are in the names: ``_m`` metres, ``_s`` seconds, ``_px`` pixels,
``_kg`` kilograms, ``_rgb`` 0-255 colour triples.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field


def _f(default=MISSING, **bounds):
    """A dataclass field with validation bounds in its metadata."""
    return field(default=default, metadata=bounds)


@dataclass(frozen=True, kw_only=True)
class RopeSpec:
    """The rope: a chain of ``links`` capsules lying on the plate."""

    length_m: float = _f(gt=0.02, max=1.0)
    radius_m: float = _f(gt=0.0002, max=0.02)
    links: int = _f(min=4, max=64)
    mass_kg: float = _f(gt=0.0, max=1.0)
    bend_friction_nm: float = _f(min=0.0, max=1.0)  # torque a joint resists bending with (N m)
    damping: float = _f(min=0.0, max=100.0)  # linear and angular damping (1/s)
    friction: float = _f(min=0.0, max=5.0)
    color_rgb: tuple[int, int, int] = _f(len=3, min=0, max=255)
    tape_length_m: float = _f(gt=0.0, max=0.2)
    tape_color_rgb: tuple[int, int, int] = _f(len=3, min=0, max=255)


@dataclass(frozen=True, kw_only=True)
class CameraSpec:
    """The bottom-up base camera under the plate (OpenCV pinhole + plumb-bob distortion)."""

    width_px: int = _f(min=32, max=4096)
    height_px: int = _f(min=32, max=4096)
    fx_px: float = _f(gt=0.0)
    fy_px: float = _f(gt=0.0)
    cx_px: float = _f()
    cy_px: float = _f()
    distortion: tuple[float, float, float, float, float] = _f(len=5, min=-5.0, max=5.0)
    position_m: tuple[float, float, float] = _f(len=3, min=-2.0, max=2.0)
    jpeg_quality: int = _f(90, min=10, max=100)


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
    rope_color_jitter: float = _f(min=0.0, max=128.0)  # per-channel jitter, grey levels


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


@dataclass(frozen=True, kw_only=True)
class SimSpec:
    """PyBullet settings and the physical-validity checks applied to every frame."""

    dt_s: float = _f(gt=0.0, max=0.05)
    steps_per_pose: int = _f(min=1, max=1000)
    solver_iterations: int = _f(min=1, max=500)
    settle_steps: int = _f(min=0, max=10000)
    max_speed_m_s: float = _f(gt=0.0)  # faster than this is an explosion
    length_tolerance: float = _f(gt=0.0, max=0.5)  # relative change of rope length allowed
    penetration_tolerance_m: float = _f(gt=0.0, max=0.05)  # depth into plate or wall allowed


@dataclass(frozen=True, kw_only=True)
class CalibrationSpec:
    """The red-cube calibration grid."""

    grid_nx: int = _f(min=2, max=500)
    grid_ny: int = _f(min=2, max=500)
    cube_size_m: float = _f(gt=0.0, max=0.1)
    cube_color_rgb: tuple[int, int, int] = _f(len=3, min=0, max=255)
    position_noise_m: float = _f(min=0.0, max=0.01)  # gripper repeatability (std)


@dataclass(frozen=True, kw_only=True)
class Card:
    """A complete dataset card: everything that defines a simulated dataset.

    ``kind`` picks the workcell: ``"rope"`` needs ``rope`` and ``episode``,
    ``"calibration"`` needs ``calibration``.
    """

    name: str = _f()
    kind: str = _f(choices=("rope", "calibration"))
    description: str = _f("")
    fps: int = _f(min=1, max=1000)
    real_pose_period_s: float = _f(0.6, gt=0.0)  # robot time per recorded pose on the real cell
    gt_nodes: int = _f(min=2, max=1000)
    camera: CameraSpec = _f()
    workspace: WorkspaceSpec = _f()
    gripper: GripperSpec = _f()
    appearance: AppearanceSpec = _f()
    sim: SimSpec = _f()
    rope: RopeSpec | None = _f(None)
    episode: EpisodeSpec | None = _f(None)
    calibration: CalibrationSpec | None = _f(None)
