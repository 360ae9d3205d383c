"""The layout of a collection directory, and the one place that finds episode files.

::

    DIR/manifest.json                    which episodes exist (gripflow.collection/1)
    DIR/episodes/episode_000000.mcap     episode 0, and so on (6 digits: at most 1,000,000 episodes)
    DIR/.gripflow.lock                   held while a collection writes here
"""

from __future__ import annotations

import re
from pathlib import Path

from gripflow.errors import EpisodeError

__all__ = ["EPISODES_DIR", "LOCK_NAME", "MANIFEST_NAME", "MAX_EPISODES", "episode_filename", "episode_index_of",
           "episode_path", "find_episodes", "is_collection"]

MANIFEST_NAME = "manifest.json"
EPISODES_DIR = "episodes"
LOCK_NAME = ".gripflow.lock"
MAX_EPISODES = 1_000_000  # episode file names carry six digits
_EPISODE_RE = re.compile(r"episode_(\d{6})\.mcap")


def episode_filename(index: int) -> str:
    """Relative path of episode ``index`` inside a collection directory."""
    return f"{EPISODES_DIR}/episode_{index:06d}.mcap"


def episode_path(directory: str | Path, index: int) -> Path:
    """Path of episode ``index`` in the collection ``directory``."""
    return Path(directory) / episode_filename(index)


def episode_index_of(path: str | Path) -> int | None:
    """The episode index a collection's file name carries, or None for another name."""
    m = _EPISODE_RE.fullmatch(Path(path).name)
    return int(m.group(1)) if m else None


def is_collection(directory: str | Path) -> bool:
    """Whether ``directory`` is laid out as a gripflow collection (a manifest or an ``episodes/`` folder)."""
    d = Path(directory)
    return (d / MANIFEST_NAME).is_file() or (d / EPISODES_DIR).is_dir()


def find_episodes(path: str | Path) -> list[Path]:
    """The finished episode files of a collection directory, a plain folder of ``*.mcap``, or one file.

    Partial files (``*.mcap.partial``) are never returned; files come sorted by name.

    Raises
    ------
    EpisodeError
        When ``path`` does not exist or holds no episodes.
    """
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise EpisodeError(path, "no such file or directory")
    files = sorted((path / EPISODES_DIR).glob("*.mcap")) or sorted(path.glob("*.mcap"))
    if not files:
        raise EpisodeError(path, f"holds no *.mcap episodes (looked in it and in its {EPISODES_DIR}/ folder)")
    return files
