"""``gripflow eval gqcnn``: a trained GQ-CNN's classification of held-out grasps beside two baselines.

On the run's held-out objects (or images) when DATASET is what it trained on, on every datapoint
otherwise. Baselines, on the same datapoints: the majority label of the training split, and the
plain Ferrari–Canny metric read from the dataset (its threshold fitted on the training split), which
needs the mesh and is what the network has to do without. The ratio is the model's error rate
over the better baseline's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from gripflow.errors import CheckpointError
from gripflow.loaders.grasp.tensors import GQCNNDataset, gqcnn_fields
from gripflow.models.grasp.gqcnn import GQCNN, classification_metrics, predict

__all__ = ["GQCNNEvalResult", "evaluate_gqcnn", "load_gqcnn_run"]


@dataclass(frozen=True)
class GQCNNEvalResult:
    dataset: str
    run: str
    split: str
    datapoints: int
    metrics: dict  # method -> classification metrics

    def ratio(self, k: int = 0) -> float:
        """The model's error rate over the better baseline's (below 1: the model is better)."""
        err = {m: 1.0 - v["accuracy"] for m, v in self.metrics.items()}
        return err["gqcnn"] / max(min(err["majority"], err["ferrari_canny"]), 1e-12)

    def to_dict(self) -> dict:
        trim = {m: {k: v for k, v in d.items() if k != "pr_curve"} for m, d in self.metrics.items()}
        return {"dataset": self.dataset, "run": self.run, "split": self.split, "datapoints": self.datapoints,
                "metrics": trim, "pr_curve": self.metrics["gqcnn"]["pr_curve"], "error_ratio": self.ratio()}

    def describe(self) -> list[str]:
        lines = [f"{self.run} on {self.dataset} ({self.split}: {self.datapoints} grasps, "
                 f"{self.metrics['gqcnn']['positive_share']:.0%} positive)",
                 f"{'method':14s} {'accuracy':>9s} {'precision':>9s} {'recall':>7s} {'ROC AUC':>8s}"]
        for m, v in self.metrics.items():
            lines.append(f"{m:14s} {v['accuracy']:9.3f} {v['precision']:9.3f} {v['recall']:7.3f} {v['roc_auc']:8.3f}")
        lines.append(f"error rate, gqcnn / best baseline: {self.ratio():.3f}")
        return lines


def load_gqcnn_run(run_dir: str | Path) -> tuple[dict, GQCNN]:
    """(config, model) of a ``gripflow train gqcnn`` run."""
    run = Path(run_dir)
    try:
        cfg = json.loads((run / "config.json").read_text())
        model = GQCNN()
        model.load_state_dict(torch.load(run / "model.pt", weights_only=True))
        model.eval()
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as exc:
        raise CheckpointError(f"{run}: not a readable gqcnn run ({type(exc).__name__}: {exc}); train one with "
                              "`gripflow train gqcnn DATASET --out RUN`") from None
    return cfg, model


def evaluate_gqcnn(run_dir: str | Path, dataset: str | Path, *, split: str = "auto") -> GQCNNEvalResult:
    """Classify ``dataset``'s grasps with the run's GQ-CNN and the baselines (see the module's docstring)."""
    cfg, model = load_gqcnn_run(run_dir)
    d = cfg["dataset"]
    same = str(Path(dataset).resolve()) in d["roots"]
    fields = gqcnn_fields(dataset)
    kw = {"split_mode": d["split_mode"], "val_share": d["val_share"], "seed": d["seed"]}
    use_val = split == "val" or (split == "auto" and same)
    test = GQCNNDataset(fields, split="val" if use_val else "all", **kw)
    train = GQCNNDataset(fields, split="train" if same else "all", **kw)
    depth, pose, y = test.arrays(np.arange(len(test)))
    out = {"gqcnn": classification_metrics(predict(model, depth, pose), y)}
    majority = float(train.positive_share >= 0.5)
    out["majority"] = classification_metrics(np.full(len(y), majority), y)
    fc_train = fields["ferrari_canny"][train.rows]
    thresholds = np.unique(np.concatenate([[0.0], fc_train]))
    acc = [((fc_train > t) == train.labels[train.rows].astype(bool)).mean() for t in thresholds]
    t = float(thresholds[int(np.argmax(acc))])
    fc = fields["ferrari_canny"][test.rows]
    out["ferrari_canny"] = classification_metrics((fc > t).astype(float), y)
    out["ferrari_canny"]["roc_auc"] = classification_metrics(fc, y)["roc_auc"]
    return GQCNNEvalResult(str(dataset), str(run_dir), "val" if use_val else "all", len(y), out)
