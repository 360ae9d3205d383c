"""GraphDLO: rope dynamics from K-hop message passing on the node chain and an MLP.

``X̂^{t+1:t+T+1} = f(X^t, g^t, a^{t:t+T})`` (GraphDLO paper, eqs. 1-11). The node
features ``[X^t, g^t]`` are propagated K times with the symmetrically normalised
chain adjacency ``Ã = D^{-1/2} A D^{-1/2}`` (zero where a degree is zero); every
hop is kept, flattened with the actions, and passed through a two-hidden-layer
ReLU MLP that outputs ``T × N × 2``. The output is read as displacements from
``X^t`` (``residual=True``, the default), which makes the static rope the
model's zero and trains far faster than predicting absolute positions.

Loss: the paper's ``α · MSE + (1 − α) · CosineEmbedding(margin λ)`` with label +1,
taken between each predicted and true rope shape (coordinates relative to the
centroid), since cosine similarity between absolute positions in [0, 1] is
nearly always ≈ 1 (``loss="mse"``); or, by default, the mean distance of the
predicted nodes from the true ones (``loss="distance"``, beyond the paper): the
measure the model is scored by, whose minimiser is the median motion rather than
the mean, so the few windows where the rope jumps (a release, a slip) do not pull
every prediction towards them.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gripflow.errors import CheckpointError

__all__ = ["CheckpointError", "GraphDLO", "GraphDLOConfig", "LOSSES", "graphdlo_loss", "load_checkpoint",
           "normalized_adjacency", "predict", "read_run_config", "run_features", "save_checkpoint"]

LOSSES = ("distance", "mse")
WEIGHTS = "model.pt"
CONFIG = "config.json"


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
    centred : bool
        Positions (nodes and the actions' x, y) enter relative to a reference
        point, the grasped node (the rope's centroid when nothing is held), so
        the same motion anywhere on the plate looks the same to the network.
    output_scale : float
        Normalised units per unit of the network's output (displacements are small).
    head : {"node", "flat"}
        "flat" is the paper's MLP over the whole flattened F^t, output T×N×2 at
        once. "node" (default) runs one MLP, shared by every node, over that
        node's row of F^t (its hops, its place on the chain relative to the
        grasped node, the gripper's path relative to it) plus the whole rope's
        centred shape, output its T×2 path: the same two hidden ReLU layers,
        but each window trains it N times, which generalises far better from a
        few hours of data.
    opening : bool
        Each action also carries the gripper's opening it leads to (beyond the
        paper: an (x, y, θ) path alone does not say when the gripper closes on
        the rope and starts dragging it). Needs a dataset whose state has it.
    z : bool
        ... and the gripper's height it leads to (0 on the plate, 1 lifted: a closed gripper lifted
        and one lowered to push are different actions). Needs a dataset whose action has it
        (rope datasets from labeller rope/4 on). Runs saved before it load without it.
    history : bool
        The network also sees each node's motion over the last frame, X^t − X^(t−1) (beyond the
        paper, whose input is X^t alone: a rope being dragged keeps moving after a frame, and a
        single frame does not say how fast). Needs the loader's ``previous``. Runs saved before it
        load without it.
    loss : {"distance", "mse"}
        What training minimises: the mean node distance (the default), or the paper's
        ``alpha`` · MSE + (1 − ``alpha``) · cosine embedding (``alpha`` and ``margin`` only weigh
        that one). Runs saved before it load as "mse", which they were trained with.
    """

    n_nodes: int = 16
    horizon: int = 10
    k_hops: int = 3
    hidden: int = 256
    alpha: float = 0.5
    margin: float = 0.0
    residual: bool = True
    centred: bool = True
    output_scale: float = 0.05
    head: str = "node"
    opening: bool = True
    z: bool = True
    loss: str = "distance"
    history: bool = True

    def __post_init__(self):
        problems = [f"{name} must be at least {low}, got {getattr(self, name)}"
                    for name, low in (("n_nodes", 2), ("horizon", 1), ("k_hops", 0), ("hidden", 1))
                    if getattr(self, name) < low]
        if self.head not in ("node", "flat"):
            problems.append(f"head must be 'node' or 'flat', got {self.head!r}")
        if self.loss not in LOSSES:
            problems.append(f"loss must be one of {LOSSES}, got {self.loss!r}")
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
        # runs saved before those inputs had none, and trained with the paper's loss
        return cls(**{"opening": False, "z": False, "loss": "mse", "history": False, **d})


# the per-step inputs beyond (x, y, θ), in forward's order: config field, what it is, where a dataset has it
_STEP_INPUTS = (("opening", "opening", "a state feature whose fourth value is the opening"),
                ("z", "height", "an action feature whose fourth value is z (relabel it)"))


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

    ``forward(nodes (B, N, 2), grasp (B, N), actions (B, T+1, 3)[, opening (B, T+1)][, z (B, T+1)]
    [, previous (B, N, 2)]) -> (B, T, N, 2)``,
    all normalised to [0, 1] as the dataset stores them.
    """

    def __init__(self, config: GraphDLOConfig):
        super().__init__()
        self.config = config
        n, t, k = config.n_nodes, config.horizon, config.k_hops
        self.register_buffer("adjacency", torch.from_numpy(normalized_adjacency(n)))
        a = self.action_dims
        per_node = 5 if config.history else 3  # x, y, grasped (and the motion since the frame before)
        if config.head == "flat":
            width, out = n * per_node * (k + 1) + a * (t + 1), t * n * 2
        else:
            width, out = per_node * (k + 1) + a * (t + 1) + 2 * (t + 1) + 3 + 2 * n, t * 2
        self.mlp = nn.Sequential(nn.Linear(width, config.hidden), nn.ReLU(),
                                 nn.Linear(config.hidden, config.hidden), nn.ReLU(),
                                 nn.Linear(config.hidden, out))
        nn.init.zeros_(self.mlp[-1].weight)  # start as the static rope
        nn.init.zeros_(self.mlp[-1].bias)

    @property
    def action_dims(self) -> int:
        """Values per action step the network sees: x, y, θ (and the opening, and the height)."""
        return 3 + int(self.config.opening) + int(self.config.z)

    @staticmethod
    def reference(nodes: torch.Tensor, grasp: torch.Tensor) -> torch.Tensor:
        """(B, 2): the grasped node, or the centroid of the rope when nothing is held."""
        held = grasp.sum(dim=1, keepdim=True)
        at_grasp = torch.einsum("bn,bnc->bc", grasp, nodes) / held.clamp(min=1)
        return torch.where(held > 0, at_grasp, nodes.mean(dim=1))

    def hops(self, nodes: torch.Tensor, grasp: torch.Tensor, motion: torch.Tensor | None = None) -> torch.Tensor:
        """(B, N, C (K+1)): [x, g(, motion)] of every node after 0..K rounds of x ← Ã x (C = 3, or 5)."""
        x = torch.cat([nodes, grasp.unsqueeze(-1)] + ([] if motion is None else [motion]), dim=-1)
        out = [x]
        for _ in range(self.config.k_hops):
            x = torch.einsum("ij,bjc->bic", self.adjacency, x)
            out.append(x)
        return torch.cat(out, dim=-1)

    def features(self, nodes: torch.Tensor, grasp: torch.Tensor, actions: torch.Tensor,
                 previous: torch.Tensor | None = None) -> torch.Tensor:
        """F^t: (B, width) for the flat head, (B, N, width) for the node head."""
        c = self.config
        # each node's motion over the last frame, in the output's units
        motion = (nodes - previous) / c.output_scale if c.history else None
        if c.centred:
            ref = self.reference(nodes, grasp)
            nodes = nodes - ref.unsqueeze(1)
            actions = torch.cat([actions[..., :2] - ref.unsqueeze(1), actions[..., 2:]], dim=-1)
        h = self.hops(nodes, grasp, motion)
        if c.head == "flat":
            return torch.cat([h.flatten(1), actions.flatten(1)], dim=1)
        b, n = nodes.shape[:2]
        index = torch.arange(n, dtype=nodes.dtype, device=nodes.device) / (n - 1)
        held = grasp.sum(dim=1, keepdim=True)  # (B, 1)
        g_index = (grasp * index).sum(dim=1, keepdim=True)
        chain = torch.stack([index.expand(b, n), (index - g_index) * held, held.expand(b, n)], dim=-1)
        path_rel = (actions[:, None, :, :2] - nodes[:, :, None, :]).flatten(2)  # the gripper's path seen from each node
        shape = (nodes - nodes.mean(dim=1, keepdim=True)).flatten(1)
        return torch.cat([h, actions.flatten(1)[:, None].expand(b, n, -1), path_rel, chain,
                          shape[:, None].expand(b, n, -1)], dim=-1)

    def forward(self, nodes: torch.Tensor, grasp: torch.Tensor, actions: torch.Tensor,
                opening: torch.Tensor | None = None, z: torch.Tensor | None = None,
                previous: torch.Tensor | None = None) -> torch.Tensor:
        c = self.config
        if nodes.shape[1:] != (c.n_nodes, 2) or actions.shape[1:] != (c.horizon + 1, 3):
            raise ValueError(f"model expects nodes (B, {c.n_nodes}, 2) and actions (B, {c.horizon + 1}, 3), got "
                             f"{tuple(nodes.shape)} and {tuple(actions.shape)}")
        for (field, name, source), value in zip(_STEP_INPUTS, (opening, z)):
            if not getattr(c, field):
                continue
            if value is None or value.shape[1:] != (c.horizon + 1,):
                got = None if value is None else tuple(value.shape)
                raise ValueError(f"this model also takes the gripper's {name}, (B, {c.horizon + 1}), got {got}: "
                                 f"its dataset needs {source}")
            actions = torch.cat([actions, value.unsqueeze(-1).to(actions.dtype)], dim=-1)
        if c.history and (previous is None or previous.shape != nodes.shape):
            got = None if previous is None else tuple(previous.shape)
            raise ValueError(f"this model also takes the rope's previous nodes X^(t-1), {tuple(nodes.shape)}, got {got}")
        out = self.mlp(self.features(nodes, grasp, actions, previous))
        if c.head == "node":  # (B, N, T*2) → (B, T, N, 2)
            out = out.view(-1, c.n_nodes, c.horizon, 2).transpose(1, 2)
        out = out.reshape(-1, c.horizon, c.n_nodes, 2) * c.output_scale
        return out + nodes.unsqueeze(1) if c.residual else out


def predict(model: "GraphDLO", batch: dict) -> torch.Tensor:
    """The model's (B, T, N, 2) prediction for a batch of :class:`~gripflow.loaders.GraphDLODataset` samples."""
    return model(batch["nodes"], batch["grasp"], batch["actions"], batch.get("opening"), batch.get("z"),
                 batch.get("previous"))


def graphdlo_loss(pred: torch.Tensor, target: torch.Tensor, nodes: torch.Tensor, *, alpha: float,
                  margin: float = 0.0, loss: str = "mse") -> torch.Tensor:
    """α · MSE(pred, target) + (1 − α) · CosineEmbedding(pred, target) of the rope's shapes
    (``loss="mse"``), or the mean distance of the predicted nodes from the true ones (``loss="distance"``).

    The cosine term compares each predicted state with its target as shape
    vectors: the 2N coordinates relative to the state's own centroid, so it
    rewards the right geometry wherever the rope is (absolute positions in
    [0, 1] would make the cosine ≈ 1 for any prediction). Every pair is labelled
    +1 (``margin`` only matters for pairs labelled −1).

    Parameters
    ----------
    pred, target : (B, T, N, 2) tensors
        Target steps holding NaN (missing labels) are left out.
    nodes : (B, N, 2) tensor, X^t (unused by the shape term; kept for losses on displacements)
    """
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")
    valid = torch.isfinite(target).all(dim=-1).all(dim=-1)  # (B, T): target steps that exist
    if not bool(valid.all()):
        pred, target = pred[valid], target[valid]  # (M, N, 2)
    else:
        pred, target = pred.flatten(0, 1), target.flatten(0, 1)
    if len(pred) == 0:
        return pred.sum() * 0.0
    if loss == "distance":
        # (the small constant keeps the gradient finite where a prediction is exact)
        return torch.sqrt(((pred - target) ** 2).sum(dim=-1) + 1e-10).mean()
    mse = torch.mean((pred - target) ** 2)
    if alpha >= 1.0:
        return mse
    shape_pred = (pred - pred.mean(dim=1, keepdim=True)).flatten(1)
    shape_true = (target - target.mean(dim=1, keepdim=True)).flatten(1)
    labels = torch.ones(len(shape_pred), device=pred.device)
    ce = nn.functional.cosine_embedding_loss(shape_pred, shape_true, labels, margin=margin)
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


def run_features(run_config: dict):
    """The dataset feature names a run trained on (gripflow's defaults for runs that do not record them)."""
    from gripflow.loaders import GraphDLOFeatures

    recorded = run_config.get("dataset", {}).get("features")
    return GraphDLOFeatures(**recorded) if recorded else GraphDLOFeatures()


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
    except pickle.UnpicklingError as exc:
        if "Unsupported global" not in str(exc) and "unsupported GLOBAL" not in str(exc):
            raise CheckpointError(f"{path}: not a readable checkpoint (damaged, or not a torch file)") from None
        # torch's own message suggests weights_only=False: that would run whatever code the file carries
        raise CheckpointError(f"{path}: refused: the file holds more than tensors (loading it would run code "
                              "from it); gripflow loads plain weights only: train the run again or take the "
                              "weights from a source you trust") from None
    except Exception as exc:  # torch raises many kinds for a torn or foreign file
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "damaged"
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {first})") from None
    model = GraphDLO(config)
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not fit the config in {CONFIG} ({exc})") from None
    model.eval()
    return model
