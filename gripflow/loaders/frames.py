"""``FrameDataset``: single frames of any LeRobot v3.0 dataset, images decoded on demand.

A sample is a dict of tensors: every selected numeric feature with its shape
from ``info.json`` (float32, int64 or bool), ``episode_index``, ``frame_index``,
``timestamp``, ``index``, and each selected camera as a (C, H, W) image,
float32 in [0, 1] as LeRobot serves it (or uint8 with ``image_dtype="uint8"``),
decoded from the video only when the sample is asked for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gripflow.datasets.lerobot_reader import DatasetError, read_columns, read_episode_table, read_info

__all__ = ["FrameDataset", "numeric_features", "video_features"]

_INDEX = ("episode_index", "frame_index", "timestamp", "index")


def numeric_features(info: dict) -> list[str]:
    """The dataset's non-video, non-index features."""
    return [k for k, f in info["features"].items() if f.get("dtype") not in ("video", "image") and k not in _INDEX
            and k != "task_index"]


def video_features(info: dict) -> list[str]:
    return [k for k, f in info["features"].items() if f.get("dtype") == "video"]


def _select(root, info: dict, wanted, available: list[str], kind: str) -> list[str]:
    if wanted is None or wanted is True:
        return available
    if wanted is False:
        return []
    wanted = [wanted] if isinstance(wanted, str) else list(wanted)
    missing = [w for w in wanted if w not in available]
    if missing:
        raise DatasetError(f"{root}: missing {kind} features {', '.join(missing)}; it has {', '.join(available) or 'none'}")
    return wanted


class FrameDataset:
    """Every frame of a dataset (or of some episodes) as a ``torch.utils.data.Dataset``.

    Parameters
    ----------
    root : str or Path
    features : list of str, optional
        Numeric features to serve (default: all).
    images : bool, str or list of str
        Cameras to decode (default: all; False for none).
    episodes : sequence of int, optional
    image_dtype : {"float32", "uint8"}
    """

    def __init__(self, root: str | Path, *, features=None, images=True, episodes=None, image_dtype: str = "float32"):
        import torch  # noqa: F401

        if image_dtype not in ("float32", "uint8"):
            raise ValueError(f"image_dtype must be 'float32' or 'uint8', got {image_dtype!r}")
        self.root, self.image_dtype = Path(root), image_dtype
        self.info = info = read_info(root)
        self.features = _select(root, info, features, numeric_features(info), "numeric")
        self.cameras = _select(root, info, images, video_features(info), "video")
        cols = read_columns(root, self.features + [k for k in _INDEX if k in info["features"]])
        self.columns = cols
        episode = cols["episode_index"].ravel()
        if episodes is not None:
            unknown = sorted(set(episodes) - set(np.unique(episode).tolist()))
            if unknown:
                raise DatasetError(f"{root}: episodes {unknown} are not in the dataset")
            self.rows = np.flatnonzero(np.isin(episode, list(episodes)))
        else:
            self.rows = np.arange(len(episode))
        self._videos = None
        if self.cameras:
            from gripflow.loaders.video import VideoFrames

            table = read_episode_table(root)
            self._videos = {k: VideoFrames(self.root, k, info, table) for k in self.cameras}

    def __len__(self) -> int:
        return len(self.rows)

    def _numeric(self, rows: np.ndarray) -> dict:
        import torch

        out = {}
        for name in self.features + [k for k in _INDEX if k in self.columns]:
            f = self.info["features"].get(name, {})
            values = self.columns[name][rows]
            shape = tuple(f.get("shape", (1,)))
            out[name] = torch.from_numpy(np.ascontiguousarray(values).reshape((len(rows), *shape)))
        for k in _INDEX:  # scalars, as LeRobot serves them
            if k in out:
                out[k] = out[k].reshape(len(rows))
        return out

    def image(self, camera: str, row: int):
        """(C, H, W) tensor of one camera at one dataset row."""
        import torch

        e, f = int(self.columns["episode_index"][row, 0]), int(self.columns["frame_index"][row, 0])
        rgb = torch.from_numpy(self._videos[camera].get(e, f)).permute(2, 0, 1)
        return rgb.to(torch.float32).div_(255.0) if self.image_dtype == "float32" else rgb.contiguous()

    def __getitem__(self, i: int) -> dict:
        if not -len(self) <= i < len(self):
            raise IndexError(f"frame {i} out of range for {len(self)} frames")
        row = int(self.rows[i])
        sample = {k: v[0] for k, v in self._numeric(np.array([row])).items()}
        for cam in self.cameras:
            sample[cam] = self.image(cam, row)
        return sample

    def __getitems__(self, indices) -> list[dict]:
        """A batch as a list of samples (numeric columns gathered at once), for the default collate."""
        rows = self.rows[np.asarray(indices, dtype=np.int64)]
        numeric = self._numeric(rows)
        samples = [{k: v[j] for k, v in numeric.items()} for j in range(len(rows))]
        for cam in self.cameras:
            for j, row in enumerate(rows):
                samples[j][cam] = self.image(cam, int(row))
        return samples
