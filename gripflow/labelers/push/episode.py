"""Labelling a whole push episode: every frame's object pose, the contact, the pushes and the analytic prediction.

Per frame: the red blob (exactly one, or the frame is flagged), its sub-pixel
outline mapped onto the plate through the calibration, the card's footprint
fitted to it (the turn unwrapped over time, modulo the footprint's symmetry; NaN
for a disc), the closed fingers' contact with it, and what the quasi-static model
with the card's *nominal* friction and centre of mass predicts the object does
under the fingers' motion to the next frame. Runs of contact frames are the
episode's pushes, each with its parameters. Simulator truth, where the file has
it, is carried along as ``sim.*`` features, never used for the labels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.card import card_from_dict
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.geometry import polygon_area
from gripflow.datasets.push import schema
from gripflow.datasets.push.card import footprint_m
from gripflow.datasets.push.mechanics import NO_CONTACT, limit_surface_c, pushed_twist, rotate, twist_at
from gripflow.errors import EpisodeError
from gripflow.labelers.labeller import frames_with_images
from gripflow.labelers.labels import EpisodeLabels, Normaliser
from gripflow.datasets.push.contact import find_contact, pusher_polygon_m
from gripflow.labelers.push.pose import PoseFit, fit_disc, fit_polygon, symmetry_order
from gripflow.labelers.push.segmentation import find_blobs, outline_px

__all__ = ["LABELLER_VERSION", "PushParams", "fit_frame", "label_episode"]

#: Bump when the labels the same inputs give change: cached labels of another version are relabelled.
#: 2: the fingers' lowered flag; 3: a face flat on a face touches at their overlap's middle; 4: and pushes as a
#: line contact; 5: the provenance records the collision block's width (1 mm wider than the fingers drawn).
LABELLER_VERSION = "push/5"


@dataclass(frozen=True)
class PushParams:
    """The labeller's settings for one card: the footprint, its symmetry, the nominal mechanics and the checks."""

    footprint_m: tuple
    disc_radius_m: float | None
    order: int
    c_m: float
    com_m: tuple[float, float]
    mu_pusher: float
    height_m: float
    max_rms_mm: float = 0.5
    max_area_error: float = 0.08

    @classmethod
    def from_card(cls, card) -> "PushParams":
        obj = card.push_object
        fp = footprint_m(obj)
        return cls(tuple(map(tuple, fp.tolist())), obj.radius_m if obj.shape == "disc" else None,
                   0 if obj.shape == "disc" else symmetry_order(fp),
                   limit_surface_c(fp, obj.com_m, pressure=obj.pressure), tuple(obj.com_m), obj.mu_pusher,
                   obj.height_m)

    @property
    def footprint(self) -> np.ndarray:
        return np.asarray(self.footprint_m, np.float64)


def fit_frame(image, params: PushParams, calibration, theta_hint) -> tuple[PoseFit | None, str]:
    """The frame's pose fit, or None and why it is flagged."""
    blobs = find_blobs(image)
    if not blobs:
        return None, "no object in view"
    if len(blobs) > 1:
        return None, f"{len(blobs)} red blobs (of {', '.join(str(b.area_px) for b in blobs[:3])} px): which is the object?"
    outline = outline_px(image, blobs[0])
    if outline is None:
        return None, "the object's outline runs off the image"
    look = calibration.pixel_to_world(outline)
    if look.n_outside:
        return None, f"{look.n_outside} outline points outside the calibrated region"
    pts = np.asarray(look)
    if params.disc_radius_m is not None:
        fit = fit_disc(pts, params.disc_radius_m)
    else:
        fit = fit_polygon(pts, params.footprint, order=params.order, theta_hint=theta_hint)
    area = abs(polygon_area(params.footprint))
    if fit.rms_m * 1e3 > params.max_rms_mm:
        return fit, f"the outline does not match the card's footprint (RMS {fit.rms_m * 1e3:.2f} mm)"
    if abs(fit.area_m2 / area - 1) > params.max_area_error:
        return fit, f"the red area is {100 * (fit.area_m2 / area - 1):+.0f} % off the footprint's (occluded or another shape)"
    return fit, ""


def label_episode(path: str | Path, calibration, *, params: PushParams | None = None,
                  images=None) -> EpisodeLabels:
    """Label every frame of one push episode file.

    ``images(image)``, when given, hears every frame's decoded BGR image in order (None for one
    that cannot be decoded).

    A frame whose image cannot be decoded, that shows no object or more than one red blob, or whose
    outline does not fit the card's footprint is flagged with its reason; its pose is NaN and the
    episode goes on.
    """
    with open_episode(path) as ep:
        card = card_from_dict(ep.header.card)
        params = params or PushParams.from_card(card)
        norm = Normaliser.from_card(card)
        fps = ep.header.fps
        camera = ep.header.camera
        poses, reasons, rms, states, waypoints, grippers = [], [], [], [], [], []
        sim = {k: [] for k in schema.SIM}
        hint = None
        for frame, image, reason in frames_with_images(ep, images):
            fit = None
            if image is not None:
                try:
                    fit, reason = fit_frame(image, params, calibration, hint)
                except ValueError as exc:
                    reason = f"unreadable image ({exc})"
            pose = fit.pose if fit is not None and not reason else np.full(3, np.nan)
            if np.isfinite(pose[2]):
                hint = pose[2]
            poses.append(pose)
            rms.append(fit.rms_m * 1e3 if fit is not None else np.nan)
            reasons.append(reason)
            g, c = frame.gripper, frame.command
            grippers.append(g)
            states.append([np.nan] * 4 if g is None else [*norm.xy([g.x_m, g.y_m]), norm.theta(g.theta_rad),
                                                          g.opening])
            waypoints.append([np.nan] * 3 if c is None else [*norm.xy([c.x_m, c.y_m]), norm.theta(c.theta_rad)])
            if "object/pose_m" in frame.sim:
                s = frame.sim
                force = s["object/contact_force_n"] * np.nan_to_num(s["object/contact_normal"])
                sim[schema.SIM_POSE].append(s["object/pose_m"])
                sim[schema.SIM_CONTACT].append([*s["object/contact_m"], *force])
                sim[schema.SIM_STICKING].append([s["object/sticking"]])
                sim[schema.SIM_PARAMS].append([s["object/mu_ground"], s["object/mu_pusher"], *s["object/com_m"]])
                sim[schema.SIM_PUSH].append(s["push/params"])
        if not reasons:
            raise EpisodeError(path, "the episode has no frames (only metadata); nothing to label")
    poses = np.asarray(poses, np.float64)
    arrays = _contacts_and_pushes(poses, grippers, card, params, fps)
    arrays[schema.POSE] = poses.astype(np.float32)
    arrays[schema.FOOTPRINT_PX] = _footprints_px(poses, params, camera)
    arrays[schema.FIT_RMS] = np.asarray(rms, np.float32)[:, None]
    arrays[schema.STATE] = np.asarray(states, np.float32)
    arrays[schema.WAYPOINT] = np.asarray(waypoints, np.float32)
    arrays[schema.ACTION] = _next_poses(arrays[schema.STATE], arrays[schema.WAYPOINT])
    arrays[schema.OK] = np.array([[not r] for r in reasons], np.bool_)
    if all(len(v) == len(reasons) for v in sim.values()):
        for k, v in sim.items():
            arrays[k] = np.asarray(v, np.int64 if k == schema.SIM_STICKING else np.float32)
    return EpisodeLabels(str(path), card.name, fps, arrays, reasons)


def _next_poses(state: np.ndarray, waypoint: np.ndarray) -> np.ndarray:
    """``action`` at frame t: the gripper pose of frame t+1 (the commanded next pose), else the waypoint."""
    out = np.array(waypoint, np.float32, copy=True)
    nxt = np.full_like(out, np.nan)
    nxt[:-1] = state[1:, :3]
    ok = np.isfinite(nxt).all(axis=1)
    out[ok] = nxt[ok]
    return out


def _footprints_px(poses: np.ndarray, params: PushParams, camera) -> np.ndarray:
    """(T, 2K) the labelled footprint's corners in the image (NaN where the pose is)."""
    cam = camera
    fp = params.footprint
    out = np.full((len(poses), 2 * len(fp)), np.nan, np.float32)
    for t, pose in enumerate(poses):
        if np.isfinite(pose[:2]).all():
            theta = pose[2] if np.isfinite(pose[2]) else 0.0
            world = rotate(fp, theta) + pose[:2]
            out[t] = cam.project(np.column_stack([world, np.zeros(len(fp))])).ravel()
    return out


def _contacts_and_pushes(poses: np.ndarray, grippers: list, card, params: PushParams, fps: int) -> dict:
    """Per frame: the fingers' velocity, the contact, the push it belongs to and the analytic prediction."""
    t_n = len(poses)
    velocity = np.full((t_n, 2), np.nan)
    for t in range(t_n - 1):
        g, nxt = grippers[t], grippers[t + 1]
        if g is not None and nxt is not None:
            velocity[t] = [(nxt.x_m - g.x_m) * fps, (nxt.y_m - g.y_m) * fps]
    contact = np.full((t_n, 4), np.nan)
    segment = np.full((t_n, 2, 2), np.nan)
    for t, g in enumerate(grippers):
        if g is None or g.z_m >= params.height_m or not np.isfinite(poses[t, :2]).all():
            continue
        block = pusher_polygon_m(card.gripper, g.x_m, g.y_m, g.theta_rad)
        found = find_contact(params.footprint, poses[t], block, disc_radius_m=params.disc_radius_m, segment=True)
        if found is None:
            continue
        # touching and pressing: the fingers came into the object to this frame, or go on into it
        n = rotate(found[1], np.nan_to_num(poses[t, 2]))[0]
        moves = [velocity[i] for i in (t - 1, t) if 0 <= i < t_n and np.isfinite(velocity[i]).all()]
        if any(float(n @ v) > 1e-4 for v in moves):
            contact[t] = [*found[0], *found[1]]
            if found[2] is not None:
                segment[t] = found[2]
    # the analytic prediction: nominal centre of mass and friction, in the object's frame
    theta = np.nan_to_num(poses[:, 2])
    com = np.asarray(params.com_m)
    r = contact[:, :2] - com
    v_obj = rotate(velocity, -theta)
    pushed = pushed_twist(r, contact[:, 2:], v_obj, params.c_m, params.mu_pusher, segment - com)
    origin_twist = twist_at(pushed.twist, np.tile(com, (t_n, 1)))
    twist = np.column_stack([rotate(origin_twist[:, :2], theta), origin_twist[:, 2]])
    cone = np.concatenate([rotate(pushed.cone[:, 0], theta), rotate(pushed.cone[:, 1], theta)], axis=1)
    # the pushes: runs of frames in contact
    index = np.full(t_n, -1, np.int64)
    push_params = np.full((t_n, 4), np.nan)
    touching = np.isfinite(contact).all(axis=1)
    lowered = np.array([g is not None and g.z_m < params.height_m for g in grippers])
    k, t = 0, 0
    while t < t_n:
        if not touching[t]:
            t += 1
            continue
        end = t  # one push: contact frames until the fingers lift (a contact lost and found on the way stays in)
        while end + 1 < t_n and lowered[end + 1] and (touching[end + 1:] & np.cumprod(lowered[end + 1:]).astype(bool)).any():
            end += 1
        while not touching[end]:
            end -= 1
        run = slice(t, end + 1)
        v = v_obj[run]
        pressing = np.einsum("ij,ij->i", np.nan_to_num(v), np.nan_to_num(contact[run, 2:])) > 1e-4
        v = v[pressing]  # the frames the fingers move on into the object (not the stop before the lift)
        mean = v.mean(axis=0) if len(v) else np.full(2, np.nan)
        speed = float(np.linalg.norm(v, axis=1).mean()) if len(v) else math.nan
        index[run] = k
        push_params[run] = [*contact[t, :2], math.atan2(mean[1], mean[0]), speed]
        k += 1
        t = end + 1
    mode = np.where(touching, pushed.mode, NO_CONTACT)
    return {schema.PUSHER_VELOCITY: velocity.astype(np.float32), schema.LOWERED: lowered[:, None],
            schema.CONTACT: contact.astype(np.float32),
            schema.PUSH_INDEX: index[:, None], schema.PUSH_PARAMS: push_params.astype(np.float32),
            schema.MODE: mode.astype(np.int64)[:, None], schema.TWIST: twist.astype(np.float32),
            schema.CONE: cone.astype(np.float32)}
