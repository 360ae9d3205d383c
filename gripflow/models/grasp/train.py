"""``gripflow train gqcnn``: a GQ-CNN trained on a grasp dataset's datapoints, split object-wise by default.

The run directory gets ``model.pt`` (the state dict, with the input normalisation as a buffer) and
``config.json`` (the model, the dataset, the split's objects or images, the settings, the history).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from gripflow.datasets.outputs import check_run_dir
from gripflow.errors import GripflowError
from gripflow.loaders.grasp.tensors import GQCNNDataset, gqcnn_fields
from gripflow.models.grasp.gqcnn import GQCNNSettings, classification_metrics, predict, train_gqcnn

__all__ = ["MODEL", "GQCNNTrainResult", "train_from_options", "train_gqcnn_run"]

MODEL = "gqcnn"


@dataclass(frozen=True)
class GQCNNTrainResult:
    run_dir: str
    train_datapoints: int
    val_datapoints: int
    epochs: int
    minutes: float
    val: dict

    def describe(self) -> list[str]:
        v = self.val
        return [f"{self.run_dir}: GQ-CNN trained on {self.train_datapoints} datapoints, {self.epochs} epochs in "
                f"{self.minutes:.1f} min; held-out ({self.val_datapoints}): accuracy {v['accuracy']:.3f}, "
                f"ROC AUC {v['roc_auc']:.3f}, precision {v['precision']:.3f}, recall {v['recall']:.3f} "
                f"({v['positive_share']:.0%} positive)"]


def train_gqcnn_run(dataset: str | Path, run_dir: str | Path, settings: GQCNNSettings = GQCNNSettings(), *,
                    split_mode: str = "object", val_share: float = 0.2, augment: bool = True,
                    overwrite: bool = False, progress=None, threads: int = 2) -> GQCNNTrainResult:
    """Train a GQ-CNN on ``dataset`` (a grasp dataset) into ``run_dir``."""
    run = check_run_dir(run_dir, [dataset], overwrite=overwrite)
    fields = gqcnn_fields(dataset)
    kw = {"split_mode": split_mode, "val_share": val_share, "seed": settings.seed}
    train = GQCNNDataset(fields, split="train", augment=augment, **kw)
    val = GQCNNDataset(fields, split="val", **kw)
    if len(train) < 2 or len(val) < 1:
        raise GripflowError(f"{dataset}: {len(train)} training and {len(val)} held-out datapoints after the "
                            f"{split_mode}-wise split; label more scenes (or objects) to train on")
    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    budget = settings.minutes * 60.0

    def report(epoch, epochs, h):
        if progress is not None:
            progress(epoch, h["steps"], h["loss"], time.perf_counter() - t0, budget)

    model, info = train_gqcnn(train, val, settings, progress=report)
    minutes = (time.perf_counter() - t0) / 60.0
    d, p, y = val.arrays(np.arange(len(val)))
    metrics = classification_metrics(predict(model, d, p), y)
    run.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), run / "model.pt")
    groups = val.objects if split_mode == "object" else val.images
    cfg = {"model": MODEL,
           "dataset": {"roots": [str(Path(dataset).resolve())], "split_mode": split_mode, "val_share": val_share,
                       "seed": settings.seed, "val_groups": sorted({int(g) for g in groups[val.rows]})},
           "train": {**asdict(settings), "augment": augment, "history": info["history"], "norm": info["norm"],
                     "minutes": minutes, "val": metrics}}
    (run / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    return GQCNNTrainResult(str(run), len(train), len(val), len(info["history"]), minutes, metrics)


def train_from_options(dataset, run_dir, options: dict, *, overwrite: bool = False, progress=None):
    """:func:`train_gqcnn_run` from the command line's options."""
    settings = replace(GQCNNSettings(), **{k: options[k] for k in ("minutes", "epochs", "batch_size", "lr", "seed")
                                           if k in options},
                       optimizer="sgd" if options.get("sgd") else "adam", subtract=not options.get("no_subtract"))
    return train_gqcnn_run(dataset, run_dir, settings, split_mode="image" if options.get("image_wise") else "object",
                           val_share=options.get("val_share", 0.2), augment=not options.get("no_augment", False),
                           overwrite=overwrite, progress=progress)
