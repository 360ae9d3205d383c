"""The moving-object task's card section (the grasping project's Task II): how the object moves, how it is seen,
and what drives the gripper while ``gripflow collect`` records it. Its objects are the grasp task's
(``[grasp_objects]``, one a scene), its gripper the grasp task's jaws (``[grasps]``).

Each episode moves the scene's object along one path kind of ``paths`` (episode i takes
``paths[i % len(paths)]``, so a dataset holds them in equal shares) at a speed drawn in
``speed_m_s``, for ``duration_s``. The carrier (a conveyor, a turntable) pulls the object's base
along the path with at most ``carrier_force_n``; a grasp that closes on it takes it off. Its pose
is observed ``observe_hz`` times a second with Gaussian noise (``noise_m`` on x and y,
``noise_rad`` on the turn) and reaches the controller ``latency_s`` later (the camera, the pose
estimate and the platform's network between them: the seed's arm plans a second ahead for the
same reason); the truth is recorded at every frame.

``controller = "none"`` parks the gripper (tracks to learn from); ``"dynamic"`` runs the dynamic
grasping controller with the ``predictor`` (``"kalman"``, or ``"mlp"``/``"lstm"`` from the
`gripflow train pose` run named by ``checkpoint``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from gripflow.datasets._spec import spec_field as _f
from gripflow.datasets.moving.paths import KINDS

__all__ = ["CONTROLLERS", "MotionSpec", "PREDICTORS", "check_moving_card", "worst_case"]

CONTROLLERS = ("none", "dynamic")
#: physics steps per environment step (``gripflow.envs.grasp.SUBSTEPS``; a test holds the two equal)
STEP_SUBSTEPS = 10
PREDICTORS = ("kalman", "mlp", "lstm")


@dataclass(frozen=True, kw_only=True)
class MotionSpec:
    """How the object moves and is observed, and what drives the gripper."""

    paths: tuple[str, ...] = _f(KINDS, min_len=1, max_len=16)  # episode i takes paths[i % len(paths)]
    speed_m_s: tuple[float, float] = _f((0.01, 0.03), len=2, gt=0.0, max=0.5)  # the benchmark's 1-3 cm/s
    duration_s: float = _f(5.0, gt=0.0, max=600.0)
    observe_hz: float = _f(5.0, gt=0.0, max=1000.0)  # the benchmark's 5 Hz
    noise_m: float = _f(0.002, min=0.0, max=0.1)  # σ of each observed x, y
    noise_rad: float = _f(0.02, min=0.0, max=1.0)  # σ of each observed turn
    latency_s: float = _f(0.5, min=0.0, max=10.0)  # an observation reaches the controller this late
    radius_m: tuple[float, float] = _f((0.03, 0.045), len=2, gt=0.0, max=1.0)  # circular
    amplitude_m: tuple[float, float] = _f((0.01, 0.02), len=2, min=0.0, max=0.5)  # sinusoidal
    wavelength_m: tuple[float, float] = _f((0.05, 0.08), len=2, gt=0.0, max=2.0)  # sinusoidal, along the line
    obstacles: int = _f(2, min=0, max=8)  # beside an "obstacles" path
    obstacle_offset_m: float = _f(0.04, gt=0.0, max=0.5)  # their centres from the line
    obstacle_size_m: float = _f(0.02, gt=0.0, max=0.2)  # square footprint's side
    obstacle_height_m: float = _f(0.06, gt=0.0, max=0.5)
    clearance_m: float = _f(0.025, min=0.0, max=0.2)  # the object's base stays this far inside the walls
    carrier_force_n: float = _f(20.0, gt=0.0, max=1000.0)
    controller: str = _f("none", choices=CONTROLLERS)
    predictor: str = _f("kalman", choices=PREDICTORS)
    checkpoint: str = _f("")  # a `gripflow train pose` run folder, for the mlp and lstm predictors


def worst_case(motion: MotionSpec) -> MotionSpec:
    """The ranges collapsed to the values that sweep the widest path: what every drawn path must fit within."""
    return replace(motion, speed_m_s=(motion.speed_m_s[1],) * 2, radius_m=(motion.radius_m[1],) * 2,
                   amplitude_m=(motion.amplitude_m[1],) * 2, wavelength_m=(motion.wavelength_m[0],) * 2)


def check_moving_card(card) -> list[str]:
    """Problems of a moving-object card that involve more than one field (its sections are present): among them
    a path kind whose widest path cannot stay inside the workspace, named with the fields to change."""
    import numpy as np

    from gripflow.datasets.grasp.card import check_grasp_card
    from gripflow.datasets.moving.paths import draw_path, region_m

    out = check_grasp_card(card)
    m = card.motion
    bad = [k for k in m.paths if k not in KINDS]
    if bad:
        out.append(f"motion.paths: unknown {', '.join(bad)}; choose among {', '.join(KINDS)}")
    for name in ("speed_m_s", "radius_m", "amplitude_m", "wavelength_m"):
        lo, hi = getattr(m, name)
        if lo > hi:
            out.append(f"motion.{name}: low must not exceed high")
    if card.grasp_objects.per_scene != (1, 1):
        out.append("grasp_objects.per_scene: a moving-object scene holds one object; set it to [1, 1]")
    if m.controller == "dynamic" and m.predictor != "kalman" and not m.checkpoint:
        out.append(f"motion.checkpoint: the {m.predictor} predictor needs a `gripflow train pose` run folder here "
                   "(or choose predictor = \"kalman\")")
    # a frame is one of the environment's steps (gripflow.envs.grasp.SUBSTEPS = 10 physics steps): the tracks'
    # clock (frame / fps) must be the environment's
    step_s = STEP_SUBSTEPS * card.sim.dt_s
    if abs(card.fps * step_s - 1.0) > 1e-6:
        out.append(f"fps: a moving card records one frame per environment step ({STEP_SUBSTEPS} physics steps of "
                   f"sim.dt_s = {card.sim.dt_s} s, so {1 / step_s:g} a second); set fps = {1 / step_s:g} or change "
                   "sim.dt_s to match")
    if m.controller == "dynamic" and m.checkpoint:
        from pathlib import Path

        if not (Path(m.checkpoint) / "config.json").is_file():
            out.append(f"motion.checkpoint: {m.checkpoint} holds no config.json; name a `gripflow train pose` run "
                       "folder")
    if out:
        return out
    region = region_m(card.workspace, m.clearance_m)
    span = region[1] - region[0]
    widest = worst_case(m)
    for kind in dict.fromkeys(m.paths):
        try:
            draw_path(kind, widest, region, np.random.default_rng(0), tries=3000)
        except ValueError:
            fields = {"circular": "motion.radius_m", "sinusoidal": "motion.amplitude_m or motion.speed_m_s",
                      "obstacles": "motion.speed_m_s, motion.obstacle_offset_m",
                      }.get(kind, "motion.speed_m_s or motion.duration_s")
            length = widest.speed_m_s[0] * m.duration_s
            out.append(f"motion.paths: a {kind} path ({length:.3f} m at {widest.speed_m_s[0]} m/s for {m.duration_s} s"
                       + (f", radius {widest.radius_m[0]} m" if kind == "circular" else "")
                       + f") leaves the workspace ({span[0]:.3f} x {span[1]:.3f} m inside motion.clearance_m of the "
                         f"walls); lower {fields}")
    return out
