"""``gripflow label``: raw episodes in, a LeRobot v3.0 dataset out, resumable and parallel."""

from __future__ import annotations

import functools

import hashlib
import os
import re
import shutil
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from gripflow.datasets.card import card_from_dict
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.image_folder import find_images, images_to_episode
from gripflow.datasets.lerobot import Feature, LeRobotWriter
from gripflow.errors import EpisodeError, OutputError
from gripflow.labelers.calibrate import episode_files
from gripflow.labelers.calibration import load_calibration
from gripflow.labelers.episode import EpisodeLabels, Normaliser, label_episode
from gripflow.labelers.warm import kernels_cached, warm_up
from gripflow.parallel import run_tasks
from gripflow.runtime import frame_worker

__all__ = ["LabelSummary", "label_directory"]

VIDEO_KEY = "observation.images.base"
CALIBRATION_COPY = "meta/calibration.json"  # the calibration that made the dataset, copied in
REASONS_FILE = "meta/gripflow_reasons.parquet"  # why each flagged frame was flagged


def _write_reasons(path: Path, labels: list) -> None:
    """One row per flagged frame: episode_index, frame_index, reason."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    eps, frames, reasons = [], [], []
    for e, lab in enumerate(labels):
        for f, r in enumerate(lab.reasons):
            if r:
                eps.append(e)
                frames.append(f)
                reasons.append(str(r))
    table = pa.table({"episode_index": pa.array(eps, pa.int64()), "frame_index": pa.array(frames, pa.int64()),
                      "reason": pa.array(reasons, pa.string())})
    pq.write_table(table, path)


def _header(path):
    with open_episode(path) as ep:
        return ep.header


@dataclass(frozen=True)
class LabelSummary:
    """What a labelling run produced: counts, flags per reason, rope lengths per card, failed files."""

    out: str
    episodes: int
    frames: int
    flagged: int
    reasons: dict = field(default_factory=dict)
    length_px: dict = field(default_factory=dict)  # card → {mean, std, p05, p95}
    failed: dict = field(default_factory=dict)  # file → error

    @property
    def flagged_share(self) -> float:
        return self.flagged / self.frames if self.frames else 0.0


def _calibration(path: str):
    """A worker's calibration, loaded once per file version: its lookup table is built on first use."""
    st = os.stat(path)
    return _load_calibration_version(path, st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=2)
def _load_calibration_version(path: str, mtime_ns: int, size: int):
    return load_calibration(path)


def _label_task(path: str, calibration_file: str, cache: str) -> tuple[str, str]:
    """Label one episode into ``cache`` (.npz); returns (path, error or "")."""
    frame_worker()  # one episode is one worker's, on one core
    target = Path(cache)
    if target.exists():
        return path, ""
    try:
        labels = label_episode(path, _calibration(calibration_file))
    except EpisodeError as exc:
        return path, str(exc)
    tmp = target.with_name(target.stem + ".tmp.npz")
    labels.save(tmp)
    os.replace(tmp, target)
    return path, ""


def _features(n_nodes: int, with_sim: bool, height: int, width: int) -> dict[str, Feature]:
    xy = tuple(f"{a}{i}" for i in range(n_nodes) for a in ("x", "y"))
    feats = {
        VIDEO_KEY: Feature("video", (height, width, 3), ("height", "width", "channels")),
        "observation.state": Feature("float32", (4,), ("x", "y", "theta", "opening")),
        "observation.rope.nodes": Feature("float32", (2 * n_nodes,), xy),
        "observation.rope.nodes_px": Feature("float32", (2 * n_nodes,), xy),
        "observation.rope.grasp_node": Feature("int64", (1,), ("node",)),
        "action": Feature("float32", (3,), ("x", "y", "theta")),
        "command.waypoint": Feature("float32", (3,), ("x", "y", "theta")),
        "label.ok": Feature("bool", (1,), ("ok",)),
        "label.length_px": Feature("float32", (1,), ("length_px",)),
        "label.extrapolated_nodes": Feature("int64", (1,), ("nodes",)),
    }
    if with_sim:
        feats["sim.rope.nodes"] = Feature("float32", (2 * n_nodes,), xy)
        feats["sim.rope.nodes_px"] = Feature("float32", (2 * n_nodes,), xy)
    return feats


def _frames_rgb(path: str, shape: tuple[int, int]):
    """The episode's images as RGB for the video; an unreadable one becomes black (already flagged)."""
    with open_episode(path) as ep:
        for frame in ep.frames():
            try:
                yield cv2.cvtColor(frame.image.decode(), cv2.COLOR_BGR2RGB)
            except ValueError:
                yield np.zeros((*shape, 3), np.uint8)


def label_directory(raw_dir: str | Path, calibration_file: str | Path, out: str | Path, *, workers: int = 1,
                    backend: str = "local", address: str | None = None, overwrite: bool = False,
                    progress=None, card=None, states_csv: str | Path | None = None, notice=None) -> LabelSummary:
    """Label every episode under ``raw_dir`` and write a LeRobot v3.0 dataset to ``out``.

    ``raw_dir`` is a collection (or a folder of ``.mcap`` episodes), or a plain
    folder of images, which then needs the ``card`` that describes its camera and
    rope (and takes an optional ``states_csv`` of gripper states). Labels are
    cached per episode in ``<out>.labels/`` until the dataset is written, so an
    interrupted run resumes. A torn or foreign episode file is reported in the
    summary, by name, and the others go on. ``notice(message)``, when given, hears
    of one-off waits (the first run compiles the labeller's kernels).
    """
    out = Path(out)
    if out.exists() and not overwrite:
        raise OutputError(f"{out}: exists; pass --overwrite to replace it")
    calib = load_calibration(calibration_file)  # fail early on a bad calibration file
    cache = out.with_name(out.name + ".labels")
    if overwrite and cache.exists():
        shutil.rmtree(cache)
    cache.mkdir(parents=True, exist_ok=True)
    files = _sources(Path(raw_dir), cache, card, states_csv)
    calls = [(str(f), str(calibration_file), str(cache / f"{i:06d}_{f.stem}.npz")) for i, f in enumerate(files)]
    if notice is not None and not kernels_cached():
        notice("compiling the labeller's kernels (once per installation, about 15 s)")
    warm_up()  # compiled once here, not in every worker
    failed = {}
    for done, (path, error) in enumerate(run_tasks(_label_task, calls, workers=workers, backend=backend,
                                                   address=address), start=1):
        if error:
            failed[path] = error
        if progress is not None:
            progress(done, len(calls))
    labelled = [(c[0], EpisodeLabels.load(c[2])) for c in calls if c[0] not in failed]
    if not labelled:
        raise EpisodeError(Path(raw_dir), "no episode could be labelled: " + "; ".join(failed.values()))
    first = labelled[0][1]
    n_nodes = first.arrays["observation.rope.nodes"].shape[1] // 2
    with_sim = all("sim.rope.nodes" in lab.arrays for _, lab in labelled)
    header = _header(labelled[0][0])
    cam = header.camera
    feats = _features(n_nodes, with_sim, cam.height_px, cam.width_px)
    numeric = [k for k, f in feats.items() if f.dtype != "video"]
    summary = _summarise(out, labelled, failed)
    norm = Normaliser.from_card(card_from_dict(header.card))
    provenance = {"gripflow_version": _version(), "source": str(raw_dir), "calibration": {
        "file": str(calibration_file), "sha256": hashlib.sha256(Path(calibration_file).read_bytes()).hexdigest(),
        "copy": CALIBRATION_COPY, "residuals": calib.residuals},
        "normaliser": {"x_m": list(norm.x_m), "y_m": list(norm.y_m)}, "episodes": [p for p, _ in labelled], "failed": failed,
        "summary": {"frames": summary.frames, "flagged": summary.flagged, "reasons": summary.reasons,
                    "length_px": summary.length_px}}
    with LeRobotWriter(out, fps=first.fps, features=feats, robot_type="cloudgripper", extra_info=provenance) as w:
        for path, lab in labelled:
            w.add_episode({k: lab.arrays[k] for k in numeric}, {VIDEO_KEY: _frames_rgb(path, (cam.height_px, cam.width_px))},
                          task=f"manipulate the rope ({lab.card_name})")
    shutil.copyfile(calibration_file, out / CALIBRATION_COPY)
    _write_reasons(out / REASONS_FILE, [lab for _, lab in labelled])
    shutil.rmtree(cache, ignore_errors=True)
    return summary


def _sources(raw_dir: Path, cache: Path, card, states_csv) -> list[Path]:
    """The episode files to label; a folder of images becomes one episode in the cache first."""
    if raw_dir.is_dir() and not list(raw_dir.glob("*.mcap")) and not (raw_dir / "episodes").is_dir() \
            and find_images(raw_dir):
        if card is None:
            raise OutputError(f"{raw_dir}: a folder of images needs --card, the card of its camera and rope")
        target = cache / "source" / "episode_000000.mcap"
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            images_to_episode(raw_dir, card, target, states_csv=states_csv, versions={"gripflow": _version()})
        return [target]
    return episode_files(raw_dir)


def _summarise(out: Path, labelled, failed) -> LabelSummary:
    reasons, lengths = Counter(), {}
    frames = flagged = 0
    for _, lab in labelled:
        frames += lab.frames
        for r in lab.reasons:
            if r:
                flagged += 1
                for part in r.split("; "):
                    reasons[reason_category(part)] += 1
        ok = lab.arrays["label.ok"].ravel()
        lengths.setdefault(lab.card_name, []).extend(lab.arrays["label.length_px"].ravel()[ok].tolist())
    dist = {card: {"mean": float(np.mean(v)), "std": float(np.std(v)), "p05": float(np.percentile(v, 5)),
                   "p95": float(np.percentile(v, 95)), "frames": len(v)} for card, v in lengths.items() if v}
    share = {k: v / frames for k, v in reasons.most_common()}
    return LabelSummary(str(out), len(labelled), frames, flagged, share, dist, failed)


def reason_category(reason: str) -> str:
    """A reason without its particulars: "unresolvable crossing (a junction of 5 branches)" → "unresolvable crossing"."""
    return re.sub(r"\d+(\.\d+)?", "N", reason.split(" (")[0])


def _version() -> str:
    import gripflow

    return gripflow.__version__
