"""``StepDataset``: an RL dataset's steps as (observation vector, action) pairs, split by episode.

The observation vector is what the environment's low-dimensional observation holds, flattened:
``observation.state`` (7) then ``observation.environment_state`` (8 per object), the order
:func:`obs_vector` gives a live observation. Episodes are held out whole (``val_share`` of them,
drawn by ``seed``), so no step of a validation episode is trained on; ``successful_only`` keeps the
episodes that lifted an object (filtered behaviour cloning), the default. Each step also carries the
action taken the step before (zeros on an episode's first step), which a policy that remembers its own
last action is conditioned on.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.lerobot_reader import DatasetError, read_columns, read_dataset_kind, read_info
from gripflow.datasets.rl import schema

__all__ = ["StepDataset", "obs_vector", "previous_actions"]


def obs_vector(obs: dict) -> np.ndarray:
    """(7 + 8K,) float32: a live observation's ``state`` and ``objects`` flattened, as the dataset stores them
    (the newest frame of a frame-stacked observation)."""
    state = np.asarray(obs["state"], np.float32)
    objects = np.asarray(obs["objects"], np.float32)
    if state.ndim == 2:
        state, objects = state[-1], objects[-1]
    return np.concatenate([state.reshape(-1), objects.reshape(-1)])


def previous_actions(actions: np.ndarray, first: np.ndarray) -> np.ndarray:
    """(N, 5): each step's previous action in its episode, zeros where ``first`` (N,) bool marks an episode's
    first step; ``actions`` (N, 5) in episode order."""
    prev = np.zeros_like(actions)
    prev[1:] = actions[:-1]
    prev[first] = 0.0
    return prev


@dataclass
class StepDataset:
    """(observation, action) pairs of an RL dataset's ``split`` ("train", "val" or "all").

    Attributes
    ----------
    obs : (N, 7 + 8K) float32
    actions : (N, 5) float32
    prev_actions : (N, 5) float32
        The action of the episode's previous step (zeros on its first).
    episodes : (N,) int64
        Each row's episode index.
    max_objects : int
        K, the objects the observation describes.
    """

    obs: np.ndarray
    actions: np.ndarray
    prev_actions: np.ndarray
    episodes: np.ndarray
    max_objects: int
    val_episodes: tuple[int, ...]

    @classmethod
    def load(cls, root: str | Path, *, split: str = "train", val_share: float = 0.2, seed: int = 0,
             successful_only: bool = True) -> "StepDataset":
        """Read ``root``'s steps.

        Raises
        ------
        DatasetError
            When ``root`` is not an RL dataset, or its split has no steps.
        """
        info = read_info(root)
        kind = read_dataset_kind(root, info)
        if kind != "rl":
            raise DatasetError(f"{root}: a {kind} dataset; behaviour cloning trains on an rl dataset "
                               "(`gripflow collect` on an rl card, then `gripflow label`)")
        missing = [k for k in schema.REQUIRED if k not in info["features"]]
        if missing:
            raise DatasetError(f"{root}: no {', '.join(missing)} in meta/info.json; label it again with `gripflow label`")
        cols = read_columns(root, [schema.STATE, schema.ENV_STATE, schema.ACTION, schema.SUCCESS, "episode_index",
                                   "frame_index"])
        ep = np.asarray(cols["episode_index"], np.int64).reshape(-1)
        first = np.asarray(cols["frame_index"], np.int64).reshape(-1) == 0
        episodes = np.unique(ep)
        rng = np.random.default_rng(seed)
        n_val = int(round(len(episodes) * val_share)) if split != "all" else 0
        if split != "all" and len(episodes) > 1:
            n_val = min(max(n_val, 1), len(episodes) - 1)
        val = np.sort(rng.permutation(episodes)[:n_val])
        keep = np.ones(len(ep), bool)
        if split == "train":
            keep &= ~np.isin(ep, val)
        elif split == "val":
            keep &= np.isin(ep, val)
        if successful_only:
            success = np.asarray(cols[schema.SUCCESS]).reshape(-1).astype(bool)
            won = np.unique(ep[success])
            keep &= np.isin(ep, won)
        if not keep.any():
            raise DatasetError(f"{root}: no {'successful ' if successful_only else ''}steps in its {split} split "
                               f"({len(episodes)} episodes, {n_val} held out); record more episodes")
        obs = np.concatenate([np.asarray(cols[schema.STATE], np.float32).reshape(len(ep), -1),
                              np.asarray(cols[schema.ENV_STATE], np.float32).reshape(len(ep), -1)], axis=1)
        k = (obs.shape[1] - 7) // 8
        actions = np.asarray(cols[schema.ACTION], np.float32).reshape(len(ep), -1)
        prev = previous_actions(actions, first)
        return cls(obs[keep], actions[keep], prev[keep], ep[keep], k, tuple(int(v) for v in val))

    def __len__(self) -> int:
        return len(self.actions)
