"""Reading a LeRobot v3.0 dataset (the reader beside :mod:`gripflow.datasets.lerobot`, the writer).

``meta/info.json`` and the episode table with their structure checked, and the numeric columns
as memory-mapped numpy arrays (no copy per worker). Every damaged file gives a
:class:`~gripflow.errors.DatasetError` naming it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gripflow.errors import DatasetError

__all__ = ["DatasetError", "read_columns", "read_dataset_kind", "read_episode_table", "read_info", "read_tasks"]


def read_info(root: str | Path) -> dict:
    """``meta/info.json`` of a LeRobot v3.0 dataset, its structure checked.

    Raises
    ------
    DatasetError
        Naming the file and every problem: the version, ``fps``, the paths, each feature's dtype and shape.
    """
    path = Path(root) / "meta" / "info.json"
    try:
        info = json.loads(path.read_text())
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc.strerror}); is {root} a LeRobot dataset?") from None
    except (ValueError, RecursionError) as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(info, dict):
        raise DatasetError(f"{path}: not a JSON object; is {root} a LeRobot dataset?")
    if info.get("codebase_version") != "v3.0":
        raise DatasetError(f"{path}: codebase_version {info.get('codebase_version')!r}, this loader reads 'v3.0'")
    problems = _info_problems(info)
    if problems:
        raise DatasetError(f"{path}: malformed LeRobot info: {'; '.join(problems)}")
    return info


def _info_problems(info: dict) -> list[str]:
    out = []
    if type(info.get("fps")) is not int or info["fps"] < 1:
        out.append(f"fps is {info.get('fps')!r}, expected a whole number >= 1")
    if not isinstance(info.get("data_path"), str):
        out.append("data_path: expected a string")
    features = info.get("features")
    if not isinstance(features, dict) or not features:
        return out + ["features: expected an object of features"]
    for name, f in features.items():
        if not isinstance(f, dict) or not isinstance(f.get("dtype"), str):
            out.append(f"features.{name}: expected an object with a dtype")
            continue
        shape = f.get("shape")
        if not isinstance(shape, list) or not all(type(n) is int and n >= 0 for n in shape):
            out.append(f"features.{name}.shape: expected a list of whole numbers, got {shape!r}")
        if f["dtype"] == "video" and not isinstance(info.get("video_path"), str):
            out.append(f"video_path: expected a string (features.{name} is a video)")
    return out


def read_columns(root: str | Path, names: list[str]) -> dict[str, np.ndarray]:
    """The named columns of every data file, in file order, as (frames, width) arrays.

    Files are memory-mapped; fixed-size list columns become 2-D views of their values.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted((Path(root) / "data").glob("chunk-*/file-*.parquet"))
    if not files:
        raise DatasetError(f"{root}: no data/chunk-*/file-*.parquet files")
    parts: dict[str, list[np.ndarray]] = {n: [] for n in names}
    for path in files:
        try:
            table = pq.read_table(pa.memory_map(str(path)), columns=names, memory_map=True)
            for name in names:
                col = table[name].combine_chunks()
                if pa.types.is_fixed_size_list(col.type):
                    width = col.type.list_size
                    values = col.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)
                else:
                    values = col.to_numpy(zero_copy_only=False).reshape(-1, 1)
                if values.dtype.kind not in "biuf":
                    raise TypeError(f"column {name} holds {values.dtype} values, not numbers")
                parts[name].append(values)
        except (pa.ArrowException, OSError, KeyError, TypeError, ValueError) as exc:
            raise DatasetError(f"{path}: corrupted parquet file ({type(exc).__name__}: {exc}); "
                               "re-export the dataset") from None
    return {n: np.concatenate(p) if len(p) > 1 else p[0] for n, p in parts.items()}


def read_episode_table(root: str | Path) -> dict[int, dict]:
    """``meta/episodes/*/*.parquet``: episode index → its row (data range, video timestamps, stats...)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted((Path(root) / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        raise DatasetError(f"{root}: no meta/episodes/chunk-*/file-*.parquet; not a LeRobot v3.0 dataset")
    rows: dict[int, dict] = {}
    for path in files:
        try:
            table = pq.read_table(path, columns=None)
            keep = [c for c in table.column_names if not c.startswith("stats/")]
            for row in table.select(keep).to_pylist():
                for key in _EPISODE_INTS:
                    if type(row.get(key)) is not int or row[key] < 0:
                        raise ValueError(f"{key} is {row.get(key)!r}, expected a whole number >= 0")
                if row["dataset_to_index"] < row["dataset_from_index"]:
                    raise ValueError(f"episode {row['episode_index']} ends before it starts")
                rows[row["episode_index"]] = row
        except (pa.ArrowException, OSError, KeyError, TypeError, ValueError) as exc:
            raise DatasetError(f"{path}: corrupted episode table ({type(exc).__name__}: {exc}); "
                               "re-export the dataset") from None
    return rows


_EPISODE_INTS = ("episode_index", "dataset_from_index", "dataset_to_index")


def read_tasks(root: str | Path) -> dict[int, str]:
    """``meta/tasks.parquet``: task index → task text ({} when the dataset has no tasks file)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(root) / "meta" / "tasks.parquet"
    if not path.exists():
        return {}
    try:
        t = pq.read_table(path).to_pandas()
        return {int(i): str(task) for task, i in zip(t.index, t["task_index"])}
    except (pa.ArrowException, OSError, KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{path}: corrupted tasks table ({type(exc).__name__}: {exc}); "
                           "re-export the dataset") from None


def read_dataset_kind(root: str | Path, info: dict | None = None) -> str:
    """The task a LeRobot dataset is of: what ``meta/gripflow.json`` records, else the task whose
    marker feature (:attr:`gripflow.datasets.tasks.Task.marker`) it has.

    Raises
    ------
    DatasetError
        When neither says (naming the features each task's datasets have).
    """
    from gripflow.datasets.side_files import read_provenance
    from gripflow.datasets.tasks import TASKS

    root = Path(root)
    try:
        kind = (read_provenance(root) or {}).get("task")
    except DatasetError:  # a damaged provenance still leaves the features to go by
        kind = None
    if isinstance(kind, str) and kind in TASKS:
        return kind
    features = (info or read_info(root))["features"]
    for t in TASKS.values():
        if t.marker is not None and t.marker in features:
            return t.kind
    known = ", ".join(f"{t.kind} datasets have {t.marker!r}" for t in TASKS.values() if t.marker)
    raise DatasetError(f"{root}: not a dataset of any task gripflow knows (its meta/gripflow.json names none, "
                       f"and {known}); label it with `gripflow label`")
