"""``gripflow train bc``: behaviour cloning of a recorded policy, an MLP from the low-dimensional observation to
the action, and the policy that runs a trained one.

The network: the observation vector (:func:`~gripflow.loaders.rl.steps.obs_vector`: the jaws' 7 numbers
and 8 per object) and the policy's own previous action (zeros at an episode's start), standardised by
the training steps' mean and spread, through ``layers`` hidden layers of ``hidden`` units (ReLU; 3 of 512
by default) to the 5 actions, squashed to [-1, 1] by tanh; mean squared error against the recorded
actions, Adam. The width matters: from the same 800 scripted demonstrations and 5 minutes, 2 layers of
256 lifted 0.695 of 200 held-out episodes and 3 of 512 lifted 0.83 and 0.775 (two seeds).

The previous action tells the network where in the grasp it is (still closing, or holding and ready
to lift), which the jaws' state alone leaves ambiguous: on the held-out objects it lifted 0.76 of
the episodes with it and 0.51 without (400 scripted demonstrations, 2 minutes). The run directory gets
``model.pt`` (the state dict) and ``config.json`` (the observation's layout, the normalisation, the split, the history).

:func:`load_policy` turns a run back into a policy for :class:`~gripflow.envs.grasp.GraspEnv`; it refuses
an environment whose observation differs from the one the run was trained on, naming the difference.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gripflow.datasets.outputs import check_run_dir
from gripflow.errors import CheckpointError, GripflowError
from gripflow.loaders.rl.steps import StepDataset, obs_vector

__all__ = ["MODEL", "BCPolicy", "BCSettings", "BCTrainResult", "check_observation", "load_policy", "read_run_config",
           "train_bc_run", "train_from_options"]

MODEL = "bc"
STATE_DIM = 7
OBJECT_DIM = 8


@dataclass(frozen=True)
class BCSettings:
    """Behaviour cloning's settings: budget, optimiser, network."""

    minutes: float = 5.0
    epochs: int = 200
    batch_size: int = 256
    lr: float = 1e-3
    seed: int = 0
    hidden: int = 512
    layers: int = 3
    successful_only: bool = True


class BCNet(nn.Module):
    """Observation vector → action in [-1, 1]^5, its input standardisation kept as buffers."""

    def __init__(self, obs_dim: int, hidden: int = 512, layers: int = 3):
        super().__init__()
        self.register_buffer("mean", torch.zeros(obs_dim))
        self.register_buffer("std", torch.ones(obs_dim))
        blocks, width = [], obs_dim
        for _ in range(layers):
            blocks += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        self.net = nn.Sequential(*blocks, nn.Linear(width, 5))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net((obs - self.mean) / self.std))


@dataclass(frozen=True)
class BCTrainResult:
    run_dir: str
    train_steps: int
    val_steps: int
    epochs: int
    minutes: float
    val_mse: float

    def describe(self) -> list[str]:
        return [f"{self.run_dir}: behaviour cloning on {self.train_steps} steps, {self.epochs} epochs in "
                f"{self.minutes:.1f} min; held-out episodes' steps ({self.val_steps}): action MSE {self.val_mse:.4f}"]


def train_bc_run(dataset: str | Path, run_dir: str | Path, settings: BCSettings = BCSettings(), *,
                 val_share: float = 0.2, overwrite: bool = False, progress=None, threads: int = 2) -> BCTrainResult:
    """Train behaviour cloning on ``dataset`` (an RL dataset) into ``run_dir``."""
    run = check_run_dir(run_dir, [dataset], overwrite=overwrite)
    kw = {"val_share": val_share, "seed": settings.seed, "successful_only": settings.successful_only}
    train = StepDataset.load(dataset, split="train", **kw)
    try:
        val = StepDataset.load(dataset, split="val", **kw)
    except GripflowError:
        val = None
    torch.manual_seed(settings.seed)
    torch.set_num_threads(threads)
    x = torch.from_numpy(_inputs(train.obs, train.prev_actions))
    y = torch.from_numpy(np.clip(train.actions, -1.0, 1.0))
    model = BCNet(x.shape[1], settings.hidden, settings.layers)
    model.mean.copy_(x.mean(0))
    model.std.copy_(x.std(0).clamp_min(1e-3))
    opt = torch.optim.Adam(model.parameters(), lr=settings.lr)
    g = torch.Generator().manual_seed(settings.seed)
    t0, budget = time.perf_counter(), settings.minutes * 60.0
    history, val_history = [], []
    steps = 0
    xv = yv = None
    if val is not None:
        xv = torch.from_numpy(_inputs(val.obs, val.prev_actions))
        yv = torch.from_numpy(np.clip(val.actions, -1.0, 1.0))
    for epoch in range(settings.epochs):
        order = torch.randperm(len(x), generator=g)
        total = 0.0
        for i in range(0, len(x), settings.batch_size):
            b = order[i:i + settings.batch_size]
            loss = ((model(x[b]) - y[b]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
            steps += 1
        history.append(total / len(x))
        if xv is not None:  # the held-out episodes' error, kept for the record (it tracks success poorly)
            with torch.no_grad():
                val_history.append(float(((model(xv) - yv) ** 2).mean()))
        elapsed = time.perf_counter() - t0
        if progress is not None:
            progress(epoch + 1, steps, history[-1], elapsed, budget)
        if elapsed > budget:
            break
    val_mse = val_history[-1] if val_history else float("nan")
    minutes = (time.perf_counter() - t0) / 60.0
    run.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), run / "model.pt")
    cfg = {"model": MODEL,
           "observation": {"state": STATE_DIM, "max_objects": train.max_objects, "object_features": OBJECT_DIM},
           "inputs": ["observation", "previous_action"],
           "dataset": {"roots": [str(Path(dataset).resolve())], "val_share": val_share, "seed": settings.seed,
                       "val_episodes": list(train.val_episodes)},
           "train": {**asdict(settings), "history": history, "val_history": val_history, "minutes": minutes,
                     "val_mse": val_mse}}
    (run / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    return BCTrainResult(str(run), len(train), 0 if val is None else len(val), len(history), minutes, val_mse)


def _inputs(obs: np.ndarray, prev_actions: np.ndarray) -> np.ndarray:
    """(N, D + 5) the network's input: the observation vectors and the previous actions (clipped to the box)."""
    return np.concatenate([obs, np.clip(prev_actions, -1.0, 1.0)], axis=1).astype(np.float32)


def train_from_options(dataset, run_dir, options: dict, *, overwrite: bool = False, progress=None):
    """:func:`train_bc_run` from the command line's options."""
    keys = ("minutes", "epochs", "batch_size", "lr", "seed", "hidden", "layers")
    settings = replace(BCSettings(), **{k: options[k] for k in keys if k in options},
                       successful_only=not options.get("all_episodes", False))
    return train_bc_run(dataset, run_dir, settings, val_share=options.get("val_share", 0.2), overwrite=overwrite,
                        progress=progress)


class BCPolicy:
    """A trained behaviour-cloning run as a policy (:class:`gripflow.envs.policies.Policy`'s interface)."""

    name = "checkpoint"

    def __init__(self, model: BCNet, config: dict, run_dir: str):
        self.model, self.config, self.run_dir = model.eval(), config, run_dir
        self.prev = np.zeros(5, np.float32)

    def reset(self, env, obs) -> None:
        self.prev = np.zeros(5, np.float32)
        check_observation(self.config, env.observation_space, self.run_dir)

    def act(self, obs) -> np.ndarray:
        x = _inputs(obs_vector(obs)[None], self.prev[None])
        with torch.no_grad():
            a = self.model(torch.from_numpy(x))[0].numpy().astype(np.float32)
        self.prev = a
        return a


def read_run_config(run: Path, model: str) -> dict:
    """A policy run's ``config.json``, checked to be a run of ``model``.

    Raises
    ------
    CheckpointError
        When it is unreadable or holds another model's run.
    """
    try:
        cfg = json.loads((run / "config.json").read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{run / 'config.json'}: not readable ({exc}); is {run} a `gripflow train {model}` "
                              "run?") from None
    if cfg.get("model") != model or not isinstance(cfg.get("observation"), dict):
        raise CheckpointError(f"{run}: holds a run of model {cfg.get('model')!r}, not {model}")
    return cfg


def check_observation(config: dict, space, run_dir) -> None:
    """Refuse an environment whose observation ``space`` differs from the one a run was trained on, naming how.

    Raises
    ------
    CheckpointError
    """
    want = config["observation"]
    spaces = getattr(space, "spaces", {})
    have = {"state": spaces["state"].shape[-1] if "state" in spaces else None,
            "max_objects": spaces["objects"].shape[-2] if "objects" in spaces else None,
            "object_features": spaces["objects"].shape[-1] if "objects" in spaces else None}
    diff = [f"{k}: trained on {want[k]}, this environment has {have[k]}" for k in want if want[k] != have[k]]
    if diff:
        raise CheckpointError(f"{run_dir}: trained on another observation space ({'; '.join(diff)}); run it in an "
                              "environment with obs_mode='state' or 'all' on a card with "
                              f"{want['max_objects']} objects at most, or train it again")


def load_policy(run_dir: str | Path) -> BCPolicy:
    """The policy a `gripflow train bc` run holds.

    Raises
    ------
    CheckpointError
        When ``run_dir`` is not a behaviour-cloning run, or its files are unreadable.
    """
    run = Path(run_dir)
    cfg = read_run_config(run, MODEL)
    o = cfg["observation"]
    if cfg.get("inputs") != ["observation", "previous_action"]:
        raise CheckpointError(f"{run}: a run of an older behaviour cloning (inputs {cfg.get('inputs')}); train it again")
    model = BCNet(o["state"] + o["max_objects"] * o["object_features"] + 5, cfg["train"]["hidden"],
                  cfg["train"].get("layers", 2))
    try:
        model.load_state_dict(torch.load(run / "model.pt", map_location="cpu", weights_only=True))
    except (OSError, RuntimeError, ValueError) as exc:
        raise CheckpointError(f"{run / 'model.pt'}: cannot be loaded ({exc}); train the run again") from None
    return BCPolicy(model, cfg, str(run))


