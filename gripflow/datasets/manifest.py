"""The manifest of a collection directory: which episodes exist, their seed, frames and status."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gripflow.errors import CollectError

__all__ = ["EpisodeEntry", "Manifest", "episode_filename", "load_manifest", "write_manifest"]

MANIFEST_NAME = "manifest.json"
EPISODES_DIR = "episodes"


def episode_filename(index: int) -> str:
    """Relative path of episode ``index`` inside a collection directory."""
    return f"{EPISODES_DIR}/episode_{index:06d}.mcap"


@dataclass(frozen=True)
class EpisodeEntry:
    """One finished episode."""

    index: int
    seed: int
    file: str
    frames: int
    status: str
    reason: str
    robot_time_s: float


@dataclass(frozen=True)
class Manifest:
    """A collection: the card it was made from, its seed, its finished episodes."""

    card_name: str
    card_digest: str
    workcell: str
    seed: int
    episodes: tuple[EpisodeEntry, ...] = field(default_factory=tuple)

    def by_index(self) -> dict[int, EpisodeEntry]:
        return {e.index: e for e in self.episodes}


def load_manifest(directory: str | Path) -> Manifest | None:
    """The manifest in ``directory``, or None when there is none."""
    path = Path(directory) / MANIFEST_NAME
    if not path.exists():
        return None
    try:
        d = json.loads(path.read_text())
        return Manifest(d["card_name"], d["card_digest"], d["workcell"], int(d["seed"]),
                        tuple(EpisodeEntry(**e) for e in d["episodes"]))
    except (ValueError, KeyError, TypeError) as exc:
        raise CollectError(f"{path}: not a readable gripflow manifest ({exc}); "
                           "move it away or pass --overwrite to start the collection again") from None


def write_manifest(directory: str | Path, manifest: Manifest) -> Path:
    """Write atomically (temporary file, then rename), episodes sorted by index."""
    path = Path(directory) / MANIFEST_NAME
    d = asdict(manifest)
    d["format"] = "gripflow.collection/1"
    d["episodes"] = sorted(d["episodes"], key=lambda e: e["index"])
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(d, indent=1) + "\n")
    os.replace(tmp, path)
    return path
