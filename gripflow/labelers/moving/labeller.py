"""The moving-object task's labeller, as ``gripflow label`` sees it."""

from __future__ import annotations

import numpy as np

from gripflow.datasets.moving import schema
from gripflow.datasets.moving.paths import KINDS
from gripflow.labelers.labeller import Labeller
from gripflow.labelers.labels import EpisodeLabels
from gripflow.labelers.moving.episode import LABELLER_VERSION, label_episode

__all__ = ["MovingLabeller"]


class MovingLabeller(Labeller):
    """Each step of a recorded episode as a LeRobot row: the observed pose, the true pose, the path, the controller's
    prediction and grasp, ``next.success``."""

    kind = "moving"
    version = LABELLER_VERSION
    video = schema.VIDEO
    needs_calibration = False
    rows_name = "steps"

    def options(self, card) -> tuple:
        return ()

    def label(self, path, calibration, images=None) -> EpisodeLabels:
        return label_episode(path, images=images)

    def features(self, labelled, camera):
        return schema.moving_features(camera.height_px, camera.width_px)

    def task_text(self, labels: EpisodeLabels) -> str:
        kind = KINDS[int(round(float(labels.arrays[schema.PATH][0, 0])))]
        return f"track and grasp an object moving on a {kind} path ({labels.card_name})"

    def summarise(self, labelled) -> dict:
        out: dict = {}
        for lab in labelled:
            kind = KINDS[int(round(float(lab.arrays[schema.PATH][0, 0])))]
            d = out.setdefault(kind, {"episodes": 0, "steps": 0, "observations": 0, "successes": 0,
                                      "noise_mm": 0.0})
            d["episodes"] += 1
            d["steps"] += lab.frames
            seen = lab.arrays[schema.OBSERVED][:, 0]
            d["observations"] += int(seen.sum())
            d["successes"] += int(lab.arrays[schema.SUCCESS].any())
            # against the truth when each observation was made (it arrived its latency later)
            rows = np.nonzero(seen)[0]
            made = rows - np.rint(lab.arrays[schema.AGE][rows, 0] * lab.fps).astype(np.int64)
            rows, made = rows[made >= 0], made[made >= 0]
            err = lab.arrays[schema.OBSERVED_POSE][rows, :2] - lab.arrays[schema.TRUE_POSE][made, :2]
            d["noise_mm"] += float(np.sqrt((err ** 2).sum(axis=1).mean()) * 1000) if len(err) else 0.0
        return out

    def describe(self, details: dict) -> list[str]:
        return [f"{kind}: {d['episodes']} episodes, {d['steps']} steps, {d['observations']} observations "
                f"(rms error {d['noise_mm'] / max(d['episodes'], 1):.1f} mm), "
                f"{d['successes'] / max(d['episodes'], 1):.0%} grasped" for kind, d in details.items()]

    def provenance(self, card) -> dict:
        from dataclasses import asdict

        from gripflow.datasets.card import card_to_dict

        return {"moving": {"env": "gripflow/MovingGraspCloudGripper-v0", "motion": asdict(card.motion),
                           "split": card.grasp_objects.split, "card": card_to_dict(card)}}
