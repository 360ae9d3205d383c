"""Whole episodes of any LeRobot v3.0 dataset: numeric features as arrays, images decoded in order."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from gripflow.datasets.lerobot_reader import DatasetError, read_columns, read_episode_table, read_info, read_tasks
from gripflow.loaders.frames import _select, numeric_features, video_features

__all__ = ["Episode", "iter_episodes"]


@dataclass(frozen=True)
class Episode:
    """One episode.

    Attributes
    ----------
    index : int
        ``episode_index``.
    length : int
        Frames.
    fps : int
    task : str
    data : dict of str → ndarray
        Each numeric feature, (length, *shape) as ``info.json`` gives it (memory-mapped views).
    """

    index: int
    length: int
    fps: int
    task: str
    data: dict
    _videos: dict = field(default_factory=dict, repr=False)

    @property
    def cameras(self) -> list[str]:
        return list(self._videos)

    def images(self, camera: str | None = None) -> Iterator[np.ndarray]:
        """The camera's frames in order, (H, W, 3) uint8 RGB, decoded as they are read."""
        if not self._videos:
            raise DatasetError("this episode was read without images (pass images=True)")
        camera = camera or next(iter(self._videos))
        if camera not in self._videos:
            raise DatasetError(f"no camera {camera!r}; this episode has {', '.join(self._videos)}")
        for f in range(self.length):
            yield self._videos[camera].get(self.index, f)


def iter_episodes(root: str | Path, *, features=None, images=True, episodes=None) -> Iterator[Episode]:
    """Episodes of a dataset in index order.

    Parameters
    ----------
    features : list of str, optional
        Numeric features (default all).
    images : bool, str or list of str
        Cameras whose frames :meth:`Episode.images` can decode.
    episodes : sequence of int, optional
    """
    root = Path(root)
    info = read_info(root)
    names = _select(root, info, features, numeric_features(info), "numeric")
    cameras = _select(root, info, images, video_features(info), "video")
    cols = read_columns(root, names + ["episode_index"])
    table = read_episode_table(root)
    tasks = read_tasks(root)
    videos = {}
    if cameras:
        from gripflow.loaders.video import VideoFrames

        videos = {k: VideoFrames(root, k, info, table) for k in cameras}
    ep = cols["episode_index"].ravel()
    wanted = sorted(table) if episodes is None else sorted(episodes)
    unknown = sorted(set(wanted) - set(table))
    if unknown:
        raise DatasetError(f"{root}: episodes {unknown} are not in the dataset (it has {len(table)})")
    for e in wanted:
        row = table[e]
        lo, hi = int(row["dataset_from_index"]), int(row["dataset_to_index"])
        if hi > len(ep) or not (ep[lo:hi] == e).all():
            raise DatasetError(f"{root}: episode {e}'s rows {lo}:{hi} in meta/episodes do not match the data files")
        try:
            data = {n: cols[n][lo:hi].reshape((hi - lo, *info["features"][n]["shape"])) for n in names}
        except ValueError:
            raise DatasetError(f"{root}: episode {e}'s columns do not have the shapes meta/info.json gives") from None
        tasks_of = row.get("tasks")
        task = tasks_of if isinstance(tasks_of, str) else (tasks_of or [""])[0] if isinstance(tasks_of, list) else ""
        yield Episode(e, hi - lo, int(info["fps"]), str(task or tasks.get(0, "")), data, videos)
