"""One recorded RL episode as dataset rows: step t's observation, action and what followed.

The environment wrote everything a row needs on ``/sim/rl/*`` (:mod:`gripflow.envs.record`); this
reads it back into :mod:`gripflow.datasets.rl.schema`'s features. A row whose base image cannot be
decoded keeps its numbers and is flagged (``label.ok`` false, with the reason); an episode without
the environment's record (another task's, or a real robot's) fails with its reason.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gripflow.datasets.card import card_from_dict
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.rl import schema
from gripflow.errors import EpisodeError
from gripflow.labelers.labeller import frames_with_images
from gripflow.labelers.labels import EpisodeLabels

__all__ = ["LABELLER_VERSION", "RECORDED", "label_episode"]

#: Bump when the labels the same inputs give change: cached labels of another version are relabelled.
LABELLER_VERSION = "rl/1"
#: what the environment records on every frame (``/sim/<name>``)
RECORDED = ("rl/state", "rl/objects", "rl/action", "rl/reward", "rl/terms", "rl/terminated", "rl/truncated",
            "rl/success")


def label_episode(path: str | Path, *, images=None) -> EpisodeLabels:
    """The rows of one RL episode, one per step (:mod:`gripflow.datasets.rl.schema`).

    Raises
    ------
    EpisodeError
        When the episode is not an RL episode, or lacks the environment's record on some frame.
    """
    with open_episode(path) as ep:
        header = ep.header
        if header.kind != "rl":
            raise EpisodeError(path, f"a {header.kind} episode, not an RL episode (`gripflow collect` on an rl card)")
        card = card_from_dict(header.card)
        k = card.grasp_objects.per_scene[1]
        cols: dict[str, list] = {name: [] for name in (schema.STATE, schema.ENV_STATE, schema.ACTION, schema.REWARD,
                                                       schema.DONE, schema.SUCCESS, schema.TERMS)}
        reasons = []
        for t, (frame, image, error) in enumerate(frames_with_images(ep, images)):
            missing = [n for n in RECORDED if n not in frame.sim]
            if missing:
                raise EpisodeError(path, f"frame {t}: no {', '.join('/sim/' + m for m in missing)}; RL episodes are "
                                         "labelled from the environment's own record (recorded by `gripflow collect`)")
            s = frame.sim
            objects = np.zeros((k, 8))
            got = np.asarray(s["rl/objects"], np.float64).reshape(-1, 8)[:k]
            objects[:len(got)] = got
            cols[schema.STATE].append(np.asarray(s["rl/state"], np.float64).reshape(7))
            cols[schema.ENV_STATE].append(objects.reshape(-1))
            cols[schema.ACTION].append(np.asarray(s["rl/action"], np.float64).reshape(5))
            cols[schema.REWARD].append(float(s["rl/reward"][0]))
            cols[schema.DONE].append(bool(s["rl/terminated"][0] or s["rl/truncated"][0]))
            cols[schema.SUCCESS].append(bool(s["rl/success"][0]))
            cols[schema.TERMS].append(np.asarray(s["rl/terms"], np.float64).reshape(6))
            reasons.append(error)
    if not reasons:
        raise EpisodeError(path, "no frames: the episode recorded no step")
    n = len(reasons)
    arrays = {
        schema.STATE: np.asarray(cols[schema.STATE], np.float32),
        schema.ENV_STATE: np.asarray(cols[schema.ENV_STATE], np.float32),
        schema.ACTION: np.asarray(cols[schema.ACTION], np.float32),
        schema.REWARD: np.asarray(cols[schema.REWARD], np.float32).reshape(n, 1),
        schema.DONE: np.asarray(cols[schema.DONE], bool).reshape(n, 1),
        schema.SUCCESS: np.asarray(cols[schema.SUCCESS], bool).reshape(n, 1),
        schema.TERMS: np.asarray(cols[schema.TERMS], np.float32),
        schema.OK: np.array([[not r] for r in reasons], bool),
    }
    if not arrays[schema.DONE][-1, 0]:
        reasons[-1] = reasons[-1] or "the episode ends without done (its recording was cut short)"
        arrays[schema.OK][-1, 0] = False
    return EpisodeLabels(str(path), card.name, header.fps, arrays, reasons)
