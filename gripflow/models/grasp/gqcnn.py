"""The grasp-quality CNN of Dex-Net 2.0 (Mahler et al. 2017), in torch, with its training recipe and metrics.

Image stream (1 x 32 x 32 depth crop, normalised):
conv 7x7x64 → conv 5x5x64 → max-pool 2 → LRN → conv 3x3x64 → conv 3x3x64 → max-pool 2 → LRN → fc 1024.
Pose stream (the gripper depth, normalised): fc 16. Merged: fc 1024 → fc 2 (logits: bad, good grasp).
ReLU after every layer but the last; "same" padding.

Training (:func:`train_gqcnn`, :class:`GQCNNSettings`): Adam at 1e-3 on the crop minus the gripper depth by
default (Dex-Net's SGD with momentum 0.9 at 0.01 on the plain depth with ``optimizer="sgd"``, ``lr=0.01``,
``subtract=False``), the learning rate decayed by 0.95 every 0.66 epoch, batch 64, L2 5e-4 on the weights,
cross-entropy, within a wall-time budget.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

__all__ = ["ChannelLRN", "GQCNN", "GQCNNSettings", "classification_metrics", "predict", "roc_auc", "train_gqcnn"]


class ChannelLRN(nn.LocalResponseNorm):
    """torch's local response normalisation across channels, computed with a running sum over the channels.

    The same maths as :class:`torch.nn.LocalResponseNorm` (``b_c = a_c / (k + alpha/n * sum of a^2 over the
    n channels around c, zero-padded)^beta``), which pools a padded 3-D volume instead and is twice as slow on the
    CPU (a GQ-CNN training step is 3-7 % faster with this one).
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() < 3:
            return super().forward(x)
        n = self.size
        sq = torch.nn.functional.pad(x * x, (0, 0) * (x.dim() - 2) + (n // 2 + 1, (n - 1) // 2))
        run = torch.cumsum(sq, dim=1)
        window = run[:, n:] - run[:, :-n]
        return x / (self.k + self.alpha / n * window).pow(self.beta)


class GQCNN(nn.Module):
    """Dex-Net 2.0's GQ-CNN; ``forward(depth (B, 1, 32, 32), pose (B, 1)) -> logits (B, 2)``.

    ``norm`` holds the training set's depth and pose mean and std (buffers, saved with the weights).
    ``subtract`` (gqcnn's ``im_depth_sub`` input mode): the image stream sees the crop minus the gripper
    depth, the object's shape relative to the jaws rather than the camera's height. It is a buffer saved
    with the weights, so a loaded state dict sets it; :class:`GQCNNSettings` trains with it on.
    """

    def __init__(self, image_px: int = 32, *, subtract: bool = False):
        super().__init__()
        self.image = nn.Sequential(
            nn.Conv2d(1, 64, 7, padding=3), nn.ReLU(),
            nn.Conv2d(64, 64, 5, padding=2), nn.ReLU(), nn.MaxPool2d(2), ChannelLRN(5, 1e-4, 0.75, 2.0),
            nn.Conv2d(64, 64, 3, padding=1), nn.ReLU(),
            nn.Conv2d(64, 64, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2), ChannelLRN(5, 1e-4, 0.75, 2.0),
            nn.Flatten(), nn.Linear(64 * (image_px // 4) ** 2, 1024), nn.ReLU())
        self.pose = nn.Sequential(nn.Linear(1, 16), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(1024 + 16, 1024), nn.ReLU(), nn.Linear(1024, 2))
        self.register_buffer("norm", torch.tensor([0.0, 1.0, 0.0, 1.0]))  # depth mean, std, pose mean, std
        self.register_buffer("subtract", torch.tensor(bool(subtract)))

    def forward(self, depth: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        if bool(self.subtract):
            depth = depth - pose.reshape(-1, 1, 1, 1)
        d = (depth - self.norm[0]) / self.norm[1]
        p = (pose - self.norm[2]) / self.norm[3]
        return self.head(torch.cat([self.image(d), self.pose(p)], dim=1))


@dataclass(frozen=True)
class GQCNNSettings:
    """Dex-Net 2.0's training recipe within a wall-time budget, with two changes that make it learn on a CPU.

    Batch 64, L2 5e-4 and the learning rate decayed x0.95 every 0.66 epoch are Dex-Net's. Its SGD
    (``optimizer="sgd"``, momentum 0.9, ``lr=0.01``) and its plain depth input stayed at the majority
    label's loss through a 10-minute budget (7 epochs, about 800 steps) on ``grasp-random-objects``;
    Dex-Net trained on millions of datapoints for far longer. Adam (``lr=1e-3``) on the crop minus the
    gripper depth (gqcnn's ``im_depth_sub`` mode, ``subtract``: the object's relief relative to the jaws,
    not the camera's height, which varies by 10 cm between scenes) learns within the first epochs.
    Either change alone did not.
    """

    minutes: float = 15.0
    epochs: int = 25
    batch_size: int = 64
    lr: float = 1e-3
    momentum: float = 0.9  # SGD's
    decay: float = 0.95
    decay_every_epochs: float = 0.66
    weight_decay: float = 5e-4
    seed: int = 0
    optimizer: str = "adam"  # or Dex-Net's "sgd" (with lr 0.01)
    subtract: bool = True  # gqcnn's im_depth_sub input mode (see GQCNN)


def predict(model: GQCNN, depth: np.ndarray, pose: np.ndarray, *, batch: int = 512) -> np.ndarray:
    """(N,) the probability that each grasp succeeds."""
    model.eval()
    out = []
    with torch.no_grad():
        for s in range(0, len(depth), batch):
            d = torch.from_numpy(np.ascontiguousarray(depth[s:s + batch], dtype=np.float32))[:, None]
            p = torch.from_numpy(np.ascontiguousarray(pose[s:s + batch], dtype=np.float32)).reshape(-1, 1)
            out.append(torch.softmax(model(d, p), dim=1)[:, 1].numpy())
    return np.concatenate(out) if out else np.zeros(0)


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve (the Mann–Whitney statistic, ties counted half); NaN with one class only."""
    from scipy.stats import rankdata

    s, y = np.asarray(scores, dtype=np.float64), np.asarray(labels).astype(bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(s)
    return float((ranks[y].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def classification_metrics(prob: np.ndarray, labels: np.ndarray, threshold: float = 0.5) -> dict:
    """Accuracy, precision, recall at ``threshold``, ROC AUC, and the precision–recall curve's points."""
    y = np.asarray(labels).astype(bool)
    pred = np.asarray(prob) >= threshold
    tp, fp, fn = int((pred & y).sum()), int((pred & ~y).sum()), int((~pred & y).sum())
    order = np.argsort(-np.asarray(prob), kind="stable")
    hits = np.cumsum(y[order])
    precision_curve = hits / np.arange(1, len(y) + 1)
    recall_curve = hits / max(int(y.sum()), 1)
    return {"accuracy": float((pred == y).mean()) if len(y) else float("nan"),
            "precision": tp / (tp + fp) if tp + fp else float("nan"),
            "recall": tp / (tp + fn) if tp + fn else float("nan"),
            "roc_auc": roc_auc(prob, y), "positive_share": float(y.mean()) if len(y) else float("nan"),
            "pr_curve": {"precision": precision_curve[::max(1, len(y) // 100)].tolist(),
                         "recall": recall_curve[::max(1, len(y) // 100)].tolist()}}


def train_gqcnn(train, val, settings: GQCNNSettings = GQCNNSettings(), *, progress=None) -> tuple[GQCNN, dict]:
    """Train a GQ-CNN on ``train`` (a :class:`~gripflow.loaders.grasp.tensors.GQCNNDataset`, augmented or not),
    scoring ``val`` after each epoch; returns the model of the best validation accuracy and the history.
    """
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    if settings.optimizer not in ("sgd", "adam"):
        raise ValueError(f"optimizer must be 'sgd' or 'adam', got {settings.optimizer!r}")
    model = GQCNN(subtract=settings.subtract)
    norm = train.normalisation(subtract=settings.subtract)
    model.norm.copy_(torch.tensor([norm["depth_mean"], norm["depth_std"], norm["pose_mean"], norm["pose_std"]]))
    decay_params = [p for n, p in model.named_parameters() if n.endswith("weight")]
    other = [p for n, p in model.named_parameters() if not n.endswith("weight")]
    groups = [{"params": decay_params, "weight_decay": settings.weight_decay}, {"params": other, "weight_decay": 0.0}]
    opt = torch.optim.SGD(groups, lr=settings.lr, momentum=settings.momentum) if settings.optimizer == "sgd" \
        else torch.optim.Adam(groups, lr=settings.lr)
    steps_per_epoch = max(1, math.ceil(len(train) / settings.batch_size))
    decay_steps = max(1, int(round(settings.decay_every_epochs * steps_per_epoch)))
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=decay_steps, gamma=settings.decay)
    loss_fn = nn.CrossEntropyLoss()
    deadline = time.perf_counter() + settings.minutes * 60
    history, best, best_state, steps = [], -1.0, None, 0
    for epoch in range(settings.epochs):
        model.train()
        order = rng.permutation(len(train))
        total, seen = 0.0, 0
        for s in range(0, len(order), settings.batch_size):
            depth, pose, label = train.arrays(order[s:s + settings.batch_size])
            logits = model(torch.from_numpy(depth)[:, None], torch.from_numpy(pose))
            loss = loss_fn(logits, torch.from_numpy(label))
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * len(label)
            seen += len(label)
            steps += 1
            if time.perf_counter() > deadline:
                break
        d, p, y = val.arrays(np.arange(len(val)))
        acc = classification_metrics(predict(model, d, p), y)["accuracy"] if len(val) else float("nan")
        history.append({"epoch": epoch + 1, "loss": total / max(seen, 1), "val_accuracy": acc, "steps": steps})
        if progress is not None:
            progress(epoch + 1, settings.epochs, history[-1])
        if not acc <= best:  # NaN (no validation) keeps the last
            best, best_state = acc, {k: v.clone() for k, v in model.state_dict().items()}
        if time.perf_counter() > deadline:
            break
    if best_state is not None:
        model.load_state_dict(best_state)
    return model, {"history": history, "settings": asdict(settings), "norm": norm, "steps": steps}
