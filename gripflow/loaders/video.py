"""Decoding frames of a LeRobot v3.0 video on demand (PyAV), for random and sequential access.

Each camera's frames live in ``videos/<key>/chunk-XXX/file-YYY.mp4``, episodes
one after another; the episode table says where each episode starts
(``videos/<key>/from_timestamp``). A :class:`VideoFrames` keeps one open
container per file (opened lazily, so it survives a DataLoader's fork) and
decodes forward from the last position when frames are read in order.
"""

from __future__ import annotations

import os
import weakref
from pathlib import Path

import numpy as np

from gripflow.datasets.lerobot_reader import DatasetError

__all__ = ["VideoFrames"]

_OPEN: "weakref.WeakSet[VideoFrames]" = weakref.WeakSet()


def _close_before_fork() -> None:
    """Decoder threads (dav1d keeps a pool) do not survive a fork: close every open file first; they reopen lazily."""
    for frames in list(_OPEN):
        frames.close()


os.register_at_fork(before=_close_before_fork)


class _Decoder:
    """One open video file, decoding forward; seeks backward or far ahead only when it must."""

    SEEK_AHEAD_S = 2.0

    def __init__(self, path: Path):
        import av

        try:
            self.container = av.open(str(path))
        except (OSError, av.error.FFmpegError, ValueError) as exc:  # ValueError: PyAV decoding damaged metadata
            raise DatasetError(f"{path}: cannot open video ({exc})") from None
        self.path = path
        if not self.container.streams.video:
            self.container.close()
            raise DatasetError(f"{path}: holds no video stream; re-export the dataset")
        self.stream = self.container.streams.video[0]
        self.stream.thread_type = "AUTO"
        self._frames = None
        self._last_s = -1.0

    def _seek(self, t_s: float) -> None:
        self.container.seek(max(0, int(t_s / self.stream.time_base)), stream=self.stream, backward=True,
                            any_frame=False)
        self._frames = self.container.decode(self.stream)
        self._last_s = -1.0

    def frame(self, t_s: float, tolerance_s: float) -> np.ndarray:
        """The RGB frame (H, W, 3) uint8 whose timestamp is within ``tolerance_s`` of ``t_s``."""
        import av

        try:
            if self._frames is None or t_s <= self._last_s or t_s - self._last_s > self.SEEK_AHEAD_S:
                self._seek(t_s)
            for f in self._frames:
                if f.pts is None:
                    continue
                ts = float(f.pts * self.stream.time_base)
                self._last_s = ts
                if ts < t_s - tolerance_s:
                    continue
                if ts > t_s + tolerance_s:
                    break
                # threads=1: a pooled swscale context from the parent would hang in a forked DataLoader worker
                return f.reformat(format="rgb24", threads=1).to_ndarray()
        except (av.error.FFmpegError, ValueError) as exc:  # ValueError: PyAV decoding damaged metadata
            self._frames = None
            raise DatasetError(f"{self.path}: damaged video near {t_s:.3f} s ({exc}); re-export the dataset") from None
        self._frames = None
        raise DatasetError(f"{self.path}: no frame at {t_s:.3f} s (the video is shorter than its episode table says)")


class VideoFrames:
    """Frames of one camera of a dataset, by (episode, frame index).

    Parameters
    ----------
    root : Path
        The dataset.
    key : str
        The camera feature, e.g. ``observation.images.base``.
    info : dict
        ``meta/info.json``.
    episodes : dict
        episode index → row of the episode table (with ``videos/<key>/...`` columns).
    """

    def __init__(self, root: Path, key: str, info: dict, episodes: dict):
        if key not in info["features"] or info["features"][key].get("dtype") != "video":
            videos = [k for k, f in info["features"].items() if f.get("dtype") == "video"]
            raise DatasetError(f"{root}: no video feature {key!r}; it has {videos or 'none'}")
        self.root, self.key, self.fps = Path(root), key, int(info["fps"])
        self.template = info["video_path"]
        self.episodes = episodes
        self._decoders: dict[Path, _Decoder] = {}
        self._pid = os.getpid()
        _OPEN.add(self)

    def _decoder(self, path: Path) -> _Decoder:
        if self._pid != os.getpid():  # forked into a worker: containers do not survive a fork
            self._decoders, self._pid = {}, os.getpid()
        d = self._decoders.get(path)
        if d is None:
            if not path.exists():
                raise DatasetError(f"{path}: video file missing (feature {self.key})")
            d = self._decoders[path] = _Decoder(path)
        return d

    def get(self, episode: int, frame_index: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB of one frame."""
        row = self.episodes[episode]
        k = f"videos/{self.key}/"
        path = self.root / self.template.format(video_key=self.key, chunk_index=int(row[k + "chunk_index"]),
                                                file_index=int(row[k + "file_index"]))
        t_s = float(row[k + "from_timestamp"]) + frame_index / self.fps
        return self._decoder(path).frame(t_s, 0.5 / self.fps)

    def close(self) -> None:
        for d in self._decoders.values():
            d.container.close()
        self._decoders = {}

    def __getstate__(self):  # pickled into spawned workers without open files
        state = self.__dict__.copy()
        state["_decoders"] = {}
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        _OPEN.add(self)
