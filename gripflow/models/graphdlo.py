"""GraphDLO: rope dynamics from K-hop message passing on the node chain and an MLP.

``X̂^{t+1:t+T+1} = f(X^t, g^t, a^{t:t+T})`` (GraphDLO paper, eqs. 1-11). The node
features ``[X^t, g^t]`` are propagated K times with the symmetrically normalised
chain adjacency ``Ã = D^{-1/2} A D^{-1/2}`` (zero where a degree is zero); every
hop is kept, flattened with the actions, and passed through a two-hidden-layer
ReLU MLP that outputs ``T × N × 2``. The output is read as displacements from
``X^t`` (``residual=True``, the default), which makes the static rope the
model's zero and trains far faster than predicting absolute positions.

Loss: ``α · MSE + (1 − α) · CosineEmbedding(margin λ)`` with label +1, taken
between each predicted and true node displacement (the shape change), since
cosine similarity between absolute positions in [0, 1] is nearly always ≈ 1.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gripflow.errors import GripflowError

__all__ = ["CheckpointError", "GraphDLO", "GraphDLOConfig", "graphdlo_loss", "load_checkpoint",
           "normalized_adjacency", "save_checkpoint"]

WEIGHTS = "model.pt"
CONFIG = "config.json"


class CheckpointError(GripflowError):
    """A checkpoint that is missing, unreadable, or made for another configuration."""


@dataclass(frozen=True)
class GraphDLOConfig:
    """Shape and training hyper-parameters of a GraphDLO model.

    Attributes
    ----------
    n_nodes : int
        N, rope nodes per state.
    horizon : int
        T, predicted steps (actions are T+1).
    k_hops : int
        K, message-passing hops.
    hidden : int
        Width of both hidden layers.
    alpha : float
        Weight of the MSE term; 1 − alpha weights the cosine-embedding term.
    margin : float
        λ, the cosine-embedding margin (used by pairs labelled −1).
    residual : bool
        Outputs are displacements from X^t.
    """

    n_nodes: int = 16
    horizon: int = 10
    k_hops: int = 3
    hidden: int = 512
    alpha: float = 0.9
    margin: float = 0.0
    residual: bool = True

    def __post_init__(self):
        problems = [f"{name} must be at least {low}, got {getattr(self, name)}"
                    for name, low in (("n_nodes", 2), ("horizon", 1), ("k_hops", 0), ("hidden", 1))
                    if getattr(self, name) < low]
        if not 0.0 <= self.alpha <= 1.0:
            problems.append(f"alpha must lie in [0, 1], got {self.alpha}")
        if problems:
            raise ValueError("; ".join(problems))

    @classmethod
    def from_dict(cls, d: dict) -> "GraphDLOConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise CheckpointError(f"unknown config keys {unknown} (known: {sorted(known)})")
        return cls(**d)


def normalized_adjacency(n_nodes: int) -> np.ndarray:
    """Ã = D^{-1/2} A D^{-1/2} of the open chain 0-1-…-(N-1), (N, N) float32; rows of degree 0 stay 0."""
    a = np.zeros((n_nodes, n_nodes), np.float64)
    i = np.arange(n_nodes - 1)
    a[i, i + 1] = a[i + 1, i] = 1.0
    deg = a.sum(axis=1)
    inv = np.zeros_like(deg)
    inv[deg > 0] = deg[deg > 0] ** -0.5
    return (inv[:, None] * a * inv[None, :]).astype(np.float32)


class GraphDLO(nn.Module):
    """The GraphDLO network.

    ``forward(nodes (B, N, 2), grasp (B, N), actions (B, T+1, 3)) -> (B, T, N, 2)``,
    all normalised to [0, 1] as the dataset stores them.
    """

    def __init__(self, config: GraphDLOConfig):
        super().__init__()
        self.config = config
        n, t, k = config.n_nodes, config.horizon, config.k_hops
        self.register_buffer("adjacency", torch.from_numpy(normalized_adjacency(n)))
        width = n * 3 * (k + 1) + 3 * (t + 1)
        self.mlp = nn.Sequential(nn.Linear(width, config.hidden), nn.ReLU(),
                                 nn.Linear(config.hidden, config.hidden), nn.ReLU(),
                                 nn.Linear(config.hidden, t * n * 2))
        nn.init.zeros_(self.mlp[-1].weight)  # start as the static rope
        nn.init.zeros_(self.mlp[-1].bias)

    def features(self, nodes: torch.Tensor, grasp: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """F^t: every hop of the message-passed node features, flattened, then the actions, (B, width)."""
        x = torch.cat([nodes, grasp.unsqueeze(-1)], dim=-1)  # (B, N, 3)
        hops = [x]
        for _ in range(self.config.k_hops):
            x = torch.einsum("ij,bjc->bic", self.adjacency, x)
            hops.append(x)
        return torch.cat([torch.cat(hops, dim=-1).flatten(1), actions.flatten(1)], dim=1)

    def forward(self, nodes: torch.Tensor, grasp: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        c = self.config
        if nodes.shape[1:] != (c.n_nodes, 2) or actions.shape[1:] != (c.horizon + 1, 3):
            raise ValueError(f"model expects nodes (B, {c.n_nodes}, 2) and actions (B, {c.horizon + 1}, 3), got "
                             f"{tuple(nodes.shape)} and {tuple(actions.shape)}")
        out = self.mlp(self.features(nodes, grasp, actions)).view(-1, c.horizon, c.n_nodes, 2)
        return out + nodes.unsqueeze(1) if c.residual else out


def graphdlo_loss(pred: torch.Tensor, target: torch.Tensor, nodes: torch.Tensor, *, alpha: float,
                  margin: float = 0.0) -> torch.Tensor:
    """α · MSE(pred, target) + (1 − α) · CosineEmbedding of the per-node displacements from ``nodes``.

    Parameters
    ----------
    pred, target : (B, T, N, 2) tensors
    nodes : (B, N, 2) tensor, X^t
    """
    mse = torch.mean((pred - target) ** 2)
    if alpha >= 1.0:
        return mse
    d_pred = (pred - nodes.unsqueeze(1)).reshape(-1, 2)
    d_true = (target - nodes.unsqueeze(1)).reshape(-1, 2)
    moving = d_true.norm(dim=1) > 1e-4  # direction of a node that does not move is undefined
    if not bool(moving.any()):
        return alpha * mse
    labels = torch.ones(int(moving.sum()), device=pred.device)
    ce = nn.functional.cosine_embedding_loss(d_pred[moving], d_true[moving], labels, margin=margin)
    return alpha * mse + (1 - alpha) * ce


def save_checkpoint(model: GraphDLO, run_dir: str | Path, extra: dict | None = None) -> Path:
    """Write ``model.pt`` (the state dict) and ``config.json`` (the config plus ``extra``) into ``run_dir``."""
    run = Path(run_dir)
    run.mkdir(parents=True, exist_ok=True)
    tmp = run / (WEIGHTS + ".partial")
    torch.save(model.state_dict(), tmp)
    tmp.replace(run / WEIGHTS)
    (run / CONFIG).write_text(json.dumps({"model": "graphdlo", "config": asdict(model.config), **(extra or {})},
                                         indent=2) + "\n")
    return run


def read_run_config(run_dir: str | Path) -> dict:
    """``config.json`` of a training run."""
    path = Path(run_dir) / CONFIG
    try:
        d = json.loads(path.read_text())
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read ({exc.strerror}); is {run_dir} a `gripflow train` run?") from None
    except ValueError as exc:
        raise CheckpointError(f"{path}: not valid JSON ({exc})") from None
    if d.get("model") != "graphdlo":
        raise CheckpointError(f"{path}: a {d.get('model')!r} run, not a graphdlo one")
    return d


def load_checkpoint(run_dir: str | Path, expected: GraphDLOConfig | None = None) -> GraphDLO:
    """The model of a run, loaded with ``weights_only=True``.

    With ``expected``, a checkpoint of another configuration is refused naming every difference.
    """
    d = read_run_config(run_dir)
    config = GraphDLOConfig.from_dict(d["config"])
    if expected is not None and expected != config:
        diff = [f"{k}: checkpoint {v!r}, expected {getattr(expected, k)!r}"
                for k, v in asdict(config).items() if getattr(expected, k) != v]
        raise CheckpointError(f"{run_dir}: checkpoint made for another config ({'; '.join(diff)})")
    path = Path(run_dir) / WEIGHTS
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: missing; the run has no weights (did training finish?)") from None
    except Exception as exc:  # torch raises many kinds for a torn or foreign file
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {exc})") from None
    model = GraphDLO(config)
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not fit the config in {CONFIG} ({exc})") from None
    model.eval()
    return model
