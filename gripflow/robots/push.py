"""The competition's first task through the API: push the object to the target the evaluation routes set.

:func:`push_to_target` runs one evaluation on a CloudGripper (the platform's, or
``gripflow serve`` on a push card): ``eval/start``, the target from ``eval/target``
(a polygon in the undistorted base image, brought back to the plate through the card's
camera), then, until ``eval/status`` says ``completed``: look (base image, the push
labeller's pose fit through a calibration), plan (a pusher: the push issue's
model-predictive one, or the straight-line heuristic), push (travel above the start,
lower, push, lift). The score is the server's: its ``final_score``, the IoU's integral
over the run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from gripflow.datasets.camera import CameraModel
from gripflow.datasets.cloudgripper import Normaliser
from gripflow.datasets.push.card import footprint_m
from gripflow.errors import ApiFormatError

__all__ = ["PushEvaluation", "detector", "push_poses", "push_to_target", "target_pose_from_eval"]

_LOWERED_M = 0.001  # the fingers' height while they push (as the simulated push-to-target runs)
_MAX_PUSHES = 400


@dataclass(frozen=True)
class PushEvaluation:
    """One evaluation: the server's score and history, and what the client did."""

    final_score: float
    iou_history: list
    pushes: int
    detections: int
    missed: int  # images in which the detector found no object


def _plate_points(camera: CameraModel, px_undistorted: np.ndarray) -> np.ndarray:
    """(N, 2) plate points seen at undistorted pixels (N, 2): the pinhole rays met with ``z = 0``."""
    uv = np.asarray(px_undistorted, np.float64)
    d = np.column_stack([(uv[:, 0] - camera.cx_px) / camera.fx_px, (uv[:, 1] - camera.cy_px) / camera.fy_px,
                         np.ones(len(uv))])
    d = d @ camera.R.T if camera.rotated else d
    pos = np.asarray(camera.position_m, np.float64)
    t = -pos[2] / d[:, 2]
    return (pos + d * t[:, None])[:, :2]


def target_pose_from_eval(target: dict, card) -> np.ndarray:
    """The target pose (x, y, θ) on the plate from ``eval/target``'s polygon in the undistorted image.

    The polygon's corners are the footprint's, in order (a disc's outline: its centre, θ = 0).

    Raises
    ------
    ApiFormatError
        When the answer has no polygon of points.
    """
    try:
        pts = np.array([[p["x"], p["y"]] for p in target["geometry"]["points"]], np.float64)
    except (KeyError, TypeError, ValueError):
        raise ApiFormatError("eval/target: expected geometry.points [{x, y}, ...]") from None
    if len(pts) < 3 or not np.isfinite(pts).all():
        raise ApiFormatError(f"eval/target: a polygon needs 3 finite points, got {len(pts)}")
    world = _plate_points(CameraModel.from_spec(card.camera), pts)
    fp = footprint_m(card.push_object)
    if card.push_object.shape == "disc":
        return np.array([*world.mean(axis=0), 0.0])
    if len(world) != len(fp):
        raise ApiFormatError(f"eval/target: a polygon of {len(world)} corners, card {card.name!r}'s footprint has "
                             f"{len(fp)}: is the server running another object?")
    # the rigid motion taking the footprint onto the seen corners (least squares, Kabsch in 2-D), whichever
    # corner the polygon starts at and whichever way round it runs
    best = (math.inf, None)
    for ring in (world, world[::-1]):
        for shift in range(len(ring)):
            b_pts = np.roll(ring, -shift, axis=0)
            a, b = fp - fp.mean(axis=0), b_pts - b_pts.mean(axis=0)
            theta = math.atan2(float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()), float((a * b).sum()))
            c, s = math.cos(theta), math.sin(theta)
            rot = np.array([[c, s], [-s, c]])
            residual = float(np.linalg.norm(a @ rot - b, axis=1).max())
            if residual < best[0] - 1e-9:  # a symmetric footprint's ties keep the polygon's own first corner
                origin = b_pts.mean(axis=0) - fp.mean(axis=0) @ rot
                best = (residual, np.array([origin[0], origin[1], theta]))
    if best[0] > 0.003:
        raise ApiFormatError(f"eval/target: the polygon is not card {card.name!r}'s footprint (corners up to "
                             f"{best[0] * 1000:.1f} mm off on the plate)")
    return best[1]


def detector(card, calibration) -> Callable[[np.ndarray], np.ndarray | None]:
    """The push labeller's pose fit as a detector: ``detect(image_bgr) -> (x, y, θ) or None``."""
    from gripflow.labelers.push.episode import PushParams, fit_frame

    params = PushParams.from_card(card)
    state = {"hint": None}

    def detect(image):
        fit, reason = fit_frame(image, params, calibration, state["hint"])
        if fit is None or reason:
            return None
        state["hint"] = fit.pose[2] if np.isfinite(fit.pose[2]) else None
        return np.asarray(fit.pose, np.float64)

    return detect


def push_to_target(client, card, pusher, detect, *, observe_s: float = 0.5,
                   max_wall_s: float = 1800.0) -> PushEvaluation:
    """Run one evaluation on ``client``'s robot: push its object to the evaluation's target.

    Parameters
    ----------
    client : RobotClient
    card : Card
        The push card describing the cell.
    pusher : callable
        ``pusher(pose, target, observations) -> Push or None`` (``gripflow.models.push.mpc``).
    detect : callable
        ``detect(image_bgr) -> pose or None`` (:func:`detector`).
    observe_s : float
        How long to watch before looking again when the pusher holds still.
    max_wall_s : float
        Give up (:class:`~gripflow.errors.ApiFormatError`) when the evaluation has not completed by then.
    """
    norm = Normaliser.from_card(card)
    client.eval_start()
    target = target_pose_from_eval(client.eval_target(), card)
    pushes = detections = missed = 0
    observations = []
    deadline = time.monotonic() + max_wall_s
    while True:
        status = client.eval_status()
        if status.get("status") == "completed":
            score = status.get("final_score")
            if isinstance(score, bool) or not isinstance(score, (int, float)):
                raise ApiFormatError(f"eval/status: completed without a numeric final_score ({score!r})")
            return PushEvaluation(float(score), list(status.get("iou_history", [])), pushes, detections, missed)
        if time.monotonic() > deadline:
            raise ApiFormatError(f"eval/status: still {status.get('status')!r} after {max_wall_s:.0f} s of wall "
                                 "time; the evaluation never completed")
        jpeg, t = client.image("base")
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        pose = detect(image) if image is not None else None
        detections += 1
        missed += pose is None
        observations.append((t, pose))
        push = pusher(pose, target, observations) if pose is not None and pushes < _MAX_PUSHES else None
        if push is None:
            _watch(client, t, observe_s)
            continue
        for g, _mode in push_poses(card, push):
            x, y = norm.to_norm(g.x_m, g.y_m)
            client.move(min(max(x, 0.0), 1.0), min(max(y, 0.0), 1.0), g.z_m / norm.lift_m, math.degrees(g.theta_rad),
                        0.0)
        pushes += 1


def push_poses(card, push) -> list:
    """A push as gantry moves: (pose, mode) above its start, lowered there, at its end, lifted."""
    from gripflow.datasets.cloudgripper import lift_m
    from gripflow.datasets.frames import GripperState

    start, end = np.asarray(push.start, np.float64), np.asarray(push.end, np.float64)
    d = end - start
    theta = math.atan2(d[1], d[0]) % math.pi
    up = lift_m(card)
    return [(GripperState(float(start[0]), float(start[1]), up, theta, 0.0), "approach"),
            (GripperState(float(start[0]), float(start[1]), _LOWERED_M, theta, 0.0), "lower"),
            (GripperState(float(end[0]), float(end[1]), _LOWERED_M, theta, 0.0), "push"),
            (GripperState(float(end[0]), float(end[1]), up, theta, 0.0), "lift")]


def _watch(client, t0: float, observe_s: float) -> None:
    """Let ``observe_s`` of the robot's time pass: frames of the base camera until one is that late."""
    t = t0
    for _ in range(1000):
        if t >= t0 + observe_s - 1e-6:
            return
        before = t
        _, t = client.image("base")
        if t - before < 1e-3:  # a realtime server: its frames come with the wall clock
            time.sleep(0.02)
