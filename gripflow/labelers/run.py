"""``gripflow label``: raw episodes in, a LeRobot v3.0 dataset out, resumable and parallel, for any task.

The episodes' kind (their header's ``workcell``, or the ``--card`` of a folder of
images) picks the task's labeller (:func:`~gripflow.labelers.labeller.labeller_for`);
everything else here (the cache and its key, the workers, the dataset and its
side files) is the same for every task.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from gripflow.datasets.card import card_from_dict
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.image_folder import find_images, images_to_episode
from gripflow.datasets.episode_video import EncodedVideo, codec_named
from gripflow.datasets.layout import find_episodes
from gripflow.datasets.lerobot import LeRobotWriter
from gripflow.datasets.lock import OutputLock, sibling_lock_path
from gripflow.datasets.outputs import (LABEL_CACHE_MARKER, check_not_input, check_replaceable, is_output,
                                       remove_output)
from gripflow.datasets.side_files import CALIBRATION_COPY, REASONS_FILE, reason_category, write_reasons
from gripflow.errors import DatasetError, EpisodeError, GripflowError, OutputError
from gripflow.labelers.calibration.lookup import load_calibration
from gripflow.labelers.episode_task import gripflow_version, label_key, label_task, video_key, video_paths
from gripflow.labelers.labeller import Labeller, labeller_for
from gripflow.labelers.labels import EpisodeLabels
from gripflow.parallel import run_tasks

__all__ = ["LabelSummary", "label_directory", "label_key"]

def _header(path):
    with open_episode(path) as ep:
        return ep.header


@dataclass(frozen=True)
class LabelSummary:
    """What a labelling run produced: counts, flags per reason, the task's own figures, failed files.

    ``details`` holds what the task's labeller summarises (the rope's ``length_px``: card →
    {mean, std, p05, p95, frames}); ``lines`` is how the command prints them.
    """

    out: str
    kind: str
    episodes: int
    frames: int
    flagged: int
    reasons: dict = field(default_factory=dict)
    details: dict = field(default_factory=dict)
    failed: dict = field(default_factory=dict)  # file → error
    lines: tuple = ()
    rows: str = "frames"  # what the dataset's rows are (the labeller's ``rows_name``: a grasp dataset's are grasps)

    @property
    def flagged_share(self) -> float:
        return self.flagged / self.frames if self.frames else 0.0


def _size(path: str) -> int:
    try:
        return os.stat(path).st_size
    except OSError:
        return 0


def label_directory(raw_dir: str | Path, calibration_file: str | Path | None, out: str | Path, *, workers: int = 1,
                    backend: str = "local", address: str | None = None, overwrite: bool = False,
                    progress=None, card=None, states_csv: str | Path | None = None, notice=None,
                    video_codec: str = "av1") -> LabelSummary:
    """Label every episode under ``raw_dir`` and write a LeRobot v3.0 dataset to ``out``.

    ``raw_dir`` is a collection (or a folder of ``.mcap`` episodes), or a plain
    folder of images, which then needs the ``card`` that describes its camera and
    rope (and takes an optional ``states_csv`` of gripper states). The episodes' kind
    picks the labeller; ``calibration_file`` is needed by those that map pixels to the
    plate (the rope's) and may be None for the others. Labels are
    cached per episode in ``<out>.labels/`` until the dataset is written, so an
    interrupted run resumes; a cached episode is kept only when everything its
    labels depend on is unchanged (:func:`label_key`), else it is labelled again.
    A torn or foreign episode file is reported in the summary, by name, and the
    others go on. ``notice(message)``, when given, hears of one-off waits (the
    first run compiles the labeller's kernels).

    Each worker encodes the base camera of the episodes it labels (``video_codec``: "av1",
    LeRobot's default, or "h264") into the cache beside their labels; the dataset writer only
    appends those streams to the dataset's video files, so the writing scales with the workers.

    Raises
    ------
    OutputError
        When ``out`` (or its cache) is an input or holds one, exists without ``overwrite``, or is
        not a gripflow dataset that ``overwrite`` may replace.
    LockedError
        When another live process is labelling into ``out``.
    """
    out, raw_dir = Path(out), Path(raw_dir)
    if out.name in ("", ".", ".."):
        out = out.resolve()
    cache = out.with_name(out.name + ".labels")
    inputs = [raw_dir, calibration_file, states_csv]
    for target in (out, cache, out.with_name(out.name + ".partial")):
        check_not_input(target, [i for i in inputs if i is not None])
    _check_out(out, overwrite)
    if not raw_dir.exists():
        raise EpisodeError(raw_dir, "no such file or directory")
    labeller = _labeller_of(raw_dir, card)
    if labeller.needs_calibration and calibration_file is None:
        raise OutputError(f"{raw_dir}: {labeller.kind} episodes are labelled through a calibration: pass "
                          "--calibration CALIB_FILE (made by `gripflow calibrate` from a calibration collection)")
    calib = load_calibration(calibration_file) if calibration_file is not None else None  # fail early if bad
    if not out.parent.is_dir():
        try:
            out.parent.mkdir(parents=True)
        except OSError as exc:
            raise OutputError(f"{out.parent}: cannot create the dataset's folder ({exc.strerror})") from None
    with OutputLock(sibling_lock_path(out), f"{out} (a dataset being labelled)"):
        _check_out(out, overwrite)  # again, holding the lock: another run may have finished meanwhile
        if cache.exists() and overwrite:
            remove_output(cache, "label cache")
        elif cache.exists() and any(cache.iterdir()) and not is_output(cache, "label cache"):
            raise OutputError(f"{cache}: exists and is not a gripflow label cache; move it away")
        try:
            return _label(labeller, raw_dir, calibration_file, calib, out, cache, workers, backend, address,
                          progress, card, states_csv, notice, video_codec)
        except GripflowError:
            if cache.is_dir() and not any(cache.glob("*.npz")):  # nothing worth keeping for a resume
                remove_output(cache, "label cache")
            raise


def _check_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not overwrite:
        raise OutputError(f"{out}: exists; pass --overwrite to replace it")
    if out.exists():
        check_replaceable(out, "dataset")


def _labeller_of(raw_dir: Path, card) -> Labeller:
    """The labeller of the episodes under ``raw_dir`` (by the first one's kind), or of ``card``'s kind."""
    if _is_image_folder(raw_dir):
        if card is None:
            raise OutputError(f"{raw_dir}: a folder of images needs --card, the card of its camera and rope")
        return labeller_for(card.kind, where=raw_dir)
    files = find_episodes(raw_dir)
    if not files:
        raise EpisodeError(raw_dir, "no episodes found (no .mcap files, no episodes/ folder, no images)")
    errors = []
    for f in files:  # the first readable header; a torn first episode is reported with the others later
        try:
            kind = _header(f).kind
        except EpisodeError as exc:
            errors.append(str(exc))
            continue
        return labeller_for(kind, where=f)
    raise EpisodeError(raw_dir, "no episode could be labelled: " + "; ".join(errors))


def _label(labeller: Labeller, raw_dir: Path, calibration_file, calib, out: Path, cache: Path, workers, backend,
           address, progress, card, states_csv, notice, video_codec) -> LabelSummary:
    codec = codec_named(video_codec).name
    cache.mkdir(parents=True, exist_ok=True)
    (cache / LABEL_CACHE_MARKER).touch()
    for pattern in ("*.tmp.npz", "*.mp4.partial", "*.json.tmp"):  # a killed worker's unfinished files
        for stale in cache.glob(pattern):
            stale.unlink()
    files = _sources(raw_dir, cache, card, states_csv)
    # the very bytes hashed, labelled with and copied
    calib_bytes = Path(calibration_file).read_bytes() if calibration_file is not None else None
    calib_sha = hashlib.sha256(calib_bytes).hexdigest() if calib_bytes is not None else ""
    calib_arg = str(calibration_file) if calibration_file is not None else None
    # cached by file name: an episode added or removed elsewhere in the list leaves the others' labels valid
    # every worker, this process too when it is the only one, labels and encodes on one core
    calls = [(labeller.kind, str(f), calib_arg, calib_sha, str(cache / f"{f.stem}.npz"), codec, 1) for f in files]
    if notice is not None and not labeller.kernels_cached():
        notice("compiling the labeller's kernels (once per installation, about 15 s)")
    labeller.warm_up()  # compiled once here, not in every worker
    failed, keys = {}, {}
    workers = max(1, min(workers, len(calls)))  # no idle worker processes to start
    # longest episodes first, so that no worker is left with a long one at the end (the dataset keeps name order)
    order = sorted(calls, key=lambda c: -_size(c[1])) if workers > 1 else calls
    with contextlib.closing(run_tasks(label_task, order, workers=workers, backend=backend,
                                      address=address)) as runner:
        for done, (path, error, key) in enumerate(runner, start=1):
            if error:
                failed[path] = error
            keys[path] = key
            if progress is not None:
                progress(done, len(calls))
    labelled = []
    for kind, path, _, _, target, _, _ in calls:
        if path in failed:
            continue
        lab = EpisodeLabels.load(target, key=keys[path])
        mp4, described = video_paths(Path(target))
        video = EncodedVideo.load(described, key=video_key(keys[path], codec), stream=mp4)
        if lab is None or video is None:
            raise OutputError(f"{target}: the labels or video written this run cannot be read back; is {cache} "
                              "shared with another run?")
        labelled.append((path, lab, video))
    if not labelled:
        raise EpisodeError(raw_dir, "no episode could be labelled: " + "; ".join(failed.values()))
    first = labelled[0][1]
    header = _header(labelled[0][0])
    cam = header.camera
    feats = labeller.features([lab for _, lab, _ in labelled], cam)
    numeric = [k for k, f in feats.items() if f.dtype != "video"]
    summary = _summarise(labeller, out, labelled, failed)
    calibration = {} if calib is None else {"calibration": {"file": str(calibration_file), "sha256": calib_sha,
                                                            "copy": CALIBRATION_COPY, "residuals": calib.residuals}}
    provenance = {"gripflow_version": gripflow_version(), "task": labeller.kind, "source": str(raw_dir), **calibration,
                  **labeller.provenance(card_from_dict(header.card)), "episodes": [p for p, _, _ in labelled],
                  "failed": failed, "summary": {"frames": summary.frames, "flagged": summary.flagged,
                                                "reasons": summary.reasons, **summary.details}}
    for path, lab, video in labelled:  # one camera and rate per dataset
        if (video.width_px, video.height_px, video.fps) != (cam.width_px, cam.height_px, first.fps):
            raise EpisodeError(path, f"its camera is {video.width_px}x{video.height_px} at {video.fps} fps, "
                                     f"{labelled[0][0]}'s {cam.width_px}x{cam.height_px} at {first.fps} fps; label "
                                     "the episodes of each camera and rate into a dataset of their own")
    with LeRobotWriter(out, fps=first.fps, features=feats, robot_type="cloudgripper", extra_info=provenance,
                       codec=codec, before_finish=lambda work: _side_files(work, calib_bytes, labelled)) as w:
        for path, lab, video in labelled:
            try:
                w.add_episode({k: lab.arrays[k] for k in numeric}, {labeller.video: video},
                              task=labeller.task_text(lab))
            except DatasetError as exc:  # its cached stream is damaged: forget it, so the next run encodes it again
                video_paths(Path(video.path).with_suffix(".npz"))[1].unlink(missing_ok=True)
                raise EpisodeError(path, f"{exc}; its cached video is dropped: run the same command again to "
                                         "encode it afresh") from None
    remove_output(cache, "label cache")
    return summary


def _side_files(work: Path, calibration: bytes | None, labelled) -> None:
    """The calibration copy and the reasons table, written into the dataset before it is renamed into place."""
    if calibration is not None:
        (work / CALIBRATION_COPY).write_bytes(calibration)
    write_reasons(work / REASONS_FILE, [lab.reasons for _, lab, _ in labelled])


def _sources(raw_dir: Path, cache: Path, card, states_csv) -> list[Path]:
    """The episode files to label; a folder of images becomes one episode in the cache first."""
    if _is_image_folder(raw_dir):
        if card is None:
            raise OutputError(f"{raw_dir}: a folder of images needs --card, the card of its camera and rope")
        target = cache / "source" / "episode_000000.mcap"
        target.parent.mkdir(parents=True, exist_ok=True)
        # made again every run (the same images, card and states give the same bytes), so the cache key
        # sees any change to them
        images_to_episode(raw_dir, card, target, states_csv=states_csv, versions={"gripflow": gripflow_version()})
        return [target]
    return find_episodes(raw_dir)


def _is_image_folder(raw_dir: Path) -> bool:
    return raw_dir.is_dir() and not list(raw_dir.glob("*.mcap")) and not (raw_dir / "episodes").is_dir() \
        and bool(find_images(raw_dir))


def _summarise(labeller: Labeller, out: Path, labelled, failed) -> LabelSummary:
    reasons = Counter()
    frames = flagged = 0
    for _, lab, _ in labelled:
        frames += lab.frames
        for r in lab.reasons:
            if r:
                flagged += 1
                for part in r.split("; "):
                    reasons[reason_category(part)] += 1
    share = {k: v / frames for k, v in reasons.most_common()}
    details = labeller.summarise([lab for _, lab, _ in labelled])
    return LabelSummary(str(out), labeller.kind, len(labelled), frames, flagged, share, details, failed,
                        tuple(labeller.describe(details)), labeller.rows_name)
