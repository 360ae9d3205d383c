"""``GQCNNDataset``: Dex-Net 2.0 tensors as a PyTorch dataset, split image-wise or object-wise, with Dex-Net's
augmentations.

Each item is ``{"depth": (1, 32, 32) float32 m, "pose": (1,) float32 gripper depth m, "label": int64,
"quality": float32 robust Ferrari–Canny}``; the label is ``robust_ferrari_canny > 0.002``.

Splits (the share ``val_share`` of the images or of the objects, drawn with ``seed``):
``split_mode="image"`` holds out whole depth images (every grasp of a held-out image is in
validation), ``"object"`` holds out whole objects, so validation objects are never seen in training.

Augmentations (training only, ``augment=True``), after Dex-Net 2.0:

- symmetrisation: the parallel-jaw grasp is the same grasp turned by 180° (its jaws swapped) and
  mirrored about its axis, so the crop is rotated by 180° and/or flipped top to bottom at random;
- multiplicative gamma noise on the depth (shape ``gamma_shape``, mean 1), the image and the gripper
  depth scaled alike;
- Gaussian-process depth noise: a coarse grid of N(0, ``gp_sigma_m``²) values (one per
  ``gp_rescale`` pixels) upsampled smoothly and added, with probability ``gp_probability``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from gripflow.datasets.grasp.dexnet import POSITIVE_THRESHOLD, read_dexnet
from gripflow.errors import DatasetError

__all__ = ["GQCNNDataset", "gqcnn_fields", "split_indices"]


def gqcnn_fields(root: str | Path) -> dict[str, np.ndarray]:
    """Dex-Net's fields of a LeRobot grasp dataset (``gripflow label``'s), in memory, as the export writes them."""
    from gripflow.datasets.grasp import schema
    from gripflow.datasets.grasp.export import dexnet_fields
    from gripflow.datasets.lerobot_reader import read_columns, read_info

    feats = read_info(root)["features"]
    missing = [k for k in schema.REQUIRED if k not in feats]
    if missing:
        raise DatasetError(f"{root}: not a grasp dataset (no {', '.join(missing)}); `gripflow label` makes one "
                           "from grasp episodes")
    return dexnet_fields(read_columns(root, [*schema.REQUIRED, "episode_index"]))


def split_indices(groups: np.ndarray, val_share: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, val) row indices: whole groups (images or objects) go to validation, ``val_share`` of them."""
    groups = np.asarray(groups)
    ids = np.unique(groups)
    rng = np.random.default_rng(seed)
    n_val = int(round(len(ids) * val_share))
    if val_share > 0 and len(ids) > 1:
        n_val = min(max(n_val, 1), len(ids) - 1)
    val_ids = rng.choice(ids, size=n_val, replace=False) if n_val else np.array([], ids.dtype)
    val = np.isin(groups, val_ids)
    return np.flatnonzero(~val), np.flatnonzero(val)


class GQCNNDataset:
    """Datapoints of a Dex-Net tensor directory (made by ``gripflow export dexnet`` or by Dex-Net itself).

    Parameters
    ----------
    root : str, Path or mapping
        A tensor directory, or its fields already in memory (:func:`gqcnn_fields` of a grasp dataset).
    split : {"train", "val", "all"}
    split_mode : {"image", "object"}
    val_share : float
    seed : int
        Draws the split; the augmentations draw from ``seed + 1`` (in a DataLoader worker, from the
        worker's own seed, so that workers do not repeat each other).
    augment : bool
        Dex-Net's augmentations on each item drawn (training).
    """

    def __init__(self, root, *, split: str = "train", split_mode: str = "image", val_share: float = 0.2,
                 seed: int = 0, augment: bool = False, gamma_shape: float = 1000.0, gp_sigma_m: float = 0.005,
                 gp_rescale: int = 8, gp_probability: float = 0.5):
        if split not in ("train", "val", "all"):
            raise ValueError(f"split must be 'train', 'val' or 'all', got {split!r}")
        if split_mode not in ("image", "object"):
            raise ValueError(f"split_mode must be 'image' or 'object', got {split_mode!r}")
        data = root if isinstance(root, Mapping) else read_dexnet(root)
        self.root = None if isinstance(root, Mapping) else Path(root)
        self.depth = np.ascontiguousarray(data["depth_ims_tf_table"][..., 0], dtype=np.float32)
        self.pose = np.ascontiguousarray(data["hand_poses"][:, 2:3], dtype=np.float32)
        self.quality = np.asarray(data["robust_ferrari_canny"], dtype=np.float32)
        self.labels = (self.quality > POSITIVE_THRESHOLD).astype(np.int64)
        self.objects = np.asarray(data["obj_labels"])
        self.images = np.asarray(data["image_labels"])
        if len(self.labels) == 0:
            raise DatasetError(f"{root}: holds no datapoints")
        groups = self.objects if split_mode == "object" else self.images
        train, val = split_indices(groups, val_share, seed)
        self.rows = {"train": train, "val": val, "all": np.arange(len(self.labels))}[split]
        self.split, self.split_mode, self.augment = split, split_mode, augment
        self.gamma_shape, self.gp_sigma_m, self.gp_rescale, self.gp_probability = \
            gamma_shape, gp_sigma_m, int(gp_rescale), gp_probability
        self._rng = np.random.default_rng(seed + 1)

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def positive_share(self) -> float:
        return float(self.labels[self.rows].mean()) if len(self.rows) else float("nan")

    def normalisation(self, *, subtract: bool = False) -> dict[str, float]:
        """Mean and std of the depth pixels (minus the gripper depth with ``subtract``) and of the gripper depth
        over this split (the network's input scaling)."""
        d, p = self.depth[self.rows], self.pose[self.rows]
        if subtract:
            d = d - p[:, :, None]
        return {"depth_mean": float(d.mean()), "depth_std": float(d.std() + 1e-8), "pose_mean": float(p.mean()),
                "pose_std": float(p.std() + 1e-8)}

    def arrays(self, indices) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(depth (B, 32, 32), pose (B, 1), labels (B,)) of the split's ``indices``, augmented when asked."""
        rows = self.rows[np.asarray(indices, dtype=np.int64)]
        depth, pose = self.depth[rows].copy(), self.pose[rows].copy()
        if self.augment:
            self._worker_rng()
            depth, pose = self._augmented(depth, pose)
        return depth, pose, self.labels[rows]

    def _worker_rng(self) -> None:
        """In a DataLoader worker, draw from that worker's seed (each worker starts with a copy of this object)."""
        import sys

        if "torch" not in sys.modules:
            return
        import torch.utils.data

        info = torch.utils.data.get_worker_info()
        if info is not None and getattr(self, "_worker", None) != info.id:
            self._rng, self._worker = np.random.default_rng(info.seed % 2**63), info.id

    def _augmented(self, depth: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import cv2

        rng = self._rng
        b = len(depth)
        turn = rng.random(b) < 0.5
        depth[turn] = depth[turn, ::-1, ::-1]
        flip = rng.random(b) < 0.5
        depth[flip] = depth[flip, ::-1, :]
        if self.gamma_shape > 0:
            scale = rng.gamma(self.gamma_shape, 1.0 / self.gamma_shape, size=b).astype(np.float32)
            depth *= scale[:, None, None]
            pose *= scale[:, None]
        if self.gp_sigma_m > 0:
            h, w = depth.shape[1:]
            gh, gw = max(1, h // self.gp_rescale), max(1, w // self.gp_rescale)
            for i in np.flatnonzero(rng.random(b) < self.gp_probability):
                grid = rng.normal(0.0, self.gp_sigma_m, (gh, gw)).astype(np.float32)
                depth[i] += cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        return np.ascontiguousarray(depth), pose

    def __getitem__(self, i: int) -> dict:
        import torch

        if not -len(self) <= i < len(self):
            raise IndexError(f"datapoint {i} out of range for {len(self)}")
        depth, pose, label = self.arrays([i % len(self)])
        return {"depth": torch.from_numpy(depth[0][None]), "pose": torch.from_numpy(pose[0]),
                "label": torch.tensor(int(label[0])), "quality": torch.tensor(self.quality[self.rows[i]])}
