"""The ``meta/`` side files gripflow writes into a LeRobot dataset beside LeRobot's own.

==============================  ===============================================
``meta/gripflow.json``          provenance: versions, task, source, calibration, normaliser, summary
                                (its ``"format"`` marks the dataset as gripflow's)
``meta/calibration.json``       the calibration that made the dataset, copied in
``meta/gripflow_reasons.parquet``  why each flagged frame was flagged: episode_index, frame_index, reason
==============================  ===============================================
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from gripflow.errors import DatasetError

__all__ = ["CALIBRATION_COPY", "PROVENANCE_FILE", "REASONS_FILE", "normaliser_entry", "read_normaliser",
           "read_provenance", "read_reasons", "reason_category", "write_reasons"]

CALIBRATION_COPY = "meta/calibration.json"
PROVENANCE_FILE = "meta/gripflow.json"
REASONS_FILE = "meta/gripflow_reasons.parquet"


def normaliser_entry(x_m: Sequence[float], y_m: Sequence[float]) -> dict:
    """The provenance's ``"normaliser"`` entry: the plate ranges (m) that [0, 1] spans along x and y."""
    return {"normaliser": {"x_m": [float(v) for v in x_m], "y_m": [float(v) for v in y_m]}}


def read_provenance(root: str | Path) -> dict | None:
    """``meta/gripflow.json`` of a dataset, or None when it has none (a dataset gripflow did not write).

    Raises
    ------
    DatasetError
        When the file is there but is not a JSON object.
    """
    import json

    path = Path(root) / PROVENANCE_FILE
    if not path.exists():
        return None
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError) as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(d, dict):
        raise DatasetError(f"{path}: not a JSON object")
    return d


def read_normaliser(root: str | Path,
                    provenance: dict | None = None) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The (x_m, y_m) ranges a dataset's plate coordinates are normalised over, or None when it does not say.

    ``provenance``, when given, is the dataset's ``meta/gripflow.json`` already read.

    Raises
    ------
    DatasetError
        When the entry is there but malformed (naming the file).
    """
    d = read_provenance(root) if provenance is None else provenance
    norm = (d or {}).get("normaliser")
    if norm is None:
        return None
    try:
        x, y = (tuple(float(v) for v in norm[k]) for k in ("x_m", "y_m"))
        if len(x) != 2 or len(y) != 2 or not x[1] > x[0] or not y[1] > y[0]:
            raise ValueError("each range is [low, high] with high > low")
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{Path(root) / PROVENANCE_FILE}: malformed normaliser {norm!r} ({exc})") from None
    return x, y


def write_reasons(path: str | Path, reasons_per_episode: Sequence[Sequence[str]]) -> None:
    """One row per flagged frame (a non-empty reason): episode_index, frame_index, reason."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    eps, frames, reasons = [], [], []
    for e, per_frame in enumerate(reasons_per_episode):
        for f, r in enumerate(per_frame):
            if r:
                eps.append(e)
                frames.append(f)
                reasons.append(str(r))
    table = pa.table({"episode_index": pa.array(eps, pa.int64()), "frame_index": pa.array(frames, pa.int64()),
                      "reason": pa.array(reasons, pa.string())})
    pq.write_table(table, path)


def read_reasons(root: str | Path, episode: int | None = None) -> dict[tuple[int, int], str] | None:
    """(episode_index, frame_index) → reason of the dataset's flagged frames; None when it has no reasons file.

    Raises
    ------
    DatasetError
        For a reasons file that cannot be read.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(root) / REASONS_FILE
    if not path.exists():
        return None
    try:
        filters = [("episode_index", "=", episode)] if episode is not None else None
        t = pq.read_table(path, filters=filters).to_pydict()
        return {(int(e), int(f)): str(r) for e, f, r in zip(t["episode_index"], t["frame_index"], t["reason"])}
    except (pa.ArrowException, OSError, KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{path}: corrupted reasons table ({type(exc).__name__}: {exc})") from None


def reason_category(reason: str) -> str:
    """A reason without its particulars: "unresolvable crossing (a junction of 5 branches)" → "unresolvable crossing"."""
    return re.sub(r"\d+(\.\d+)?", "N", reason.split(" (")[0])
