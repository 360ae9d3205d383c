"""The cell ``gripflow serve`` serves: one live cell, its episode counter, its clock and its evaluation.

:class:`CellHost` is what every route does, in the platform's units, behind one lock;
:mod:`~gripflow.collectors.api.server` maps the platform's REST routes and WebSocket
actions onto it. Clock: *as fast as possible*, a move takes the simulated gantry's time
and the cell's clock jumps by it at once, base-camera frames at least a frame period
apart; *realtime*, the clock follows the wall clock from the episode's reset. Timestamps
are the reset's wall time plus the cell's clock.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from gripflow.collectors.api.cells import LiveCell, LivePush, make_live_cell
from gripflow.collectors.imaging import encode
from gripflow.collectors.push.target import OBSERVE_S
from gripflow.datasets.cloudgripper import Normaliser, polygon_json
from gripflow.datasets.frames import GripperState
from gripflow.datasets.push.score import HORIZON_S, iou_integral, pose_footprint_px
from gripflow.errors import ApiRequestError as RequestError

__all__ = ["CellHost"]

_EVAL_OBJECTS = {"push-cube": "square", "push-cylinder": "circle", "push-t": "t"}


@dataclass
class _Evaluation:
    t0_s: float
    target: np.ndarray
    times: list = field(default_factory=list)
    ious: list = field(default_factory=list)
    wall_start: float = 0.0


class CellHost:
    """The served cell, its episode counter, clock and evaluation, behind one lock.

    Parameters
    ----------
    card : Card
    seed : int
        Episode ``i`` (the ``i``-th ``env/reset``, or ``env/reset?episode=i``) is
        ``(card, seed, i)``, as ``gripflow collect --seed`` would record it.
    robot : str
        The name the gateway-style routes answer to (``robot1``).
    realtime : bool
    """

    def __init__(self, card, seed: int = 0, *, robot: str = "robot1", realtime: bool = False,
                 make_cell: Callable[..., LiveCell] = make_live_cell):
        self.card, self.seed, self.robot, self.realtime = card, int(seed), robot, bool(realtime)
        self.norm = Normaliser.from_card(card)
        self.quality = card.camera.jpeg_quality
        self.lock = threading.Lock()
        self._make = make_cell
        self.cell: LiveCell | None = None
        self.index = -1
        self.evaluation: _Evaluation | None = None
        self.reset(0)

    # -- episodes and the clock -------------------------------------------------------------------
    def reset(self, index: int | None = None) -> int:
        """Start episode ``index`` (default: the next); returns its index."""
        index = self.index + 1 if index is None else int(index)
        if not 0 <= index < 1_000_000:
            raise RequestError(400, f"episode: expected a whole number from 0 to 999999, got {index}")
        new = self._make(self.card, self.seed, index)  # built first: a cell that fails to build leaves the old one
        old, self.cell = self.cell, new
        if old is not None:
            old.close()
        self.index = index
        self.epoch = time.time()
        self.evaluation = None
        self._last_base_s = -math.inf
        return index

    def now(self) -> float:
        """The current timestamp: the reset's wall time plus the cell's clock (s since the epoch)."""
        return self.epoch + self.cell.t_s

    def catch_up(self) -> None:
        """Realtime: let the cell's clock run to the wall clock (the fingers still)."""
        if self.realtime:
            behind = time.time() - self.epoch - self.cell.t_s
            if behind > 0:
                self.cell.wait(min(behind, 3600.0))

    def lag_s(self) -> float:
        """Realtime: how long the answer must wait for the simulated motion to end (s)."""
        return max(0.0, self.epoch + self.cell.t_s - time.time()) if self.realtime else 0.0

    # -- what the routes do (call holding the lock) --------------------------------------------------
    def state(self) -> dict:
        return self.norm.state_json(self.cell.gripper)

    def move_to(self, *, x: float | None = None, y: float | None = None, z: float | None = None,
                rotation_deg: float | None = None, grip: float | None = None) -> None:
        g = self.cell.gripper
        xm, ym = g.x_m, g.y_m
        if x is not None or y is not None:
            xn, yn = self.norm.to_norm(g.x_m, g.y_m)
            xm, ym = self.norm.to_m(xn if x is None else x, yn if y is None else y)
        target = GripperState(xm, ym, g.z_m if z is None else z * self.norm.lift_m,
                              g.theta_rad if rotation_deg is None else math.radians(rotation_deg) % math.pi,
                              g.opening if grip is None else grip)
        self.cell.move(target)

    def step_xy(self, dx_m: float, dy_m: float) -> None:
        g = self.cell.gripper
        self.cell.move(replace(g, x_m=g.x_m + dx_m, y_m=g.y_m + dy_m))

    def image(self, camera: str) -> tuple[bytes, float]:
        """A camera's frame as JPEG and its time. As fast as possible, a base frame is the camera's next."""
        cell = self.cell
        if camera == "top" and "top" not in cell.cameras():
            raise RequestError(404, f"card {self.card.name!r} has no top camera; add a [top_camera] table to it")
        if camera == "base" and not self.realtime:  # the camera's next frame: at least a frame after the last
            due = self._last_base_s + cell.frame_s
            if cell.t_s < due:
                cell.wait(due - cell.t_s)
            self._last_base_s = cell.t_s
        t = self.now()
        img = cell.undistorted_base() if camera == "undistorted" else cell.raw_image(camera)
        return encode(img, self.quality), t

    def truth(self) -> dict:
        arrays = self.cell.truth()
        return {"time": self.now(), "episode_index": self.index, "violation": self.cell.violation,
                "truth": {k: np.asarray(v).tolist() for k, v in arrays.items()},
                "dtypes": {k: str(np.asarray(v).dtype) for k, v in arrays.items()}}

    # -- the evaluation (push cards) --------------------------------------------------------------
    def _push(self) -> LivePush:
        if not isinstance(self.cell, LivePush):
            raise RequestError(404, f"the evaluation routes score planar pushing; this server runs card "
                               f"{self.card.name!r} ({self.card.kind}); serve a push card")
        return self.cell

    def eval_start(self) -> dict:
        cell = self._push()
        ev = _Evaluation(cell.t_s, cell.target_pose, wall_start=self.now())
        self.evaluation = ev

        def on_time(t_s: float) -> None:
            while (len(ev.times) * OBSERVE_S <= t_s - ev.t0_s + 1e-9) and len(ev.times) * OBSERVE_S < HORIZON_S:
                ev.times.append(len(ev.times) * OBSERVE_S)
                ev.ious.append(cell.iou(ev.target))

        cell.on_time = on_time
        on_time(cell.t_s)
        return {"status": "Evaluation initialized", "max_duration_seconds": HORIZON_S, "system_time_start": self.now()}

    def eval_target(self) -> dict:
        cell = self._push()
        target = self.evaluation.target if self.evaluation else cell.target_pose
        return {"task": "planar_pushing", "target_object": _EVAL_OBJECTS.get(self.card.name, self.card.name),
                "coordinate_space": "undistorted_pixel_2d",
                "geometry": polygon_json(pose_footprint_px(cell.camera, cell.cell.footprint, target))}

    def eval_status(self) -> dict:
        cell = self._push()
        ev = self.evaluation
        if ev is None:
            raise RequestError(409, "no evaluation is running; start one with /api/v1.1/eval/start")
        elapsed = cell.t_s - ev.t0_s
        if elapsed < HORIZON_S:
            return {"status": "running", "time_elapsed": elapsed, "time_remaining": HORIZON_S - elapsed,
                    "current_iou": cell.iou(ev.target)}
        t, iou = np.asarray(ev.times), np.asarray(ev.ious)
        return {"status": "completed", "final_score": iou_integral(t, iou, horizon_s=HORIZON_S),
                "iou_history": [{"t": float(a), "iou": float(b)} for a, b in zip(t, iou)],
                "message": f"Evaluation completed: integral of IoU over {HORIZON_S:g} s"}

    def close(self) -> None:
        if self.cell is not None:
            self.cell.close()
            self.cell = None
