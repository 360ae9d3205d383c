"""Training GraphDLO on the CPU over a :class:`~gripflow.loaders.GraphDLODataset`.

A run directory holds ``model.pt`` (state dict), ``config.json`` (model config,
dataset identity, split, training settings and the loss history) and is
written again after every epoch, so an interrupted run keeps its last epoch.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from gripflow.datasets.outputs import check_run_dir
from gripflow.errors import GripflowError
from gripflow.loaders import GraphDLODataset, GraphDLOFeatures
from gripflow.models.rope.graphdlo import GraphDLO, GraphDLOConfig, graphdlo_loss, predict, save_checkpoint

__all__ = ["TrainResult", "TrainSettings", "dataset_fingerprint", "train_from_options", "train_graphdlo"]


@dataclass(frozen=True)
class TrainSettings:
    """How to train: budget, optimiser and split.

    ``minutes`` caps the wall time; ``epochs`` caps the passes (whichever ends first).
    ``augment`` turns and mirrors every training window at random about its
    reference point (the grasped node, or the centroid), in metres, so the model
    sees each motion in every direction; the gripper's angle turns with it.
    ``partial_targets`` also trains on windows where some later frames have no
    usable label (those steps are masked out of the loss).
    """

    minutes: float = 3.0
    epochs: int = 1000
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 0.0
    seed: int = 0
    val_share: float = 0.2
    threads: int = 2
    augment: bool = True
    partial_targets: bool = True


@dataclass(frozen=True)
class TrainResult:
    run_dir: str
    epochs: int
    steps: int
    train_windows: int
    val_windows: int
    train_minutes: float
    final_loss: float
    val_loss: float

    def describe(self) -> list[str]:
        """The command's summary of the run."""
        return [f"{self.run_dir}: {self.epochs} epochs, {self.steps} steps in {self.train_minutes:.1f} min on "
                f"{self.train_windows} windows; loss {self.final_loss:.3g}, held-out loss {self.val_loss:.3g} "
                f"({self.val_windows} windows)"]


def dataset_fingerprint(root: str | Path) -> str:
    """Identifies a dataset's content cheaply: sha256 of info.json and the data files' names and sizes."""
    root = Path(root)
    h = hashlib.sha256((root / "meta" / "info.json").read_bytes())
    for f in sorted((root / "data").glob("chunk-*/file-*.parquet")):
        h.update(f"{f.relative_to(root)}:{f.stat().st_size}".encode())
    return h.hexdigest()[:16]


def augment(batch: dict, scale_m: tuple[float, float], generator: torch.Generator) -> dict:
    """The batch turned by a random angle and mirrored with probability 1/2 about each window's reference."""
    nodes, grasp, actions, target = batch["nodes"], batch["grasp"], batch["actions"], batch["target"]
    b = len(nodes)
    s = torch.tensor(scale_m, dtype=nodes.dtype)
    ref = GraphDLO.reference(nodes, grasp)
    phi = torch.rand(b, generator=generator) * (2 * np.pi)
    flip = torch.where(torch.rand(b, generator=generator) < 0.5, -1.0, 1.0)
    c, sn = torch.cos(phi), torch.sin(phi)

    def move(p):  # (B, ..., 2) normalised
        shape = (b,) + (1,) * (p.dim() - 2)
        rel = (p - ref.view(*shape, 2)) * s
        x, y = rel[..., 0] * flip.view(shape), rel[..., 1]
        out = torch.stack([c.view(shape) * x - sn.view(shape) * y, sn.view(shape) * x + c.view(shape) * y], -1)
        return out / s + ref.view(*shape, 2)

    theta = actions[..., 2] * flip.view(b, 1) + (phi / np.pi).view(b, 1)
    out = {"nodes": move(nodes), "grasp": grasp, "target": move(target),
           "actions": torch.cat([move(actions[..., :2]), theta.unsqueeze(-1)], dim=-1)}
    if "previous" in batch:
        out["previous"] = move(batch["previous"])
    for key in ("opening", "z"):  # neither the opening nor the height turns
        if key in batch:
            out[key] = batch[key]
    return out


def _batches(n: int, batch_size: int, rng: np.random.Generator):
    order = rng.permutation(n)
    for i in range(0, n, batch_size):
        yield order[i:i + batch_size]


@torch.no_grad()
def mean_loss(model: GraphDLO, ds: GraphDLODataset, batch_size: int = 4096) -> float:
    """The loss over every window of ``ds``."""
    c = model.config
    total, count = 0.0, 0
    for i in range(0, len(ds), batch_size):
        b = ds.__getitems__(np.arange(i, min(i + batch_size, len(ds))))
        pred = predict(model, b)
        total += float(graphdlo_loss(pred, b["target"], b["nodes"], alpha=c.alpha, margin=c.margin,
                                    loss=c.loss)) * len(pred)
        count += len(pred)
    return total / max(count, 1)


def train_graphdlo(dataset: str | Path, run_dir: str | Path, config: GraphDLOConfig | None = None,
                   settings: TrainSettings = TrainSettings(), *, features: GraphDLOFeatures = GraphDLOFeatures(),
                   require_ok: bool = True, overwrite: bool = False, progress=None) -> TrainResult:
    """Train a GraphDLO model on the train split of ``dataset`` and write it to ``run_dir``.

    Parameters
    ----------
    config : GraphDLOConfig, optional
        Its ``n_nodes`` is taken from the dataset; default hidden sizes otherwise.
    features : GraphDLOFeatures
        The dataset's feature names (recorded in the run, so evaluation reads the same).
    progress : callable(epoch, steps, loss, elapsed_s, budget_s), optional
    """
    run = check_run_dir(run_dir, [dataset], overwrite=overwrite)
    horizon = config.horizon if config else 10
    kw = dict(horizon=horizon, val_share=settings.val_share, seed=settings.seed, features=features,
              require_ok=require_ok)
    train = GraphDLODataset(dataset, split="train", partial_targets=settings.partial_targets, **kw)
    val = GraphDLODataset(dataset, split="val", partial_targets=True, **kw)
    base = config or GraphDLOConfig(horizon=horizon)
    # a dataset whose state has no opening (or whose action has no height) trains without that input
    config = GraphDLOConfig(**{**asdict(base), "n_nodes": train.n_nodes, "opening": base.opening and train.has_opening,
                               "z": base.z and train.has_z})
    torch.manual_seed(settings.seed)
    torch.set_num_threads(settings.threads)
    rng = np.random.default_rng(settings.seed)
    generator = torch.Generator().manual_seed(settings.seed)
    from gripflow.loaders.meta import dataset_units

    scale_m = dataset_units(dataset).scale_m
    model = GraphDLO(config)
    opt = torch.optim.Adam(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    budget_s = settings.minutes * 60.0
    steps_per_epoch = -(-len(train) // settings.batch_size)
    extra = {"dataset": {"root": str(Path(dataset).resolve()), "fingerprint": dataset_fingerprint(dataset),
                         "train_episodes": train.episodes.tolist(), "val_episodes": val.episodes.tolist(),
                         "features": asdict(features), "require_ok": require_ok},
             "train": {**asdict(settings), "history": []}}
    t0 = time.perf_counter()
    steps = epoch = 0
    loss_value = float("nan")
    while epoch < settings.epochs and time.perf_counter() - t0 < budget_s:
        # cosine decay over the budget: time-based, since the budget is time
        model.train()
        running, seen = 0.0, 0
        for idx in _batches(len(train), settings.batch_size, rng):
            frac = min(1.0, max((time.perf_counter() - t0) / budget_s, steps / (settings.epochs * steps_per_epoch)))
            for group in opt.param_groups:
                group["lr"] = settings.lr * (0.02 + 0.98 * 0.5 * (1 + np.cos(np.pi * frac)))
            b = train.__getitems__(idx)
            if settings.augment:
                b = augment(b, scale_m, generator)
            pred = predict(model, b)
            loss = graphdlo_loss(pred, b["target"], b["nodes"], alpha=config.alpha, margin=config.margin,
                                 loss=config.loss)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            steps += 1
            running += float(loss.detach()) * len(idx)
            seen += len(idx)
            if time.perf_counter() - t0 >= budget_s:
                break
        epoch += 1
        loss_value = running / max(seen, 1)
        model.eval()
        val_loss = mean_loss(model, val)
        extra["train"]["history"].append({"epoch": epoch, "steps": steps, "loss": loss_value, "val_loss": val_loss,
                                          "elapsed_s": round(time.perf_counter() - t0, 2)})
        save_checkpoint(model, run, extra)
        if progress:
            progress(epoch, steps, loss_value, time.perf_counter() - t0, budget_s)
    if epoch == 0:  # a zero budget still leaves a loadable run
        save_checkpoint(model, run, extra)
    minutes = (time.perf_counter() - t0) / 60.0
    history = extra["train"]["history"]
    (run / "train.json").write_text(json.dumps({"epochs": epoch, "steps": steps, "minutes": minutes,
                                                "steps_per_epoch": steps_per_epoch}, indent=2) + "\n")
    return TrainResult(str(run), epoch, steps, len(train), len(val), minutes, loss_value,
                       history[-1]["val_loss"] if history else float("nan"))


def train_from_options(dataset: str | Path, run_dir: str | Path, options: dict, *, overwrite: bool = False,
                       progress=None) -> TrainResult:
    """:func:`train_graphdlo` from the command line's options (its own, :mod:`gripflow.models.rope`'s
    ``MODELS``, and the budget, optimiser and split every model takes).

    Raises
    ------
    GripflowError
        When the options make no valid model.
    """
    try:
        config = GraphDLOConfig(horizon=options["horizon"], hidden=options["hidden"], k_hops=options["k_hops"],
                                alpha=options["alpha"], opening=not options["no_opening"],
                                z=not options.get("no_z", False), history=not options.get("no_history", False),
                                loss="mse" if options.get("mse") else "distance")
    except ValueError as exc:
        raise GripflowError(f"train graphdlo: {exc}") from None
    settings = TrainSettings(**{k: options[k] for k in ("minutes", "epochs", "batch_size", "lr", "seed", "val_share")
                                if k in options})
    return train_graphdlo(dataset, run_dir, config, settings, overwrite=overwrite, progress=progress)
