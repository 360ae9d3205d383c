"""Reading a LeRobot v3.0 dataset's numeric columns as memory-mapped numpy arrays (no copy per worker)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gripflow.errors import DatasetError

__all__ = ["DatasetError", "read_columns", "read_episode_table", "read_info"]


def read_info(root: str | Path) -> dict:
    """``meta/info.json`` of a LeRobot v3.0 dataset."""
    path = Path(root) / "meta" / "info.json"
    try:
        info = json.loads(path.read_text())
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc.strerror}); is {root} a LeRobot dataset?") from None
    except ValueError as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from None
    if info.get("codebase_version") != "v3.0":
        raise DatasetError(f"{path}: codebase_version {info.get('codebase_version')!r}, this loader reads 'v3.0'")
    return info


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
        except (pa.ArrowInvalid, OSError) as exc:
            raise DatasetError(f"{path}: corrupted parquet file ({exc}); re-export the dataset") from None
        for name in names:
            col = table[name].combine_chunks()
            if pa.types.is_fixed_size_list(col.type):
                width = col.type.list_size
                values = col.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)
            else:
                values = col.to_numpy(zero_copy_only=False).reshape(-1, 1)
            parts[name].append(values)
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
        except (pa.ArrowInvalid, OSError) as exc:
            raise DatasetError(f"{path}: corrupted parquet file ({exc}); re-export the dataset") from None
        keep = [c for c in table.column_names if not c.startswith("stats/")]
        for row in table.select(keep).to_pylist():
            rows[int(row["episode_index"])] = row
    return rows
