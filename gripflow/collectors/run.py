"""Running a collection: many episodes, local processes or a Ray cluster, resumable.

Each episode is independent: its data depend only on (card, seed, episode
index), it is written to its own file through a ``.partial`` name, and the
manifest is rewritten after each finished episode. A re-run skips finished
episodes and removes partials left by a crash, so an interrupted collection
resumes to exactly the dataset an uninterrupted one gives.
"""

from __future__ import annotations

import contextlib
import errno
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from gripflow.collectors.record import EpisodeResult
from gripflow.collectors.warm import kernels_cached, warm_up
from gripflow.datasets.card import card_digest, card_from_dict, card_to_dict
from gripflow.datasets.card_specs import Card
from gripflow.datasets.episode_writer import PARTIAL_SUFFIX
from gripflow.datasets.layout import (EPISODES_DIR, LOCK_NAME, MANIFEST_NAME, MAX_EPISODES, episode_filename,
                                      episode_index_of)
from gripflow.datasets.lock import OutputLock
from gripflow.datasets.manifest import EpisodeEntry, Manifest, check_episode, load_manifest, write_manifest
from gripflow.datasets.outputs import is_output, writable_dir
from gripflow.runtime import frame_worker
from gripflow.errors import CollectError, CollectInterrupted, EpisodeError, OutputError
from gripflow.parallel import BACKENDS, MAX_WORKERS, run_tasks

__all__ = ["BACKENDS", "CollectInterrupted", "CollectSummary", "collect", "finished_episodes", "prepare_collection",
           "record_one"]


@dataclass(frozen=True)
class CollectSummary:
    """What a collection run did."""

    out_dir: str
    card_name: str
    episodes: int  # episodes in the collection now
    recorded: int  # episodes this run recorded
    skipped: int  # episodes found finished and kept
    frames: int
    unphysical: int
    robot_time_s: float
    wall_s: float

    @property
    def pace(self) -> float:
        """Robot time of the frames this run recorded per second of wall time."""
        return self.robot_time_s / self.wall_s if self.wall_s > 0 else 0.0


def record_one(card_data: dict, seed: int, index: int, out_dir: str) -> EpisodeResult:
    """Record episode ``index`` into ``out_dir`` (the task a worker runs; plain arguments pickle well)."""
    from gripflow.collectors import make_workcell
    from gripflow.collectors.record import record_episode

    frame_worker()  # one episode is one core's work, its frame buffers kept between frames
    card = card_from_dict(card_data)
    path = Path(out_dir) / episode_filename(index)
    try:
        with make_workcell(card, seed, index) as workcell:
            return record_episode(workcell, path, seed=seed)
    except OSError as exc:
        if exc.errno == errno.ENOSPC:
            raise OutputError(f"{path}: disk full while writing; free space and run the same command again "
                              "to resume (finished episodes are kept)") from None
        raise OutputError(f"{path}: cannot write episode ({exc.strerror or exc})") from None


def _clear(out: Path) -> None:
    """``--overwrite``: remove the manifest and the episode files gripflow wrote, nothing else."""
    if not is_output(out, "collection") and any(e.name != LOCK_NAME for e in out.iterdir()):
        raise OutputError(f"{out}: not a gripflow collection (no manifest.json of format gripflow.collection/1); "
                          "--overwrite removes only what gripflow wrote: choose an empty or new --out")
    for f in (out / EPISODES_DIR).glob("episode_*.mcap*"):
        if episode_index_of(f.name.removesuffix(PARTIAL_SUFFIX)) is not None:
            f.unlink()
    (out / MANIFEST_NAME).unlink(missing_ok=True)


def prepare_collection(out: Path, card: Card, seed: int, overwrite: bool) -> Manifest:
    """The collection's manifest, old or new, after clearing partial files (and with ``overwrite``, the old
    collection); called holding the collection's lock."""
    digest = card_digest(card)
    fresh = Manifest(card.name, digest, card.kind, seed)
    if overwrite:
        _clear(out)
    old = load_manifest(out)
    if old is not None and (old.card_digest, old.seed) != (digest, seed):
        raise CollectError(f"{out}: holds a collection of card {old.card_name!r} (digest {old.card_digest}) with "
                           f"seed {old.seed}, not card {card.name!r} (digest {digest}) with seed {seed}; "
                           "pass --overwrite to replace it or choose another --out")
    (out / EPISODES_DIR).mkdir(exist_ok=True)
    for partial in (out / EPISODES_DIR).glob(f"episode_*{PARTIAL_SUFFIX}"):
        partial.unlink()  # left by a crash or kill -9: never a finished episode
    return old or fresh


def finished_episodes(out: Path, manifest: Manifest, episodes: int) -> dict[int, EpisodeEntry]:
    """Entries of the finished, readable episodes ``0..episodes-1`` of this collection already on disk.

    A torn file (finished name, no footer) is removed to be recorded again; a file of another card
    or seed is refused, naming it, since it is not this collection's to replace.
    """
    known = manifest.by_index()
    found = {}
    for path in sorted((out / EPISODES_DIR).glob("episode_*.mcap")):
        index = episode_index_of(path)
        if index is None or index >= episodes:
            continue
        try:
            why, s = check_episode(path, manifest, index)
        except EpisodeError as exc:
            if not exc.torn:
                raise CollectError(f"{path}: {exc.reason}; it is not this collection's to replace: "
                                   "move it away") from None
            path.unlink()  # torn (finished name but no footer): record again
            continue
        if why:
            raise CollectError(f"{path}: {why}; move it away")
        found[index] = known.get(index) or EpisodeEntry(index, manifest.seed, episode_filename(index), s.frames,
                                                        s.status, s.reason, s.robot_time_s)
    return found


def _check_arguments(episodes: int, seed: int, workers: int, backend: str) -> None:
    problems = []
    if not 1 <= episodes <= MAX_EPISODES:
        problems.append(f"--episodes must be between 1 and {MAX_EPISODES:,} (episode files carry six digits), "
                        f"got {episodes}")
    if not 0 <= seed < 2 ** 63:
        problems.append(f"--seed must be a whole number from 0 to 2**63 - 1, got {seed}")
    if not 1 <= workers <= MAX_WORKERS:
        problems.append(f"--workers must be between 1 and {MAX_WORKERS}, got {workers}")
    if backend not in BACKENDS:
        problems.append(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if problems:
        raise CollectError("; ".join(problems))


def collect(card: Card, out_dir: str | Path, *, episodes: int, seed: int = 0, workers: int = 1,
            backend: str = "local", address: str | None = None, overwrite: bool = False,
            progress: Callable[[EpisodeResult, int, int], None] | None = None,
            notice: Callable[[str], None] | None = None) -> CollectSummary:
    """Record ``episodes`` episodes of ``card`` into ``out_dir``, skipping finished ones.

    Parameters
    ----------
    card : Card
    out_dir : str or Path
        Collection directory (``manifest.json`` and ``episodes/*.mcap``). With
        the Ray backend it must be storage every node shares.
    episodes : int
        Episodes the collection should hold, 1 to ``MAX_EPISODES`` (1,000,000).
    seed : int
        Run seed; episode ``i`` depends only on (card, seed, i).
    workers : int
        Episodes recorded at once (local processes, or Ray tasks in flight; a
        local Ray cluster is started with this many CPUs).
    backend : {"local", "ray"}
    address : str, optional
        Ray cluster address (``"auto"`` joins a running one); default starts a local cluster.
    overwrite : bool
        Replace an existing collection of another card or seed: removes its manifest and its
        ``episodes/episode_NNNNNN.mcap`` files, nothing else, and refuses a directory that is not a collection.
    progress : callable, optional
        Called as ``progress(None, 0, total)`` before the first episode, then as
        ``progress(result, done, total)`` after each recorded one (``total`` = episodes to record).
    notice : callable, optional
        Hears of one-off waits: the first run after installing compiles the renderer's kernels.

    Raises
    ------
    CollectError, OutputError
        For bad arguments, an output that cannot be written, or an episode of another card or seed.
    LockedError
        When another live process is collecting into ``out_dir``.
    CollectInterrupted
        On Ctrl-C, after removing partial files.
    """
    _check_arguments(episodes, seed, workers, backend)
    out = writable_dir(out_dir)
    with OutputLock(out / LOCK_NAME, f"{out} (a collection)"):
        return _collect(card, out, episodes, seed, workers, backend, address, overwrite, progress, notice)


def _collect(card, out: Path, episodes, seed, workers, backend, address, overwrite, progress, notice):
    manifest = prepare_collection(out, card, seed, overwrite)
    entries = finished_episodes(out, manifest, episodes)
    manifest = replace(manifest, episodes=tuple(entries.values()))
    write_manifest(out, manifest)
    n_pending = episodes - len(entries)
    pending = (i for i in range(episodes) if i not in entries)  # streamed: never a list of every index
    card_data = card_to_dict(card)
    if n_pending:
        if notice is not None and not kernels_cached():
            notice("compiling the renderer's kernels (once per installation, about 5 s)")
        warm_up()  # numba compiles the kernels once, here, and the workers load them from its cache
    if progress is not None:
        progress(None, 0, n_pending)
    t0 = time.perf_counter()
    frames = unphysical = 0
    robot_s = 0.0
    runner = run_tasks(record_one, ((card_data, seed, i, str(out)) for i in pending), workers=workers,
                       backend=backend, address=address)
    try:
        with contextlib.closing(runner):  # every worker stopped before the lock is let go, whatever happens
            for done, result in enumerate(runner, start=1):
                entries[result.episode_index] = EpisodeEntry(result.episode_index, seed,
                                                             episode_filename(result.episode_index), result.frames,
                                                             result.status, result.reason, result.robot_time_s)
                manifest = replace(manifest, episodes=tuple(entries.values()))
                write_manifest(out, manifest)
                frames += result.frames
                robot_s += result.robot_time_s
                unphysical += result.status != "ok"
                if progress is not None:
                    progress(result, done, n_pending)
    except KeyboardInterrupt:
        for partial in (out / EPISODES_DIR).glob(f"episode_*{PARTIAL_SUFFIX}"):
            partial.unlink(missing_ok=True)
        raise CollectInterrupted(f"interrupted: {len(entries)} of {episodes} episodes are finished in {out}; "
                                 "run the same command again to resume") from None
    return CollectSummary(str(out), card.name, len(entries), n_pending, episodes - n_pending, frames,
                          unphysical, robot_s, time.perf_counter() - t0)
