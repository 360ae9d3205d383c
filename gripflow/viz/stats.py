"""``gripflow stats``: a report of one or more labelled datasets, written by their task's report module.

The dataset's kind (:func:`gripflow.datasets.lerobot_reader.read_dataset_kind`) picks
``gripflow/viz/<kind>/``'s ``STATS`` module (the rope's: :mod:`gripflow.viz.rope.stats`),
which computes the figures as data, merges several datasets and writes the plots
and ``summary.md``.
"""

from __future__ import annotations

from pathlib import Path

from gripflow.errors import ViewError
from gripflow.viz.layer import stats_module

__all__ = ["compute_stats", "merge_stats", "write_report"]


def _kind(root: Path) -> str:
    from gripflow.datasets.lerobot_reader import read_dataset_kind

    if not (root / "meta" / "info.json").exists():
        raise ViewError(f"{root}: not a LeRobot v3.0 dataset (no meta/info.json); `gripflow stats` reads datasets "
                        f"written by `gripflow label` or any v3.0 dataset with a task's features")
    return read_dataset_kind(root)


def compute_stats(root: str | Path):
    """The report's figures for one dataset (its task's ``DatasetStats``; the task is its ``kind``)."""
    root = Path(root)
    kind = _kind(root)
    return stats_module(kind, where=root).compute_stats(root)


def merge_stats(parts: list):
    """Several datasets of one task as one report (e.g. one per rope, side by side)."""
    kinds = {p.kind for p in parts}
    if len(kinds) > 1:
        raise ViewError("one report holds datasets of one task; these are of " + ", ".join(
            f"{p.kind} ({p.root})" for p in parts))
    return stats_module(parts[0].kind).merge_stats(parts)


def write_report(stats, out: str | Path) -> dict[str, Path]:
    """Write the task's plots and ``summary.md`` into ``out`` (new, empty, or an earlier report)."""
    return stats_module(stats.kind).write_report(stats, out)
