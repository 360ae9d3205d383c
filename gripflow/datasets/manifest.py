"""The manifest of a collection directory: which episodes exist, their seed, frames and status."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gripflow.datasets.layout import EPISODES_DIR, MANIFEST_NAME, episode_filename
from gripflow.errors import CollectError

__all__ = ["EPISODES_DIR", "MANIFEST_NAME", "EpisodeEntry", "Manifest", "episode_filename", "load_manifest",
           "write_manifest"]

FORMAT = "gripflow.collection/1"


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
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ValueError(f"format is {d.get('format') if isinstance(d, dict) else None!r}, expected {FORMAT!r}")
        entries = tuple(_entry(e) for e in d["episodes"])
        for name in ("card_name", "card_digest", "workcell"):
            if not isinstance(d[name], str):
                raise TypeError(f"{name} is not a string")
        if type(d["seed"]) is not int:
            raise TypeError("seed is not a whole number")
        return Manifest(d["card_name"], d["card_digest"], d["workcell"], d["seed"], entries)
    except OSError as exc:
        raise CollectError(f"{path}: cannot read the manifest ({exc.strerror or exc})") from None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise CollectError(f"{path}: not a readable gripflow manifest ({exc}); "
                           "move it away or pass --overwrite to start the collection again") from None


def _entry(e) -> EpisodeEntry:
    entry = EpisodeEntry(**e)
    types = {"index": int, "seed": int, "file": str, "frames": int, "status": str, "reason": str}
    for name, t in types.items():
        if type(getattr(entry, name)) is not t:
            raise TypeError(f"episode {name} is {getattr(entry, name)!r}, not a {t.__name__}")
    if not isinstance(entry.robot_time_s, (int, float)) or isinstance(entry.robot_time_s, bool):
        raise TypeError(f"episode robot_time_s is {entry.robot_time_s!r}, not a number")
    return entry


def write_manifest(directory: str | Path, manifest: Manifest) -> Path:
    """Write atomically (temporary file, then rename), episodes sorted by index."""
    path = Path(directory) / MANIFEST_NAME
    d = asdict(manifest)
    d["format"] = FORMAT
    d["episodes"] = sorted(d["episodes"], key=lambda e: e["index"])
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(d, indent=1, allow_nan=False) + "\n")  # NaN or inf would not be JSON
    os.replace(tmp, path)
    return path
