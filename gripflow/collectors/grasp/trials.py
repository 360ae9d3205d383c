"""``gripflow trial`` on a grasp dataset: a sample of its grasps executed in PyBullet, each recorded as an episode.

Each trial replays its grasp's scene from the scene's own episode (the dataset's provenance
lists them) and executes the grasp under the execution error of Dex-Net's noise model: the
jaws land off the planned centre by an offset drawn per axis with ``sigma_m`` (Dex-Net's grasp
pose σ, 5 mm, by default; the scene itself is replayed exactly, so there is no object pose
error), with their friction drawn from N(0.5, 0.1), at least 0.05. Trials go to
``OUT/episodes/trial_NNNNNN.mcap`` (:mod:`.trial`), and ``OUT/trials.csv`` lists each with its
dataset row, outcome and error, the label's jaw width and the pads' gap once they closed (``OUT/trials.json``:
the run's totals). The same dataset, seed and
count give the same trials.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.errors import DatasetError, OutputError

__all__ = ["TrialSummary", "run_trials", "trial_one"]

GRASP_SIGMA_M = 0.005
MU_MEAN, MU_SIGMA, MU_MIN = 0.5, 0.1, 0.05
MARKER = "trials.json"


@dataclass(frozen=True)
class TrialSummary:
    """What a trial run wrote: the folder, trials, successes, and the CSV of outcomes."""

    out: str
    trials: int
    successes: int
    table: str

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else 0.0


def trial_one(card_data: dict, sim: dict, trial: dict, seed: int, index: int, out_dir: str) -> dict:
    """Run and record one trial (the task a worker runs; plain arguments pickle well)."""
    from gripflow.collectors.grasp.trial import GraspTrial, GraspTrialWorkcell
    from gripflow.collectors.record import record_episode
    from gripflow.datasets.card import card_from_dict
    from gripflow.runtime import frame_worker

    frame_worker()
    card = card_from_dict(card_data)
    path = Path(out_dir) / "episodes" / f"trial_{index:06d}.mcap"
    t = GraspTrial(**trial)
    try:
        with GraspTrialWorkcell(card, seed, index, sim, t) as cell:
            result = record_episode(cell, path, seed=seed)
            return {"index": index, "row": t.row, "success": cell.success, "lift_m": cell.lift_m,
                    "closed_width_m": cell.closed_width_m, "status": result.status, "episode": path.name}
    except OSError as exc:
        raise OutputError(f"{path}: cannot write the trial's episode ({exc.strerror or exc})") from None


def run_trials(dataset: str | Path, out: str | Path, *, trials: int = 100, seed: int = 0, rows=None,
               sigma_m: float = GRASP_SIGMA_M, workers: int = 1, overwrite: bool = False,
               progress=None) -> TrialSummary:
    """Execute ``trials`` grasps of the grasp dataset ``dataset`` (drawn without replacement, or the given
    ``rows``) and record them under ``out``.

    Raises
    ------
    DatasetError
        When ``dataset`` is not a grasp dataset, or a scene's episode is missing.
    OutputError
        When ``out`` exists without ``overwrite`` (or is not an earlier trial run).
    """
    from gripflow.datasets.episode_reader import open_episode
    from gripflow.datasets.grasp import schema
    from gripflow.datasets.lerobot_reader import read_columns, read_info
    from gripflow.datasets.outputs import check_marked_output
    from gripflow.datasets.side_files import read_provenance
    from gripflow.parallel import run_tasks

    dataset, out = Path(dataset), Path(out)
    if not (dataset / "meta" / "info.json").is_file():
        raise DatasetError(f"{dataset}: not a LeRobot v3.0 dataset (no meta/info.json); trials run on datasets "
                           "made by `gripflow label` from grasp scenes")
    feats = read_info(dataset)["features"]
    missing = [k for k in (schema.POSE, schema.OBJECT) if k not in feats]
    if missing:
        raise DatasetError(f"{dataset}: not a grasp dataset (no {', '.join(missing)})")
    episodes = (read_provenance(dataset) or {}).get("episodes")
    if not isinstance(episodes, list):
        raise DatasetError(f"{dataset / 'meta' / 'gripflow.json'}: no list of source episodes; trials replay the "
                           "scenes of datasets written by `gripflow label`")
    if trials < 1 and rows is None:
        raise DatasetError(f"--trials must be at least 1, got {trials}")
    if check_marked_output(out, overwrite=overwrite, marker=MARKER, what="gripflow trial run"):
        shutil.rmtree(out) if out.is_dir() else out.unlink()
    cols = read_columns(dataset, [schema.POSE, schema.OBJECT, "episode_index"])
    n = len(cols["episode_index"])
    rng = np.random.default_rng([int(seed), 0x747269])
    chosen = np.asarray(rows, np.int64) if rows is not None else np.sort(rng.choice(n, min(trials, n), replace=False))
    scenes: dict[int, tuple[dict, dict]] = {}
    calls = []
    sigma = float(sigma_m)
    for k, r in enumerate(chosen.tolist()):
        e = int(cols["episode_index"][r, 0])
        if e not in scenes:
            if e >= len(episodes) or not Path(episodes[e]).is_file():
                raise DatasetError(f"{dataset}: episode {e}'s scene ({episodes[e] if e < len(episodes) else '?'}) "
                                   "is missing; trials replay the scene episodes the dataset was labelled from")
            with open_episode(episodes[e]) as ep:
                scenes[e] = (ep.header.card, dict(next(iter(ep.frames())).sim))
        pose = cols[schema.POSE][r].astype(np.float64)
        offset = rng.normal(0.0, sigma, 3)  # per axis, as the robust metric's draws
        mu = max(MU_MIN, float(rng.normal(MU_MEAN, MU_SIGMA)))
        trial = {"centre_m": tuple(pose[:3].tolist()), "axis": tuple(pose[3:6].tolist()), "width_m": float(pose[6]),
                 "object_index": int(cols[schema.OBJECT][r, 0]), "row": int(r),
                 "offset_m": tuple(offset.tolist()), "mu": mu}
        calls.append((scenes[e][0], scenes[e][1], trial, int(seed), k, str(out)))
    (out / "episodes").mkdir(parents=True)
    (out / MARKER).write_text(json.dumps({"dataset": str(dataset), "seed": int(seed), "trials": len(calls),
                                          "finished": False}, indent=2) + "\n")
    results = []
    for done, res in enumerate(run_tasks(trial_one, iter(calls), workers=workers), start=1):
        results.append(res)
        if progress is not None:
            progress(done, len(calls))
    results.sort(key=lambda r: r["index"])
    by_index = {c[4]: c[2] for c in calls}
    table = out / "trials.csv"
    tmp = out / "trials.csv.partial"
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["trial", "episode", "row", "success", "lift_m", "width_m", "closed_width_m", "offset_x_m",
                    "offset_y_m", "offset_z_m", "mu", "status"])
        for r in results:
            t = by_index[r["index"]]
            w.writerow([r["index"], r["episode"], r["row"], int(r["success"]), f"{r['lift_m']:.4f}",
                        f"{t['width_m']:.5f}", f"{r['closed_width_m']:.5f}",
                        *(f"{v:.5f}" for v in t["offset_m"]), f"{t['mu']:.4f}", r["status"]])
    os.replace(tmp, table)
    successes = int(sum(r["success"] for r in results))
    (out / MARKER).write_text(json.dumps({"dataset": str(dataset), "seed": int(seed), "trials": len(results),
                                          "successes": successes, "finished": True}, indent=2) + "\n")
    return TrialSummary(str(out), len(results), successes, str(table))
