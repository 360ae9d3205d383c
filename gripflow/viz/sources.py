"""What a path given to ``gripflow view`` or ``gripflow stats`` is: an episode, a collection or a dataset."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gripflow.errors import ViewError

__all__ = ["Source", "ViewError", "resolve_source"]


@dataclass(frozen=True)
class Source:
    """``kind`` is "episode" (one MCAP file) or "dataset" (a LeRobot v3.0 dataset); ``path`` the file or root."""

    kind: str
    path: Path


def _episodes_of(directory: Path) -> list[Path]:
    files = sorted(directory.glob("*.mcap"))
    if not files and (directory / "episodes").is_dir():
        files = sorted((directory / "episodes").glob("*.mcap"))
    return files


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
    files = _episodes_of(p)
    if files:
        k = 0 if episode is None else episode
        if not 0 <= k < len(files):
            raise ViewError(f"{p}: episode {k} out of range; it holds {len(files)} episodes (0-{len(files) - 1})")
        return Source("episode", files[k])
    raise ViewError(f"{p}: neither an episode (.mcap), a collection (episodes/*.mcap) nor a LeRobot v3.0 dataset "
                    f"(meta/info.json)")
