"""Scoring the pose predictors on a moving-object dataset's held-out tracks: position and turn error at 0.2, 0.5
and 1 s look-ahead, per path kind, for the MLP, the LSTM, the tuned Kalman filter and the static object."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.moving.paths import KINDS
from gripflow.errors import DatasetError
from gripflow.loaders.moving.tracks import REPORT_S, load_tracks, windows
from gripflow.models.moving.kalman import StaticPredictor
from gripflow.models.moving.nets import NetPredictor
from gripflow.models.moving.online import online_errors
from gripflow.models.moving.train import load_pose_run, replace_kf

__all__ = ["METHODS", "PoseEvalResult", "evaluate_pose"]

METHODS = ("mlp", "lstm", "kalman", "static")


@dataclass(frozen=True)
class PoseEvalResult:
    """``mm[method][kind]`` and ``deg[method][kind]``: the mean error at each of ``horizons_s``; kind ``"all"`` pools
    every window."""

    dataset: str
    run: str
    split: str
    episodes: list
    windows: dict  # by kind
    horizons_s: tuple
    mm: dict
    deg: dict

    def ratio(self, k: int = -1) -> float:
        """The better network's position error over the Kalman filter's, all windows, at horizon index ``k``."""
        e = self.mm
        return min(e["mlp"]["all"][k], e["lstm"]["all"][k]) / e["kalman"]["all"][k]

    def to_dict(self) -> dict:
        out = {"dataset": self.dataset, "run": self.run, "split": self.split, "episodes": self.episodes,
               "windows": self.windows, "horizons_s": list(self.horizons_s), "mm": self.mm, "deg": self.deg,
               "best_net_over_kalman_1s": self.ratio()}
        for kind in KINDS:
            for m in METHODS:
                if kind in self.mm[m]:
                    out[f"pred_error_mm_1s_{kind}_{m}"] = self.mm[m][kind][-1]
        return out

    def describe(self) -> list[str]:
        lines = [f"{self.run} on {self.dataset} ({self.split}: {len(self.episodes)} episodes): position error (mm) "
                 f"at {', '.join(f'{h} s' for h in self.horizons_s)} ahead, turn error (deg) 1 s ahead"]
        kinds = [k for k in (*KINDS, "all") if k in self.mm["kalman"]]
        lines.append(f"{'':12s}" + "".join(f"{m:>22s}" for m in METHODS))
        for kind in kinds:
            cells = "".join(f"{' / '.join(f'{v:.1f}' for v in self.mm[m][kind]):>16s} {self.deg[m][kind][-1]:4.1f}°"
                            for m in METHODS)
            lines.append(f"{kind:12s}{cells}   ({self.windows[kind]} windows)")
        lines.append(f"best network / Kalman filter 1 s ahead: {self.ratio():.3f}")
        return lines


def evaluate_pose(run_dir: str | Path, dataset, *, split: str = "auto") -> PoseEvalResult:
    """Run every predictor online over ``dataset``'s tracks (the run's held-out episodes when it trained on it and
    ``split`` is "auto" or "val"; every episode for "all")."""
    cfg, kf, nets = load_pose_run(run_dir)
    tracks = load_tracks(dataset)
    same = str(Path(dataset).resolve()) in cfg["dataset"]["roots"]
    if split == "auto":
        split = "val" if same else "all"
    if split == "val":
        if not same:
            raise DatasetError(f"{dataset}: not the dataset {run_dir} was trained on, so it has no held-out split of "
                               "that run; use split 'all'")
        keep = set(cfg["dataset"]["val_episodes"])
        tracks = [t for t in tracks if t.episode in keep]
    history = cfg["history"]
    wins = windows(tracks, history=history)
    if len(wins) == 0:
        raise DatasetError(f"{dataset}: no windows in its {split} split to score on")
    predictors = {"mlp": NetPredictor("mlp", nets["mlp"], replace_kf(kf), history=history),
                  "lstm": NetPredictor("lstm", nets["lstm"], replace_kf(kf), history=history), "kalman": kf,
                  "static": StaticPredictor()}
    mm, deg = {}, {}
    kinds = {KINDS[k] for k in np.unique(wins.kind)}
    for name, pred in predictors.items():
        pos, turn = online_errors(pred, tracks, wins)
        mm[name], deg[name] = {}, {}
        for kind in [k for k in KINDS if k in kinds] + ["all"]:
            sel = np.ones(len(wins), bool) if kind == "all" else wins.kind == KINDS.index(kind)
            mm[name][kind] = [float(v) for v in np.nanmean(pos[sel], axis=0) * 1000]
            deg[name][kind] = [float(v) for v in np.degrees(np.nanmean(turn[sel], axis=0))]
    counts = {kind: int((wins.kind == KINDS.index(kind)).sum()) for kind in KINDS if kind in kinds}
    counts["all"] = len(wins)
    return PoseEvalResult(str(dataset), str(run_dir), split, sorted({int(e) for e in wins.episode}), counts,
                          tuple(REPORT_S), mm, deg)
