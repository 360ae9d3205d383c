"""``GraphDLODataset``: GraphDLO's inputs and targets from any LeRobot v3.0 dataset with rope nodes.

A sample at frame t of an episode, all float32 and normalised as stored:

- ``nodes`` (N, 2): X^t
- ``grasp`` (N,): one-hot of the grasped node g^t (all zero when nothing is held)
- ``actions`` (T+1, 3): a^{t:t+T}
- ``opening`` (T+1,): the gripper's opening each action leads to, when the dataset's state has it
- ``z`` (T+1,): the gripper's height each action leads to (0 on the plate, 1 lifted), when the
  dataset's action has a fourth value (gripflow's rope datasets from labeller rope/4 on)
- ``target`` (T, N, 2): X^{t+1:t+T+1}
- ``previous`` (N, 2): X^{t-1}, the frame before (X^t itself at an episode's start or after a frame
  that is not usable, flagged or without nodes; with ``require_ok=False`` only the latter), so a model
  can see how the rope is moving

Windows never cross an episode's end; with ``require_ok`` a window touching a
flagged frame is left out. Splits are by episode, deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.rope import schema as rope_schema
from gripflow.datasets.lerobot_reader import DatasetError, read_columns, read_info

__all__ = ["GraphDLODataset", "GraphDLOFeatures", "collate_batches"]


@dataclass(frozen=True)
class GraphDLOFeatures:
    """Which dataset features hold the model's inputs (defaults: gripflow's names).

    Set ``ok`` or ``grasp_node`` to None for datasets without them. ``state``
    (the gripper pose at t, x, y, θ first, then the opening) is optional: it is
    read when the dataset has it; its pose serves the baselines, and its fourth
    column, the gripper's opening, gives samples an ``opening`` key.
    """

    nodes: str = rope_schema.NODES
    action: str = rope_schema.ACTION
    grasp_node: str | None = rope_schema.GRASP_NODE
    ok: str | None = rope_schema.OK
    state: str | None = rope_schema.STATE


def collate_batches(batch):
    """``collate_fn`` for a DataLoader over :meth:`GraphDLODataset.__getitems__`: batches are already whole."""
    return batch


class GraphDLODataset:
    """Windows of rope states, grasps and actions for rope-dynamics models.

    Parameters
    ----------
    root : str or Path
        A LeRobot v3.0 dataset.
    horizon : int
        T, the steps predicted.
    split : {"train", "val", "all"}
    episodes : sequence of int, optional
        Use exactly these episodes (overrides ``split``).
    require_ok : bool
        Leave out windows that touch a flagged frame.
    partial_targets : bool
        Keep windows whose start X^t is usable but some later frames are not;
        those target steps are NaN (mask them in the loss). Training on these
        uses every labelled frame; evaluation should not.
    features : GraphDLOFeatures
    val_share : float
        Share of episodes held out for "val" (at least one when there are two or more).
    seed : int
        Seeds the episode split.
    """

    def __init__(self, root: str | Path, *, horizon: int = 10, split: str = "train", episodes=None,
                 require_ok: bool = True, features: GraphDLOFeatures = GraphDLOFeatures(), val_share: float = 0.2,
                 seed: int = 0, partial_targets: bool = False):
        import torch  # noqa: F401  (fail here, not in a worker, when torch is missing)

        if horizon < 1:
            raise ValueError(f"horizon must be at least 1, got {horizon}")
        if split not in ("train", "val", "all"):
            raise ValueError(f"split must be 'train', 'val' or 'all', got {split!r}")
        self.root, self.horizon, self.features = Path(root), int(horizon), features
        info = read_info(root)
        wanted = [features.nodes, features.action] + [f for f in (features.grasp_node, features.ok) if f]
        missing = [f for f in wanted if f not in info["features"]]
        if missing:
            raise DatasetError(f"{root}: missing features {', '.join(missing)}; it has "
                               f"{', '.join(sorted(info['features']))} (set GraphDLOFeatures to its names)")
        if info["features"][features.nodes].get("shape", [0])[-1] % 2:
            raise DatasetError(f"{root}: feature {features.nodes} has shape {info['features'][features.nodes]['shape']}"
                               f"; rope nodes must be a flat vector of 2N values (x0, y0, x1, y1, ...)")
        with_state = bool(features.state) and features.state in info["features"]
        cols = read_columns(root, wanted + ["episode_index"] + ([features.state] if with_state else []))
        self.info = info
        state = cols[features.state] if with_state else None
        self.state = state[:, :3].astype(np.float32, copy=False) if with_state else None
        # the opening each action leads to (the next frame's, as the action is the next frame's pose)
        self.opening = None
        if with_state and state.shape[1] >= 4:
            ep = cols["episode_index"].ravel()
            now = state[:, 3].astype(np.float32)
            nxt = np.append(now[1:], now[-1:])
            self.opening = np.where(np.append(ep[1:] == ep[:-1], False), nxt, now)
        self.nodes = cols[features.nodes].astype(np.float32, copy=False).reshape(len(cols["episode_index"]), -1, 2)
        action = cols[features.action]
        self.actions = action[:, :3].astype(np.float32, copy=False)
        # the height each action leads to: the action is the next frame's pose, z its fourth value (named
        # "z" where the dataset names its values: another dataset's fourth value is not taken for it)
        names = info["features"][features.action].get("names")
        names = names.get("axes", names.get("motors")) if isinstance(names, dict) else names
        fourth_is_z = not names or len(names) < 4 or names[3] == "z"
        self.z = action[:, 3].astype(np.float32) if action.ndim == 2 and action.shape[1] >= 4 and fourth_is_z \
            else None
        self.grasp_index = cols[features.grasp_node].ravel().astype(np.int64) if features.grasp_node else None
        ok = cols[features.ok].ravel().astype(bool) if features.ok and require_ok else np.ones(len(self.nodes), bool)
        ok &= np.isfinite(self.nodes).all(axis=(1, 2))
        self.partial_targets = bool(partial_targets)
        if partial_targets:  # a frame that may not serve as a target is NaN, so the loss can mask it
            self.nodes = np.where(ok[:, None, None], self.nodes, np.float32(np.nan))
        episode = cols["episode_index"].ravel()
        self.episode_index = episode
        # the frame before each one, where it is usable and of the same episode (else the frame itself)
        here = np.arange(len(episode))
        before = np.maximum(here - 1, 0)
        seen = (here > 0) & ok[before] & (episode[before] == episode)
        self.previous_index = np.where(seen, before, here)
        self.episodes = self._select(np.unique(episode), split, episodes, val_share, seed)
        self.starts = self._windows(episode, ok)
        if len(self.starts) == 0:
            longest = int(np.bincount(episode).max()) if len(episode) else 0
            if longest <= horizon:
                raise DatasetError(f"{root}: no window of horizon {horizon} fits (longest episode: {longest} frames); "
                                   f"choose a horizon below {longest}")
            chosen = np.isin(episode, self.episodes)
            raise DatasetError(f"{root}: no window of horizon {horizon} in the {len(self.episodes)} {split} episodes "
                               f"has every frame usable ({int((ok & chosen).sum())} of {int(chosen.sum())} frames "
                               f"are); pass require_ok=False, a shorter horizon or more episodes")

    @staticmethod
    def _select(all_eps: np.ndarray, split: str, episodes, val_share: float, seed: int) -> np.ndarray:
        if episodes is not None:
            chosen = np.asarray(sorted(episodes), dtype=np.int64)
            unknown = sorted(set(chosen.tolist()) - set(all_eps.tolist()))
            if unknown:
                raise DatasetError(f"episodes {unknown} are not in the dataset (it has {len(all_eps)})")
            return chosen
        if split == "all" or len(all_eps) < 2:
            return all_eps
        order = np.random.default_rng(seed).permutation(all_eps)
        n_val = max(1, int(round(val_share * len(all_eps))))
        return np.sort(order[:n_val] if split == "val" else order[n_val:])

    def _windows(self, episode: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """Start frames t whose window [t, t+T] lies inside one chosen episode and is all usable
        (with ``partial_targets``: whose X^t and at least one target step are)."""
        T = self.horizon
        n = len(episode)
        if n <= T:
            return np.zeros(0, np.int64)
        t = np.arange(n - T)
        same = episode[t] == episode[t + T]  # episodes are contiguous, so equal ends mean one episode
        bad = np.concatenate([[0], np.cumsum(~ok)])
        if self.partial_targets:
            clean = ok[t] & (bad[t + T + 1] - bad[t + 1] < T)
        else:
            clean = bad[t + T + 1] - bad[t] == 0
        actions_ok = np.isfinite(self.actions).all(axis=1)
        if self.opening is not None:
            actions_ok &= np.isfinite(self.opening)
        if self.z is not None:
            actions_ok &= np.isfinite(self.z)
        bad_a = np.concatenate([[0], np.cumsum(~actions_ok)])
        clean &= bad_a[t + T + 1] - bad_a[t] == 0
        chosen = np.isin(episode[t], self.episodes)
        return t[same & clean & chosen].astype(np.int64)

    @property
    def has_opening(self) -> bool:
        """Whether samples carry ``opening`` (the dataset's state has the gripper's opening)."""
        return self.opening is not None

    @property
    def has_z(self) -> bool:
        """Whether samples carry ``z`` (the dataset's action has the gripper's height)."""
        return self.z is not None

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[1])

    def gripper_at_start(self, indices) -> np.ndarray | None:
        """(B, 3) gripper pose (x, y, θ/π) at each window's first frame, or None without a state feature."""
        if self.state is None:
            return None
        return self.state[self.starts[np.asarray(indices, dtype=np.int64)]]

    def __len__(self) -> int:
        return len(self.starts)

    def __getitems__(self, indices) -> dict:
        """A whole batch at once: dict of tensors with a leading batch axis."""
        import torch

        t = self.starts[np.asarray(indices, dtype=np.int64)]
        T, n_nodes = self.horizon, self.nodes.shape[1]
        steps = t[:, None] + np.arange(1, T + 1)
        grasp = np.zeros((len(t), n_nodes), np.float32)
        if self.grasp_index is not None:
            g = self.grasp_index[t]
            held = g >= 0
            grasp[np.flatnonzero(held), g[held]] = 1.0
        out = {"nodes": torch.from_numpy(self.nodes[t]), "grasp": torch.from_numpy(grasp),
               "actions": torch.from_numpy(self.actions[t[:, None] + np.arange(T + 1)]),
               "target": torch.from_numpy(self.nodes[steps]),
               "previous": torch.from_numpy(self.nodes[self.previous_index[t]])}
        if self.opening is not None:
            out["opening"] = torch.from_numpy(self.opening[t[:, None] + np.arange(T + 1)])
        if self.z is not None:
            out["z"] = torch.from_numpy(self.z[t[:, None] + np.arange(T + 1)])
        return out

    def __getitem__(self, index) -> dict:
        if not isinstance(index, (int, np.integer)):  # a batch of indices (a BatchSampler with batch_size=None)
            return self.__getitems__(index)
        if not -len(self) <= index < len(self):
            raise IndexError(f"window {index} out of range for {len(self)} windows")
        return {k: v[0] for k, v in self.__getitems__([index % len(self)]).items()}
