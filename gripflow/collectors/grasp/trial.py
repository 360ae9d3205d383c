"""Physical grasp trials: a labelled grasp executed in PyBullet on its recorded scene, recorded as an episode.

The scene is rebuilt from its episode's truth (every object placed at its recorded rest
pose, with its mass and friction) and the parallel jaws, two dynamic finger boxes held by
constraints, do what a real gripper does:

1. **approach**: fully open, 10 cm above the grasp, straight down to the grasp height;
2. **close**: each jaw driven past its contact, squeezing with at most ``GRIP_FORCE_N``;
3. **lift**: 12.5 cm up, still squeezing;
4. **shake**: ±1 cm across the grasp axis at 2 Hz for a second, then a pause.

The trial carries the execution's error: the jaws land off the planned centre by an
offset, with their own friction (the runner draws both from Dex-Net's noise model, the one the
robust metric averages over). The grasp **succeeded** when the grasped object is still up at the end (at least 10 of the
12.5 cm) and touches both jaws. The episode's frames (10 per second) carry the truth on
``/sim/``: ``objects/pose_m`` every frame, ``trial/phase`` (0-3 as above, 4 the pause),
``trial/fingers_m`` (2, 3) the jaws' centres, and on the last frame ``trial/success``,
``trial/lift_m`` (how far the object rose), ``trial/closed_width_m`` (the gap between the jaws' pads
when they had closed, before the lift: where the pads met the object, to set beside the label's
jaw width) and ``trial/row`` (the grasp's row in its dataset).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from gripflow.collectors.cell import pybullet as p
from gripflow.collectors.grasp.jaws import FINGER_HEIGHT_M, Jaws
from gripflow.collectors.grasp.scene import GraspScene, SceneObject
from gripflow.collectors.imaging import Renderer, sample_appearance
from gripflow.collectors.workcell import SimFrame, Workcell, episode_rng
from gripflow.datasets.frames import GripperState
from gripflow.datasets.grasp.objects import KINDS

__all__ = ["GRIP_FORCE_N", "LIFT_M", "PHASES", "GraspTrial", "GraspTrialWorkcell", "scene_objects"]

GRIP_FORCE_N = 10.0  # the jaws' squeeze (a hobby servo's parallel gripper: a few newtons to tens)
LIFT_M = 0.125  # Dex-Net's and the RL task's lift
SUCCESS_LIFT_M = 0.10
SHAKE_M, SHAKE_HZ = 0.01, 2.0  # across the grasp axis
TRIAL_FPS = 10
PHASES = ("approach", "close", "lift", "shake", "pause")
_DURATION_S = {"approach": 0.4, "close": 0.5, "lift": 1.0, "shake": 1.0, "pause": 0.3}
_NAMES = {v: k for k, v in KINDS.items() if k != "cube30"}


@dataclass(frozen=True)
class GraspTrial:
    """One grasp to execute: its centre (m), unit horizontal axis, jaw width (m), the object it grasps
    (index in the scene), its row in the dataset it came from, and the execution's error: the jaws'
    horizontal offset from the planned centre (m) and the jaws' friction on the object."""

    centre_m: tuple[float, float, float]
    axis: tuple[float, float, float]
    width_m: float
    object_index: int
    row: int
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mu: float = 0.5


def scene_objects(sim: dict) -> tuple[list[SceneObject], np.ndarray]:
    """The objects and their rest poses (K, 7) as a grasp scene's truth (``/sim/objects``) records them."""
    objs = []
    for kind, dims, urdf, mass, mu in zip(sim["objects/kind"], sim["objects/dims_m"], sim["objects/urdf"],
                                          sim["objects/mass_kg"], sim["objects/mu"]):
        objs.append(SceneObject(_NAMES[int(kind)], tuple(float(d) for d in dims), int(urdf), float(mass), float(mu)))
    return objs, np.asarray(sim["objects/pose_m"], np.float64).reshape(-1, 7)


class GraspTrialWorkcell(Workcell):
    """Replays one grasp scene and executes one grasp on it (see the module's docstring).

    Parameters
    ----------
    card : Card
        The scene's grasp card (the trial's episode records it at 10 frames per second).
    seed, episode_index : int
        The trial run's seed and this trial's number (the base image's noise).
    sim : mapping
        The scene's truth (its episode's ``/sim/objects`` record).
    trial : GraspTrial
    """

    name = "grasp"

    def __init__(self, card, seed: int, episode_index: int, sim: dict, trial: GraspTrial):
        card = replace(card, fps=TRIAL_FPS)
        super().__init__(card, seed, episode_index)
        self.sim, self.trial = sim, trial
        look_rng = episode_rng(seed, episode_index, 1)
        look = sample_appearance(card, look_rng, {"object": card.grasp_objects.color_rgb})
        self.renderer = Renderer(self.camera, card, look, look_rng)
        self.scene: GraspScene | None = None
        self.success = False
        self.lift_m = 0.0
        self.closed_width_m = math.nan  # the pads' gap once closed (m)

    def frames(self) -> Iterator[SimFrame]:
        t0 = time.perf_counter()
        objects, poses = scene_objects(self.sim)
        self.scene = scene = GraspScene(self.card, objects, poses=poses)
        cid = scene.cid
        tr, g = self.trial, self.card.grasps
        c = np.asarray(tr.centre_m, np.float64) + np.asarray(tr.offset_m, np.float64)
        axis = np.asarray(tr.axis, np.float64)
        axis = axis / np.linalg.norm(axis)
        across = np.array([-axis[1], axis[0], 0.0])
        yaw = math.atan2(axis[1], axis[0])
        quat = p.getQuaternionFromEuler([0, 0, yaw])
        target = float(self.sim["objects/mu"][tr.object_index])
        # PyBullet multiplies the two bodies' coefficients: the jaws' is set so that jaw on object is the trial's
        jaws = Jaws(cid, g, friction=tr.mu / max(target, 1e-3), yaw=yaw, collide=False)
        bodies = jaws.bodies
        bottom = max(c[2] - 0.01, 0.002)
        z_grasp = bottom + FINGER_HEIGHT_M / 2
        open_half = max(g.max_width_m / 2, tr.width_m / 2 + 0.002) + g.finger_thickness_m / 2  # fully open
        closed_half = max(tr.width_m / 2 - 0.006, 0.0) + g.finger_thickness_m / 2
        body = scene.bodies[tr.object_index]
        z0 = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2]
        dt = p.getPhysicsEngineParameters(physicsClientId=cid)["fixedTimeStep"]
        every = max(1, round(1.0 / (TRIAL_FPS * dt)))
        strong = 200.0

        def at(dz: float, shift: float) -> np.ndarray:
            return np.array([c[0], c[1], z_grasp + dz]) + shift * across

        def place(half: float, dz: float, shift: float, force: float) -> None:
            jaws.drive(at(dz, shift), yaw, half, force)

        # start open above the grasp, the fingers put there at once
        for b, pos in zip(bodies, jaws.targets(at(0.1, 0.0), yaw, open_half)):
            p.resetBasePositionAndOrientation(b, pos.tolist(), quat, physicsClientId=cid)
        step = 0
        t0 = self._clock("physics", t0)
        for phase_index, phase in enumerate(PHASES):
            n = max(1, round(_DURATION_S[phase] / dt))
            for i in range(n):
                s = (i + 1) / n
                if phase == "approach":
                    place(open_half, 0.1 * (1 - s), 0.0, strong)
                elif phase == "close":
                    place(open_half + (closed_half - open_half) * min(1.0, 2 * s), 0.0, 0.0, GRIP_FORCE_N)
                elif phase == "lift":
                    place(closed_half, LIFT_M * (0.5 - 0.5 * math.cos(math.pi * s)), 0.0, GRIP_FORCE_N)
                elif phase == "shake":
                    place(closed_half, LIFT_M, SHAKE_M * math.sin(2 * math.pi * SHAKE_HZ * s * _DURATION_S[phase]),
                          GRIP_FORCE_N)
                else:
                    place(closed_half, LIFT_M, 0.0, GRIP_FORCE_N)
                p.stepSimulation(physicsClientId=cid)
                step += 1
                if phase == "close" and i == n - 1:
                    tips = jaws.positions()
                    self.closed_width_m = float(np.linalg.norm(tips[1, :2] - tips[0, :2]) - g.finger_thickness_m)
                if step % every == 0:
                    t0 = self._clock("physics", t0)
                    yield self._frame(scene, bodies, body, z0, phase_index, last=False)
                    t0 = time.perf_counter()
        self._clock("physics", t0)
        yield self._frame(scene, bodies, body, z0, len(PHASES) - 1, last=True)

    def _frame(self, scene: GraspScene, fingers: list[int], body: int, z0: float, phase: int, *,
               last: bool) -> SimFrame:
        t0 = time.perf_counter()
        cid = scene.cid
        tips = np.array([p.getBasePositionAndOrientation(b, physicsClientId=cid)[0] for b in fingers])
        img = self.renderer.new_frame()
        # an object flung out of the camera's view projects to nothing drawable
        outlines = [o for o in scene.footprints_px(self.camera) if np.isfinite(o).all() and np.abs(o).max() < 1e5]
        if outlines:
            self.renderer.fill_polygons_px(img, outlines, self.renderer.look.colours_bgr["object"])
        img = self.renderer.finish(img, 0)
        mid = tips.mean(axis=0)
        d = tips[1] - tips[0]
        opening = float(np.clip((np.linalg.norm(d[:2]) - self.card.grasps.finger_thickness_m)
                                / self.card.grasps.max_width_m, 0.0, 1.0))
        state = GripperState(float(mid[0]), float(mid[1]), float(mid[2] - FINGER_HEIGHT_M / 2),
                             float(math.atan2(d[1], d[0])), opening)
        truth = {"objects/pose_m": scene.poses(), "trial/phase": np.array([phase], np.int64),
                 "trial/fingers_m": tips.astype(np.float64)}
        if last:
            lift = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2] - z0
            touching = all(len(p.getContactPoints(body, f, physicsClientId=cid)) > 0 for f in fingers)
            self.lift_m, self.success = float(lift), bool(lift >= SUCCESS_LIFT_M and touching)
            truth |= {"trial/success": np.array([int(self.success)], np.int64),
                      "trial/lift_m": np.array([self.lift_m]), "trial/row": np.array([self.trial.row], np.int64),
                      "trial/closed_width_m": np.array([self.closed_width_m])}
        self._clock("render", t0)
        return SimFrame(img, state, None, truth)

    def close(self) -> None:
        if self.scene is not None:
            self.scene.close()
            self.scene = None
