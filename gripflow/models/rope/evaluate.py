"""Per-horizon node error of a GraphDLO run beside the static and rigid-follow baselines.

The error at horizon k is the mean Euclidean distance between predicted and
labelled nodes at t+k over every node of every held-out window; it is reported
in normalised units, millimetres (through the dataset's normalisation) and
pixels (through its calibration) when the dataset records them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from gripflow.loaders import GraphDLODataset
from gripflow.loaders.meta import dataset_units
from gripflow.models.rope.baselines import rigid_follow, static_rope
from gripflow.models.rope.graphdlo import GraphDLO, load_checkpoint, predict, read_run_config, run_features
from gripflow.models.rope.train import dataset_fingerprint

__all__ = ["EvalResult", "evaluate_graphdlo", "horizon_errors"]

METHODS = ("model", "static", "rigid_follow")


@dataclass(frozen=True)
class EvalResult:
    """Error per method and horizon: ``errors[unit][method]`` is a list over k = 1..T (None when unknown)."""

    dataset: str
    run: str
    split: str
    episodes: list
    windows: int
    horizon: int
    errors: dict = field(default_factory=dict)

    def ratio(self, k: int, unit: str = "norm") -> float:
        """Model error at horizon k over the best baseline's."""
        e = self.errors[unit]
        return e["model"][k - 1] / min(e["static"][k - 1], e["rigid_follow"][k - 1])

    def to_dict(self) -> dict:
        return {"dataset": self.dataset, "run": self.run, "split": self.split, "episodes": self.episodes,
                "windows": self.windows, "horizon": self.horizon, "errors": self.errors,
                "h1_error_ratio": self.ratio(1), "h10_error_ratio": self.ratio(min(10, self.horizon)),
                f"h{self.horizon}_error_ratio": self.ratio(self.horizon)}

    def describe(self) -> list[str]:
        """The command's summary: what was evaluated, the table, the ratios to the best baseline."""
        return [f"{self.run} on {self.dataset} ({self.split}: {len(self.episodes)} episodes, {self.windows} "
                f"windows): mean node error per horizon", self.table(),
                f"model / best baseline: h1 {self.ratio(1):.3f}, h{self.horizon} {self.ratio(self.horizon):.3f}"]

    def table(self) -> str:
        """A fixed-width table: one row per horizon, model and baselines in each unit."""
        units = [u for u in ("norm", "mm", "px") if self.errors.get(u)]
        head = "k " + "".join(f" {m + ' ' + u:>18s}" for u in units for m in METHODS)
        rows = [head]
        for k in range(self.horizon):
            rows.append(f"{k + 1:<2d}" + "".join(f" {self.errors[u][m][k]:18.4f}" for u in units for m in METHODS))
        return "\n".join(rows)


def horizon_errors(pred: np.ndarray, target: np.ndarray, units=None) -> dict:
    """Sums for the per-horizon mean node distance, per unit: {unit: (sum over k, count over k)}."""
    out = {"norm": (np.linalg.norm(pred - target, axis=-1).sum(axis=(0, 2)), np.full(pred.shape[1], pred.shape[0]
                                                                                      * pred.shape[2]))}
    if units is not None and units.x_m is not None:
        d = np.linalg.norm(units.to_m(pred) - units.to_m(target), axis=-1) * 1000.0
        out["mm"] = (d.sum(axis=(0, 2)), np.full(pred.shape[1], pred.shape[0] * pred.shape[2]))
        if units.calibration is not None:
            d = np.linalg.norm(units.to_px(pred) - units.to_px(target), axis=-1)
            ok = np.isfinite(d)
            out["px"] = (np.where(ok, d, 0).sum(axis=(0, 2)), ok.sum(axis=(0, 2)))
    return out


@torch.no_grad()
def evaluate_graphdlo(run_dir: str | Path, dataset: str | Path, *, split: str = "auto",
                      model: GraphDLO | None = None, batch_size: int = 4096, require_ok: bool = True) -> EvalResult:
    """Evaluate a run on the held-out episodes of ``dataset``.

    ``split="auto"``: the run's validation episodes when ``dataset`` is the one it
    was trained on (same fingerprint), every episode of another dataset. With
    ``require_ok`` (default) only windows whose frames are all unflagged count,
    whatever the run trained on.
    """
    cfg = read_run_config(run_dir)
    model = model or load_checkpoint(run_dir)
    c = model.config
    same = cfg.get("dataset", {}).get("fingerprint") == dataset_fingerprint(dataset)
    if split == "auto":
        split = "val" if same else "all"
    episodes = None
    if split == "val":
        if not same:
            from gripflow.datasets.lerobot_reader import DatasetError

            raise DatasetError(f"{dataset}: not the dataset {run_dir} was trained on, so it has no held-out split "
                               f"of that run; use split 'all'")
        episodes = cfg["dataset"]["val_episodes"]
    ds = GraphDLODataset(dataset, horizon=c.horizon, split="all", episodes=episodes, features=run_features(cfg),
                         require_ok=require_ok)
    if ds.n_nodes != c.n_nodes:
        from gripflow.models.rope.graphdlo import CheckpointError

        raise CheckpointError(f"{run_dir}: model expects {c.n_nodes} nodes, {dataset} has {ds.n_nodes}")
    units = dataset_units(dataset)
    sums: dict = {}
    torch.set_num_threads(2)
    for i in range(0, len(ds), batch_size):
        idx = np.arange(i, min(i + batch_size, len(ds)))
        b = ds.__getitems__(idx)
        nodes, grasp, actions = b["nodes"].numpy(), b["grasp"].numpy(), b["actions"].numpy()
        target = b["target"].numpy()
        preds = {"model": predict(model, b).numpy(),
                 "static": static_rope(nodes, c.horizon),
                 "rigid_follow": rigid_follow(nodes, grasp, actions, ds.gripper_at_start(idx), units.scale_m)}
        for method, pred in preds.items():
            for unit, (s, n) in horizon_errors(pred, target, units).items():
                acc = sums.setdefault(unit, {}).setdefault(method, [np.zeros(c.horizon), np.zeros(c.horizon)])
                acc[0] += s
                acc[1] += n
    errors = {unit: {m: (acc[0] / np.maximum(acc[1], 1)).tolist() for m, acc in by.items()}
              for unit, by in sums.items()}
    return EvalResult(str(dataset), str(run_dir), split, ds.episodes.tolist(), len(ds), c.horizon, errors)
