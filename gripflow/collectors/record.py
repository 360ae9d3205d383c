"""Recording one episode: run a workcell, encode its images, write the MCAP file."""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass
from pathlib import Path

import cv2

from gripflow.collectors.imaging import encode
from gripflow.collectors.workcell import Workcell
from gripflow.datasets.card_specs import OTHER_CAMERAS
from gripflow.datasets.card import card_to_dict
from gripflow.datasets.episode_writer import EpisodeWriter
from gripflow.datasets.frames import EpisodeHeader, EpisodeSummary, Image

__all__ = ["EpisodeResult", "record_episode", "versions"]


@dataclass(frozen=True)
class EpisodeResult:
    """What recording one episode produced and where the time went (seconds)."""

    episode_index: int
    seed: int
    path: str
    frames: int
    status: str
    reason: str
    robot_time_s: float
    wall_s: float
    physics_s: float
    render_s: float
    encode_s: float
    write_s: float


def versions() -> dict[str, str]:
    """Versions of gripflow and the libraries that shape the data."""
    from importlib.metadata import version

    import numpy

    import gripflow

    return {"gripflow": gripflow.__version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "opencv": cv2.__version__, "pybullet": version("pybullet"), "mcap": version("mcap")}


def _encoded(img, quality: int) -> Image:
    """Another camera's frame as recorded: a depth frame ((H, W) uint16 mm) raw, a colour frame as JPEG."""
    if getattr(img, "ndim", 3) == 2:
        return Image.depth(img)
    return Image("jpeg", encode(img, quality))


def record_episode(workcell: Workcell, path: str | Path, *, seed: int) -> EpisodeResult:
    """Simulate ``workcell``'s episode and write it to ``path`` (atomically, via a ``.partial``).

    Parameters
    ----------
    workcell : Workcell
    path : str or Path
        The finished ``*.mcap`` file.
    seed : int
        The run seed (stored in the header).
    """
    card = workcell.card
    header = EpisodeHeader(workcell=workcell.name, card_name=card.name, card=card_to_dict(card), seed=seed,
                           episode_index=workcell.episode_index, fps=card.fps, camera=workcell.camera,
                           versions=versions(), cameras=workcell.cameras)
    qualities = {name: getattr(card, OTHER_CAMERAS[name]).jpeg_quality for name in workcell.cameras}
    quality = card.camera.jpeg_quality
    period_ns = 1_000_000_000 // card.fps
    encode_s = write_s = 0.0
    status, reason, bad = "ok", "", -1
    t_start = time.perf_counter()
    with EpisodeWriter(path, header) as writer:
        for i, frame in enumerate(workcell.frames()):
            t0 = time.perf_counter()
            jpeg = encode(frame.image, quality)
            t1 = time.perf_counter()
            others = {name: _encoded(img, qualities[name]) for name, img in frame.images.items()}
            writer.write_frame(i * period_ns, jpeg, gripper=frame.gripper, command=frame.command,
                               sim=frame.sim, annotations_px=frame.annotations_px, images=others)
            t2 = time.perf_counter()
            encode_s += t1 - t0
            write_s += t2 - t1
            if frame.violation:
                status, reason, bad = "unphysical", frame.violation, i
        n = writer.frames_written
        writer.summary = EpisodeSummary(frames=n, status=status, reason=reason, bad_frame=bad,
                                        robot_time_s=n * card.real_pose_period_s)
        t_fin = time.perf_counter()
    write_s += time.perf_counter() - t_fin
    return EpisodeResult(workcell.episode_index, seed, str(path), n, status, reason, n * card.real_pose_period_s,
                         time.perf_counter() - t_start, workcell.timings["physics"], workcell.timings["render"],
                         encode_s, write_s)
