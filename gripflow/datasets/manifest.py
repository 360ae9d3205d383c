"""The manifest of a collection directory: which episodes exist, their seed, frames and status."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gripflow.datasets.layout import EPISODES_DIR, MANIFEST_NAME, episode_filename
from gripflow.errors import CollectError

__all__ = ["EPISODES_DIR", "MANIFEST_NAME", "EpisodeEntry", "Manifest", "check_episode", "episode_filename",
           "load_manifest", "verify_collection", "write_manifest"]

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
                           "restore it, or move it away to start the collection again") from None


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


def check_episode(path: str | Path, manifest: Manifest, index: int):
    """Whether the file at ``path`` is episode ``index`` of this collection's card and seed.

    Returns
    -------
    why : str
        "" when it is, else what it is instead (card, digest, seed, index).
    summary : EpisodeSummary
        The file's summary record.

    Raises
    ------
    EpisodeError
        When the file cannot be read (``torn`` tells a crash's leftover from a stranger).
    """
    from gripflow.datasets.card import card_digest, card_from_dict
    from gripflow.datasets.episode_reader import open_episode
    from gripflow.errors import GripflowError

    with open_episode(path) as ep:
        h, summary = ep.header, ep.summary
    try:
        digest = card_digest(card_from_dict(h.card))
    except GripflowError:
        digest = "unreadable"
    if (digest, h.seed, h.episode_index) == (manifest.card_digest, manifest.seed, index):
        return "", summary
    return (f"an episode of card {h.card_name!r} (digest {digest}), seed {h.seed}, index {h.episode_index}, "
            f"not of this collection (card {manifest.card_name!r}, digest {manifest.card_digest}, "
            f"seed {manifest.seed}, index {index})"), summary


def verify_collection(directory: str | Path, manifest: Manifest) -> list[str]:
    """Every problem of the collection's files against its manifest, one line each (empty: whole).

    Checks that every listed episode's file exists, is complete (its footer and summary
    read), and is that episode of that card and seed; and names episode files that the
    manifest does not list.
    """
    from gripflow.datasets.layout import episode_index_of
    from gripflow.errors import GripflowError

    d = Path(directory)
    problems = []
    listed = manifest.by_index()
    for index, entry in sorted(listed.items()):
        path = d / entry.file
        if not path.is_file():
            problems.append(f"episode {index}: missing ({entry.file})")
            continue
        try:
            why, summary = check_episode(path, manifest, index)
        except GripflowError as exc:
            problems.append(f"episode {index}: torn or unreadable ({exc})")
            continue
        if why:
            problems.append(f"episode {index}: {entry.file} is {why}")
        elif summary.frames != entry.frames:
            problems.append(f"episode {index}: {entry.file} holds {summary.frames} frames, the manifest says "
                            f"{entry.frames}")
    for path in sorted((d / EPISODES_DIR).glob("*.mcap")):
        index = episode_index_of(path)
        if index not in listed:
            problems.append(f"{EPISODES_DIR}/{path.name}: not listed in {MANIFEST_NAME}")
    return problems
