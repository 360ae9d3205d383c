"""One recorded moving-object episode as dataset rows: step t's observation, the truth and the controller's choice.

The workcell wrote everything a row needs on ``/sim/moving/*`` (:mod:`gripflow.envs.moving_record`);
this reads it back into :mod:`gripflow.datasets.moving.schema`'s features. A row whose base image
cannot be decoded keeps its numbers and is flagged (``label.ok`` false, with the reason); an episode
without the workcell's record (another task's, a real robot's) fails with its reason.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gripflow.datasets.card import card_from_dict
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.moving import schema
from gripflow.errors import EpisodeError
from gripflow.labelers.labeller import frames_with_images
from gripflow.labelers.labels import EpisodeLabels

__all__ = ["LABELLER_VERSION", "RECORDED", "label_episode"]

#: Bump when the labels the same inputs give change: cached labels of another version are relabelled.
LABELLER_VERSION = "moving/1"
#: what the workcell records on every frame (``/sim/<name>``), by feature, with its width
RECORDED = {schema.STATE: ("moving/state", 7), schema.OBSERVED_POSE: ("moving/observed_pose", 3),
            schema.OBSERVED: ("moving/observed", 1), schema.AGE: ("moving/age_s", 1),
            schema.ACTION: ("moving/action", 5), schema.TRUE_POSE: ("moving/true_pose", 4),
            schema.PATH: ("moving/path", 10), schema.CARRIED: ("moving/carried", 1),
            schema.PREDICTED: ("moving/predicted", 3), schema.GRASP: ("moving/grasp", 5),
            schema.SUCCESS: ("moving/success", 1)}
BOOLS = (schema.OBSERVED, schema.CARRIED, schema.SUCCESS)


def label_episode(path: str | Path, *, images=None) -> EpisodeLabels:
    """The rows of one moving-object episode, one per step (:mod:`gripflow.datasets.moving.schema`).

    Raises
    ------
    EpisodeError
        When the episode is not a moving-object episode, or lacks the workcell's record on some frame.
    """
    with open_episode(path) as ep:
        header = ep.header
        if header.kind != "moving":
            raise EpisodeError(path, f"a {header.kind} episode, not a moving-object episode (`gripflow collect` on "
                                     "a moving card)")
        card = card_from_dict(header.card)
        cols: dict[str, list] = {name: [] for name in RECORDED}
        reasons = []
        for t, (frame, _image, error) in enumerate(frames_with_images(ep, images)):
            missing = [topic for topic, _ in RECORDED.values() if topic not in frame.sim]
            if missing:
                raise EpisodeError(path, f"frame {t}: no {', '.join('/sim/' + m for m in missing)}; moving-object "
                                         "episodes are labelled from the workcell's own record (`gripflow collect`)")
            for name, (topic, width) in RECORDED.items():
                value = np.asarray(frame.sim[topic], np.float64).reshape(-1)
                if value.shape != (width,):
                    raise EpisodeError(path, f"frame {t}: /sim/{topic} holds {value.size} numbers, not {width}")
                cols[name].append(value)
            reasons.append(error)
    if not reasons:
        raise EpisodeError(path, "no frames: the episode recorded no step")
    arrays = {name: (np.asarray(v) > 0.5 if name in BOOLS else np.asarray(v, np.float32)) for name, v in cols.items()}
    arrays[schema.OK] = np.array([[not r] for r in reasons], bool)
    return EpisodeLabels(str(path), card.name, header.fps, arrays, reasons)
