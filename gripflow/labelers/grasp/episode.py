"""Labelling one grasp scene: its episode's one frame becomes a row per sampled grasp.

The depth frame and the truth (``/sim/objects``: poses, kinds, sizes, meshes by reference,
masses) are all the labeller reads; the depth camera's model comes from the episode's
header, so no calibration is needed. The scene's base image is handed to the video encoder
once per row. A scene whose objects never came to rest (the workcell's "unphysical" episode)
or where no grasp survives sampling fails with its reason, and the run goes on.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.card import card_from_dict
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.grasp import schema
from gripflow.errors import EpisodeError
from gripflow.labelers.grasp.robust import GraspNoise
from gripflow.labelers.grasp.sampling import Gripper
from gripflow.labelers.grasp.scene import label_scene
from gripflow.labelers.labeller import frames_with_images
from gripflow.labelers.labels import EpisodeLabels

__all__ = ["LABELLER_VERSION", "GraspParams", "label_episode"]

#: Bump when the labels the same inputs give change: cached labels of another version are relabelled.
LABELLER_VERSION = "grasp/1"
CROP_OUTSIDE = "the grasp's 96 px crop reaches outside the depth image (its border is repeated)"


@dataclass(frozen=True)
class GraspParams:
    """The labeller's settings for one card: the gripper, the grasps per scene, Dex-Net's noise."""

    gripper: Gripper
    per_scene: int
    noise: GraspNoise = GraspNoise()

    @classmethod
    def from_card(cls, card) -> "GraspParams":
        g = card.grasps
        return cls(Gripper(max_width_m=g.max_width_m, finger_thickness_m=g.finger_thickness_m,
                           finger_width_m=g.finger_width_m, mu=g.mu), g.per_scene,
                   GraspNoise(grasp_sigma_m=g.grasp_sigma_m, object_sigma_m=g.object_sigma_m))


def label_episode(path: str | Path, *, params: GraspParams | None = None, images=None) -> EpisodeLabels:
    """Sample and label the grasps of one grasp scene episode (rows: its grasps, in sampling order).

    ``images(image)``, when given, hears the scene's base image once per row.

    Raises
    ------
    EpisodeError
        When the episode is not a settled grasp scene, or no grasp can be sampled on it.
    """
    with open_episode(path) as ep:
        header = ep.header
        if header.kind != "grasp":
            raise EpisodeError(path, f"a {header.kind} episode, not a grasp scene")
        card = card_from_dict(header.card)
        params = params or GraspParams.from_card(card)
        if ep.summary.status == "unphysical":
            raise EpisodeError(path, f"the scene never settled: {ep.summary.reason}")
        camera = header.cameras.get("depth")
        if camera is None:
            raise EpisodeError(path, "no depth camera in the header; grasp scenes are labelled from its frame")
        frames = list(frames_with_images(ep))
    if frames and "trial/phase" in frames[0][0].sim:
        raise EpisodeError(path, "a physical grasp trial (`gripflow trial`), not a scene: its outcome is its label")
    if len(frames) != 1:
        raise EpisodeError(path, f"{len(frames)} frames; a grasp scene has exactly one")
    frame, image, error = frames[0]
    if "depth" not in frame.images:
        raise EpisodeError(path, "the scene's frame has no depth image (/camera/depth/image)")
    missing = [k for k in ("objects/pose_m", "objects/kind", "objects/dims_m", "objects/urdf", "objects/mass_kg")
               if k not in frame.sim]
    if missing:
        raise EpisodeError(path, f"no simulator truth {', '.join(missing)}: grasps are labelled on the scene's "
                                 "known objects (recorded by `gripflow collect`)")
    try:
        depth_mm = frame.images["depth"].decode()
    except ValueError as exc:
        raise EpisodeError(path, f"unreadable depth image ({exc})") from None
    rng = np.random.default_rng([int(header.seed), int(header.episode_index), 0x67726173])
    res = label_scene(dict(frame.sim), depth_mm, camera, params.gripper, rng, per_scene=params.per_scene,
                      noise=params.noise)
    if res.count == 0:
        why = [f"object {i}: {r}" for i, r in res.skipped.items()]
        why += [f"{n} samples {r}" for r, n in sorted(res.rejected.items(), key=lambda kv: -kv[1]) if n]
        raise EpisodeError(path, "no grasp could be sampled (" + "; ".join(why or ["no objects"]) + ")")
    n = res.count
    rows = dict(res.rows)
    if images is not None:
        for _ in range(n):
            images(image)
    reasons = [error or ("" if ok else CROP_OUTSIDE) for ok in rows[schema.OK].ravel()]
    if error:
        rows[schema.OK] = np.zeros((n, 1), bool)
    return EpisodeLabels(str(path), card.name, header.fps, rows, reasons)
