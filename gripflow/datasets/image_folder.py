"""Turning a plain folder of base-camera images (and an optional CSV of gripper states) into an episode.

Real recordings made without MCAP can then go through the same labellers. The
images are taken in name order; their bytes are stored as they are (JPEG or
PNG), never re-encoded. The CSV, when given, has one row per image with the
columns ``x_m, y_m, theta_rad, opening`` and optionally ``z_m`` and ``t_s``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from gripflow.datasets.camera import CameraModel
from gripflow.datasets.card import card_to_dict
from gripflow.datasets.episode_writer import EpisodeWriter
from gripflow.datasets.frames import EpisodeHeader, EpisodeSummary, GripperState
from gripflow.errors import EpisodeError

__all__ = ["IMAGE_SUFFIXES", "find_images", "images_to_episode"]

IMAGE_SUFFIXES = {".jpg": "jpeg", ".jpeg": "jpeg", ".png": "png"}
_REQUIRED = ("x_m", "y_m", "theta_rad", "opening")


def find_images(folder: str | Path) -> list[Path]:
    """The image files of a folder, in name order."""
    return sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def _read_states(path: Path, n: int) -> list[dict]:
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        raise EpisodeError(path, f"cannot read the gripper-state CSV ({exc.strerror})") from None
    missing = [c for c in _REQUIRED if rows and c not in rows[0]]
    if not rows or missing:
        raise EpisodeError(path, f"needs the columns {', '.join(_REQUIRED)} (optional z_m, t_s); "
                                 f"missing {', '.join(missing) or 'every row'}")
    if len(rows) != n:
        raise EpisodeError(path, f"has {len(rows)} rows for {n} images; give one row per image, in name order")
    out = []
    last_t = -math.inf
    for i, row in enumerate(rows, start=2):
        try:
            values = {k: float(v) for k, v in row.items() if k in (*_REQUIRED, "z_m", "t_s") and v != ""}
        except ValueError as exc:
            raise EpisodeError(path, f"line {i}: {exc}") from None
        bad = [k for k, v in values.items() if not math.isfinite(v)]
        if bad:
            raise EpisodeError(path, f"line {i}: {', '.join(bad)} not a finite number")
        if "t_s" in values:
            if not 0 <= values["t_s"] < 1e9 or values["t_s"] <= last_t:
                raise EpisodeError(path, f"line {i}: t_s {values['t_s']} must be >= 0 and increase row by row")
            last_t = values["t_s"]
        out.append(values)
    return out


def images_to_episode(folder: str | Path, card, out_path: str | Path, *, states_csv: str | Path | None = None,
                      versions: dict | None = None) -> Path:
    """Write the images of ``folder`` as one episode (workcell ``"real"``) described by ``card``.

    Raises
    ------
    EpisodeError
        When the folder has no images or the CSV does not fit them.
    """
    images = find_images(folder)
    if not images:
        raise EpisodeError(Path(folder), f"holds no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
    states = _read_states(Path(states_csv), len(images)) if states_csv else [None] * len(images)
    header = EpisodeHeader(workcell="real", card_name=card.name, card=card_to_dict(card), seed=0, episode_index=0,
                           fps=card.fps, camera=CameraModel.from_spec(card.camera),
                           versions=dict(versions or {"gripflow": "?"}))
    period_ns = 1_000_000_000 // card.fps
    with EpisodeWriter(out_path, header) as writer:
        for i, (image, state) in enumerate(zip(images, states)):
            t_ns = int(round(state["t_s"] * 1e9)) if state and "t_s" in state else i * period_ns
            gripper = None if state is None else GripperState(state["x_m"], state["y_m"], state.get("z_m", 0.0),
                                                              state["theta_rad"], state["opening"])
            writer.write_frame(t_ns, image.read_bytes(), image_format=IMAGE_SUFFIXES[image.suffix.lower()],
                               gripper=gripper)
        writer.summary = EpisodeSummary(frames=len(images), robot_time_s=len(images) * card.real_pose_period_s)
    return Path(out_path)
