"""One episode's work in ``gripflow label``: its labels and its encoded base camera into the label cache, and
what each depends on (the keys that let a resumed run keep them).

:func:`label_task` runs in a worker (a local process or a Ray task), one episode on one core;
:mod:`gripflow.labelers.run` schedules it and writes the dataset from what it leaves in the cache.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from pathlib import Path

import cv2

from gripflow.datasets.card import card_digest, card_from_dict
from gripflow.datasets.digest import file_sha256
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.episode_video import EncodedVideo, EpisodeVideoEncoder, codec_named
from gripflow.errors import EpisodeError, GripflowError
from gripflow.labelers.calibration.lookup import load_calibration
from gripflow.labelers.labeller import Labeller, labeller_for
from gripflow.labelers.labels import EpisodeLabels
from gripflow.runtime import frame_worker

__all__ = ["gripflow_version", "label_key", "label_task", "video_key", "video_paths"]


def _calibration(path: str):
    """A worker's calibration, loaded once per file version: its lookup table is built on first use."""
    st = os.stat(path)
    return _load_calibration_version(path, st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=2)
def _load_calibration_version(path: str, mtime_ns: int, size: int):
    return load_calibration(path)


def label_key(path: str | Path, calibration_sha256: str, labeller: Labeller | None = None) -> str:
    """What an episode's labels depend on, hashed: the episode's bytes (its card and seed among them),
    the calibration, the card's digest, the labeller's version and its options.

    Raises
    ------
    EpisodeError
        When the episode is of another kind than ``labeller`` labels (default: its own kind's).
    """
    with open_episode(path) as ep:
        kind = ep.header.kind
        card = card_from_dict(ep.header.card)
    labeller = labeller or labeller_for(kind, where=path)
    if kind != labeller.kind:
        raise EpisodeError(path, f"a {kind} episode, and this run labels {labeller.kind} episodes; "
                                 "label each kind into its own dataset")
    parts = {"episode": file_sha256(path), "calibration": calibration_sha256, "card": card_digest(card),
             "labeller": f"{labeller.version} gripflow {gripflow_version()}", "libraries": _library_versions(),
             "options": repr(labeller.options(card))}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


@functools.lru_cache(maxsize=1)
def _library_versions() -> dict[str, str]:
    """The libraries whose results shape the labels: a resume after upgrading one relabels."""
    from importlib.metadata import version

    return {name: version(name) for name in ("numpy", "scipy", "scikit-image", "numba")} | {"opencv": cv2.__version__}


@functools.lru_cache(maxsize=4)
def _labeller(kind: str) -> Labeller:
    return labeller_for(kind)


def video_paths(cache: Path) -> tuple[Path, Path]:
    """Where an episode's encoded stream and its description go beside its labels (``cache``: the .npz)."""
    return cache.with_suffix(".mp4"), cache.with_name(cache.stem + ".video.json")


def label_task(kind: str, path: str, calibration_file: str | None, calibration_sha256: str,
                cache: str, codec: str = "av1", encoder_threads: int | None = 1) -> tuple[str, str, str]:
    """Label one ``kind`` episode into ``cache`` (.npz) and encode its base camera beside it (.mp4),
    unless labels and video made from the same inputs are there.

    Every image is decoded once: the labeller hands each to the encoder as it goes, so the worker
    holds one frame and the episode's encoded stream (on disk), never the episode's frames.

    Returns (path, error or "", key).
    """
    frame_worker()  # one episode is one worker's, on one core
    target = Path(cache)
    mp4, described = video_paths(target)
    labeller = _labeller(kind)
    encoder = None
    try:
        key = label_key(path, calibration_sha256, labeller)
        vkey = video_key(key, codec)
        if target.exists() and EpisodeLabels.load(target, key=key) is not None \
                and EncodedVideo.load(described, key=vkey, stream=mp4) is not None:
            return path, "", key
        calibration = None
        if calibration_file is not None:
            if file_sha256(calibration_file) != calibration_sha256:
                return path, f"{calibration_file}: changed while the run was labelling; run the command again", ""
            calibration = _calibration(calibration_file)
        with open_episode(path) as ep:
            cam, fps, frames = ep.header.camera, ep.header.fps, len(ep) if labeller.rows_are_frames else None
        encoder = EpisodeVideoEncoder(mp4, fps=fps, width_px=cam.width_px, height_px=cam.height_px, frames=frames,
                                      codec=codec, threads=encoder_threads)
        labels = labeller.label(path, calibration, images=encoder.add_bgr)
        video = encoder.close()
        if labels.frames != video.frames:
            return path, f"{path}: {labels.frames} labelled frames, {video.frames} in its video", ""
        video.save(described, key=vkey)
        tmp = target.with_name(target.stem + ".tmp.npz")
        labels.save(tmp, key=key)
        os.replace(tmp, target)  # last: labels in place mean their video is too
    except GripflowError as exc:
        return _failed(encoder, path, str(exc))
    except ValueError as exc:  # the frames the labeller read do not fit the episode's header
        return _failed(encoder, path, f"{path}: {exc}")
    except OSError as exc:  # the cache's disk: full, or not writable
        return _failed(encoder, path, f"{target.parent}: cannot write the episode's labels or video "
                                      f"({exc.strerror or exc})")
    except BaseException:
        _failed(encoder, path, "")
        raise
    return path, "", key


def _failed(encoder, path: str, error: str) -> tuple[str, str, str]:
    if encoder is not None:
        encoder.abort()
    return path, error, ""


def video_key(label_key: str, codec: str) -> str:
    """What an episode's encoded stream depends on: its labels' inputs, the codec, its settings, PyAV/FFmpeg."""
    import av

    settings = codec_named(codec)
    parts = {"labels": label_key, "codec": settings.name, "options": dict(settings.options), "pyav": av.__version__,
             "ffmpeg": {k: list(v) for k, v in av.library_versions.items()}}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def gripflow_version() -> str:
    import gripflow

    return gripflow.__version__
