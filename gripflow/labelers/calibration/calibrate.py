"""Building a calibration from a recorded red-cube run (episode files in, a Calibration out)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.layout import find_episodes
from gripflow.labelers.calibration.lookup import Calibration, CalibrationError, build_calibration
from gripflow.labelers.calibration.cube import CubeParams, find_cube

__all__ = ["calibrate_directory"]


def calibrate_directory(path: str | Path, *, params: CubeParams = CubeParams(), progress=None) -> Calibration:
    """Find the cube in every frame of every calibration episode under ``path`` and build the tables.

    Several episodes of the same grid (say, under different lighting) are
    averaged per grid point. Frames whose cube is missing, cut by the border
    or ambiguous are left out with their reason.
    """
    sums: dict[tuple[float, float], list] = {}
    rejected = []
    frame_no = 0
    for file in find_episodes(path):
        with open_episode(file) as ep:
            if ep.header.kind != "calibration":  # simulated, served or real: the card says what was recorded
                raise CalibrationError(f"{file}: a {ep.header.kind!r} episode, not a calibration run; "
                                       "record one with `gripflow collect calibration`")
            for frame in ep.frames():
                if frame.command is None:
                    raise CalibrationError(f"{file}: frame {frame.index} has no /gripper/command; "
                                           "a calibration run needs the commanded cube positions")
                key = (round(frame.command.x_m, 9), round(frame.command.y_m, 9))
                try:
                    found = find_cube(frame.image.decode(), params)
                except ValueError as exc:
                    found = None
                    rejected.append((frame_no, f"{file.name} frame {frame.index}: unreadable image ({exc})"))
                entry = sums.setdefault(key, [])
                if found is not None and found.ok:
                    entry.append(found.centroid_px)
                elif found is not None:
                    rejected.append((frame_no, f"{file.name} frame {frame.index}: {found.reason}"))
                frame_no += 1
                if progress is not None:
                    progress(frame_no)
    commanded = np.array(list(sums.keys()), dtype=np.float64)
    centroids = np.array([np.mean(v, axis=0) if v else [np.nan, np.nan] for v in sums.values()], dtype=np.float64)
    return build_calibration(commanded, centroids, rejected=rejected, source=str(path))
