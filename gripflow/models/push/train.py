"""Training the push models (the learned and the hybrid twist) on a dataset's contact steps, on the CPU.

Both are trained on single steps (the labelled contact, normal and fingers' velocity
to the observed twist, each with its episode's context) of the train episodes, for a
time budget split between them; each keeps the weights of its best loss on a share of
the train episodes set aside for it (the held-out episodes are never seen in training). A
run directory holds ``learned.pt`` and ``hybrid.pt`` (state dicts only) and
``config.json`` (the model, the split, the settings, the loss history).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from gripflow.datasets.outputs import check_run_dir
from gripflow.errors import GripflowError
from gripflow.loaders.push.windows import load_push_data, split_episodes
from gripflow.models.push.nets import W_RAD_S, V_M_S, HybridTwist, LearnedTwist, NetConfig

__all__ = ["PushTrainResult", "PushTrainSettings", "step_tensors", "train_from_options", "train_push"]

MODEL = "push"


@dataclass(frozen=True)
class PushTrainSettings:
    minutes: float = 2.0
    epochs: int = 4000
    batch_size: int = 512
    lr: float = 2e-3
    seed: int = 0
    val_share: float = 0.2
    threads: int = 2


@dataclass(frozen=True)
class PushTrainResult:
    run_dir: str
    train_steps: int
    val_steps: int
    minutes: float
    val_loss: dict

    def describe(self) -> list[str]:
        return [f"{self.run_dir}: learned and hybrid twist models trained on {self.train_steps} contact steps in "
                f"{self.minutes:.1f} min; held-out loss learned {self.val_loss['learned']:.3g}, hybrid "
                f"{self.val_loss['hybrid']:.3g} (analytic {self.val_loss['analytic']:.3g}; {self.val_steps} steps)"]


def step_tensors(data, episodes) -> dict:
    """The contact steps of ``episodes`` as float32 tensors: r, n, v, g, context, twist, the card's c and μ."""
    frames = data.steps["frame"]
    keep = np.isin(data.episode[frames], np.asarray(episodes))
    cards = data.card[frames][keep]
    out = {k: torch.as_tensor(data.steps[k][keep], dtype=torch.float32) for k in ("r", "n", "v", "g", "analytic", "context", "twist")}
    out["c"] = torch.as_tensor([data.meta[c].c_m for c in cards], dtype=torch.float32)
    out["mu"] = torch.as_tensor([data.meta[c].mu_pusher for c in cards], dtype=torch.float32)
    # a disc's turn is not seen (its labelled turn rate reads 0): its rows score the velocity only
    out["turn_seen"] = torch.as_tensor([data.meta[c].disc_radius_m is None for c in cards], dtype=torch.float32)
    return out


def twist_loss(pred: torch.Tensor, target: torch.Tensor, turn_seen: torch.Tensor | None = None) -> torch.Tensor:
    """Mean squared twist error, velocities and turn rates each scaled to order one; rows whose turn is not
    observed (``turn_seen`` 0: a disc) leave the turn rate out."""
    scale = torch.tensor([V_M_S, V_M_S, W_RAD_S])
    err = ((pred - target) / scale) ** 2
    if turn_seen is None:
        return err.mean()
    weight = torch.stack([torch.ones_like(turn_seen), torch.ones_like(turn_seen), turn_seen], dim=1)
    return (err * weight).sum() / weight.sum()


def _eval_loss(model, s) -> float:
    with torch.no_grad():
        return float(twist_loss(model(s["r"], s["n"], s["v"], s["g"], s["analytic"], s["context"], s["c"], s["mu"]),
                                s["twist"], s["turn_seen"]))


def _fit(model, train: dict, val: dict, budget_s: float, settings: PushTrainSettings, history: list, name: str):
    opt = torch.optim.Adam(model.parameters(), lr=settings.lr)
    rng = np.random.default_rng(settings.seed)
    n = len(train["r"])
    best, best_state = _eval_loss(model, val) if len(val["r"]) else float("inf"), None
    t0 = time.perf_counter()
    epoch = 0
    while epoch < settings.epochs and time.perf_counter() - t0 < budget_s:
        frac = min(1.0, (time.perf_counter() - t0) / max(budget_s, 1e-9))
        for g in opt.param_groups:
            g["lr"] = settings.lr * (0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * frac)))
        for i in range(0, n, settings.batch_size):
            idx = torch.as_tensor(rng.permutation(n)[:settings.batch_size]) if n > settings.batch_size else \
                torch.arange(n)
            b = {k: v[idx] for k, v in train.items()}
            loss = twist_loss(model(b["r"], b["n"], b["v"], b["g"], b["analytic"], b["context"], b["c"], b["mu"]),
                              b["twist"], b["turn_seen"])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        epoch += 1
        if epoch % 10 == 0 or time.perf_counter() - t0 >= budget_s:
            v = _eval_loss(model, val) if len(val["r"]) else float(loss)
            history.append({"model": name, "epoch": epoch, "loss": float(loss.detach()), "val_loss": v,
                            "elapsed_s": round(time.perf_counter() - t0, 2)})
            if v < best:
                best, best_state = v, {k: t.clone() for k, t in model.state_dict().items()}
    if best_state is not None:
        model.load_state_dict(best_state)
    return best if np.isfinite(best) else _eval_loss(model, val)


def train_push(dataset, run_dir: str | Path, config: NetConfig = NetConfig(),
               settings: PushTrainSettings = PushTrainSettings(), *, overwrite: bool = False, progress=None,
               cards=None) -> PushTrainResult:
    """Train the learned and the hybrid twist models on the train episodes of ``dataset`` (one or more paths).

    ``cards``, when given, trains on those cards' episodes only (the held-out-shape test).
    """
    roots = [dataset] if isinstance(dataset, (str, Path)) else list(dataset)
    run = check_run_dir(run_dir, roots, overwrite=overwrite)
    data = load_push_data(roots)
    episodes = data.episodes
    if cards is not None:
        episodes = np.unique(data.episode[np.isin(data.card, list(cards))])
    train_eps, val_eps = split_episodes(episodes, settings.val_share, settings.seed)
    # the weights kept are the best on a share of the train episodes; the held-out ones stay unseen until
    # evaluation (choosing on them would tune the models to the episodes they are scored on)
    fit_eps, select_eps = split_episodes(train_eps, settings.val_share, settings.seed + 1)
    if not len(select_eps):
        fit_eps, select_eps = train_eps, train_eps
    train, select, val = (step_tensors(data, e) for e in (fit_eps, select_eps, val_eps))
    if len(train["r"]) < 10:
        raise GripflowError(f"{data.root}: only {len(train['r'])} labelled contact steps to train on; collect and "
                            "label more push episodes")
    torch.manual_seed(settings.seed)
    torch.set_num_threads(settings.threads)
    run.mkdir(parents=True, exist_ok=True)
    history: list = []
    t0 = time.perf_counter()
    losses = {}
    analytic = HybridTwist(config)  # zero heads: the nominal analytic model
    losses["analytic"] = _eval_loss(analytic, val) if len(val["r"]) else float("nan")
    budget = settings.minutes * 60.0
    for i, (name, model) in enumerate((("learned", LearnedTwist(config)), ("hybrid", HybridTwist(config)))):
        _fit(model, train, select, budget / 2, settings, history, name)
        losses[name] = _eval_loss(model, val) if len(val["r"]) else float("nan")
        torch.save(model.state_dict(), run / f"{name}.pt")
        if progress:
            progress(i + 1, len(history), losses[name], time.perf_counter() - t0, budget)
    minutes = (time.perf_counter() - t0) / 60.0
    cfg = {"model": MODEL, "config": config.to_dict(),
           "dataset": {"roots": [str(Path(r).resolve()) for r in roots], "train_episodes": train_eps.tolist(),
                       "select_episodes": select_eps.tolist(), "val_episodes": val_eps.tolist(), "cards": sorted(cards) if cards is not None else None},
           "train": {**asdict(settings), "history": history, "val_loss": losses, "minutes": minutes}}
    (run / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    return PushTrainResult(str(run), len(train["r"]), len(val["r"]), minutes, losses)


def train_from_options(dataset, run_dir, options: dict, *, overwrite: bool = False, progress=None):
    """:func:`train_push` from the command line's options."""
    config = NetConfig(hidden=options.get("hidden", 128))
    settings = PushTrainSettings(**{k: options[k] for k in ("minutes", "epochs", "batch_size", "lr", "seed",
                                                            "val_share") if k in options})
    return train_push(dataset, run_dir, config, settings, overwrite=overwrite, progress=progress)
