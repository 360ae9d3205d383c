"""What a path given to ``gripflow view`` or ``gripflow stats`` is: an episode, a collection or a dataset."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gripflow.datasets.layout import episode_index_of, find_episodes, is_collection
from gripflow.errors import EpisodeError, ViewError

__all__ = ["Source", "ViewError", "resolve_source"]


@dataclass(frozen=True)
class Source:
    """``kind`` is "episode" (one MCAP file) or "dataset" (a LeRobot v3.0 dataset); ``path`` the file or root."""

    kind: str
    path: Path


def resolve_source(path: str | Path, episode: int | None = None) -> Source:
    """The thing to view at ``path``; a collection directory resolves to its episode ``episode`` (default 0).

    Raises
    ------
    ViewError
        For a path that is none of these, naming what was expected, or an
        episode index out of range, naming the valid range.
    """
    p = Path(path)
    if not p.exists():
        raise ViewError(f"{p}: no such file or directory")
    if p.is_file():
        if p.suffix == ".mcap":
            if episode not in (None, 0):
                raise ViewError(f"{p}: one episode file holds one episode; --episode must be 0 (got {episode})")
            return Source("episode", p)
        raise ViewError(f"{p}: not an episode (.mcap) or a dataset directory (with meta/info.json)")
    if (p / "meta" / "info.json").exists():
        return Source("dataset", p)
    try:
        files = find_episodes(p)
    except EpisodeError:
        files = []
    indexed = {episode_index_of(f): f for f in files}
    if files and is_collection(p) and None not in indexed:  # a collection: episode K is episode_K's file
        k = min(indexed) if episode is None else episode
        if k not in indexed:
            held = sorted(indexed)
            raise ViewError(f"{p}: episode {k} is not in this collection; it holds episodes "
                            f"{_ranges(held)} ({len(held)} in all)")
        return Source("episode", indexed[k])
    if files:
        k = 0 if episode is None else episode
        if not 0 <= k < len(files):
            raise ViewError(f"{p}: episode {k} out of range; it holds {len(files)} episodes (0-{len(files) - 1})")
        return Source("episode", files[k])
    raise ViewError(f"{p}: neither an episode (.mcap), a collection (episodes/*.mcap) nor a LeRobot v3.0 dataset "
                    f"(meta/info.json)")


def _ranges(indices: list[int]) -> str:
    """[0, 1, 2, 5, 7, 8] -> "0-2, 5, 7-8"."""
    out, start = [], None
    for i, k in enumerate(indices):
        if start is None:
            start = k
        if i + 1 == len(indices) or indices[i + 1] != k + 1:
            out.append(f"{start}" if start == k else f"{start}-{k}")
            start = None
    return ", ".join(out)
