"""Running a collection: many episodes, local processes or a Ray cluster, resumable.

Each episode is independent: its data depend only on (card, seed, episode
index), it is written to its own file through a ``.partial`` name, and the
manifest is rewritten after each finished episode. A re-run skips finished
episodes and removes partials left by a crash, so an interrupted collection
resumes to exactly the dataset an uninterrupted one gives.
"""

from __future__ import annotations

import errno
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from gripflow.collectors.record import EpisodeResult
from gripflow.collectors.warm import kernels_cached, warm_up
from gripflow.datasets.card import card_digest, card_from_dict, card_to_dict
from gripflow.datasets.card_specs import Card
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.episode_writer import PARTIAL_SUFFIX
from gripflow.datasets.manifest import (EPISODES_DIR, MANIFEST_NAME, EpisodeEntry, Manifest, episode_filename,
                                        load_manifest, write_manifest)
from gripflow.runtime import frame_worker
from gripflow.errors import CollectError, EpisodeError, GripflowError, OutputError
from gripflow.parallel import BACKENDS, run_tasks

__all__ = ["BACKENDS", "CollectInterrupted", "CollectSummary", "collect", "record_one"]


class CollectInterrupted(GripflowError):
    """Ctrl-C during a collection; finished episodes are kept."""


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


def _prepare(out: Path, card: Card, seed: int, overwrite: bool) -> Manifest:
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / EPISODES_DIR).mkdir(exist_ok=True)
        probe = out / ".gripflow-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"{out}: output directory is not writable ({exc.strerror or exc}); "
                          "choose another --out or fix its permissions") from None
    digest = card_digest(card)
    fresh = Manifest(card.name, digest, card.kind, seed)
    old = load_manifest(out) if not overwrite else None
    if overwrite:
        shutil.rmtree(out / EPISODES_DIR, ignore_errors=True)
        (out / EPISODES_DIR).mkdir()
        (out / MANIFEST_NAME).unlink(missing_ok=True)
    elif old is not None and (old.card_digest, old.seed) != (digest, seed):
        raise CollectError(f"{out}: holds a collection of card {old.card_name!r} (digest {old.card_digest}) with "
                           f"seed {old.seed}, not card {card.name!r} (digest {digest}) with seed {seed}; "
                           "pass --overwrite to replace it or choose another --out")
    for partial in (out / EPISODES_DIR).glob(f"*{PARTIAL_SUFFIX}"):
        partial.unlink()  # left by a crash or kill -9: never a finished episode
    return old or fresh


def _finished(out: Path, manifest: Manifest, index: int) -> EpisodeEntry | None:
    """The entry of a finished, readable episode ``index``, or None to record it (again)."""
    path = out / episode_filename(index)
    if not path.exists():
        return None
    entry = manifest.by_index().get(index)
    try:
        with open_episode(path) as ep:
            if ep.header.seed != manifest.seed or ep.header.episode_index != index:
                return None
            s = ep.summary
            return entry or EpisodeEntry(index, manifest.seed, episode_filename(index), s.frames, s.status,
                                         s.reason, s.robot_time_s)
    except EpisodeError:
        path.unlink()  # torn (finished name but no footer): record again
        return None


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
        Episodes the collection should hold, ``>= 1``.
    seed : int
        Run seed; episode ``i`` depends only on (card, seed, i).
    workers : int
        Episodes recorded at once (local processes, or Ray tasks in flight; a
        local Ray cluster is started with this many CPUs).
    backend : {"local", "ray"}
    address : str, optional
        Ray cluster address (``"auto"`` joins a running one); default starts a local cluster.
    overwrite : bool
        Replace an existing collection of another card or seed.
    progress : callable, optional
        Called as ``progress(None, 0, total)`` before the first episode, then as
        ``progress(result, done, total)`` after each recorded one (``total`` = episodes to record).
    notice : callable, optional
        Hears of one-off waits: the first run after installing compiles the renderer's kernels.

    Raises
    ------
    CollectError, OutputError
        For bad arguments or an output that cannot be written.
    CollectInterrupted
        On Ctrl-C, after removing partial files.
    """
    if episodes < 1:
        raise CollectError(f"--episodes must be at least 1, got {episodes}")
    if workers < 1:
        raise CollectError(f"--workers must be at least 1, got {workers}")
    if backend not in BACKENDS:
        raise CollectError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    out = Path(out_dir)
    manifest = _prepare(out, card, seed, overwrite)
    entries = {}
    for i in range(episodes):
        e = _finished(out, manifest, i)
        if e is not None:
            entries[i] = e
    manifest = replace(manifest, episodes=tuple(entries.values()))
    write_manifest(out, manifest)
    pending = [i for i in range(episodes) if i not in entries]
    card_data = card_to_dict(card)
    if pending:
        if notice is not None and not kernels_cached():
            notice("compiling the renderer's kernels (once per installation, about 5 s)")
        warm_up()  # numba compiles the kernels once, here, and the workers load them from its cache
    if progress is not None:
        progress(None, 0, len(pending))
    t0 = time.perf_counter()
    frames = unphysical = 0
    robot_s = 0.0
    runner = run_tasks(record_one, [(card_data, seed, i, str(out)) for i in pending], workers=workers,
                       backend=backend, address=address)
    try:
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
                progress(result, done, len(pending))
    except KeyboardInterrupt:
        runner.close()
        for partial in (out / EPISODES_DIR).glob(f"*{PARTIAL_SUFFIX}"):
            partial.unlink(missing_ok=True)
        raise CollectInterrupted(f"interrupted: {len(entries)} of {episodes} episodes are finished in {out}; "
                                 "run the same command again to resume") from None
    return CollectSummary(str(out), card.name, len(entries), len(pending), episodes - len(pending), frames,
                          unphysical, robot_s, time.perf_counter() - t0)
