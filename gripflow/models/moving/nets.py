"""The learned pose predictors: an MLP and an LSTM over the last observations, in their canonical frame.

Both read a window's history (:data:`~gripflow.loaders.moving.tracks.HISTORY` observations: time
before the newest, x, y in cm and dψ, in the newest one's frame, :func:`~gripflow.loaders.moving.tracks.canonical`)
and give the pose at each of :data:`~gripflow.loaders.moving.tracks.HORIZONS_S` in that frame, the
newest observation's own time included (the denoised present). :class:`NetPredictor` runs either
online, as the Kalman filter runs.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gripflow.loaders.moving.tracks import HISTORY, HORIZONS_S, canonical, from_canonical

__all__ = ["NETS", "NetPredictor", "PoseLSTM", "PoseMLP"]


class PoseMLP(nn.Module):
    """(B, H, 4) history → (B, K, 3) poses ahead: two hidden layers (the seed's fully connected network)."""

    def __init__(self, history: int = HISTORY, horizons: int = len(HORIZONS_S), hidden: int = 128):
        super().__init__()
        self.horizons = horizons
        self.net = nn.Sequential(nn.Flatten(), nn.Linear(history * 4, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                                 nn.ReLU(), nn.Linear(hidden, horizons * 3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).view(len(x), self.horizons, 3)


class PoseLSTM(nn.Module):
    """(B, H, 4) history → (B, K, 3) poses ahead: an LSTM over the observations, its last state read out."""

    def __init__(self, history: int = HISTORY, horizons: int = len(HORIZONS_S), hidden: int = 64):
        super().__init__()
        self.horizons = horizons
        self.lstm = nn.LSTM(4, hidden, num_layers=2, batch_first=True)
        self.head = nn.Sequential(nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, horizons * 3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.lstm(x)
        return self.head(out[:, -1]).view(len(x), self.horizons, 3)


NETS = {"mlp": PoseMLP, "lstm": PoseLSTM}


class NetPredictor:
    """A trained network as an online predictor: :meth:`update` with each observation, :meth:`predict` any later
    time (between horizons linearly, past the last one along its last stretch). Until it has a full
    history it predicts with ``fallback`` (the Kalman filter)."""

    def __init__(self, name: str, model: nn.Module, fallback, history: int = HISTORY):
        self.name, self.model, self.fallback, self.history = name, model.eval(), fallback, history
        self.reset()

    def reset(self) -> None:
        self.t: list[float] = []
        self.poses: list[np.ndarray] = []
        self.ahead = None
        self.fallback.reset()

    def update(self, t_s: float, pose) -> None:
        self.t.append(float(t_s))
        self.poses.append(np.asarray(pose, np.float64).reshape(3))
        self.t, self.poses = self.t[-self.history:], self.poses[-self.history:]
        self.fallback.update(t_s, pose)
        self.ahead = None
        if len(self.t) == self.history:
            feats, frame = canonical(np.asarray(self.t), np.stack(self.poses))
            with torch.no_grad():
                out = self.model(torch.from_numpy(feats[None]))[0].numpy()
            self.ahead = from_canonical(out, frame)  # (K, 3) world poses at t + HORIZONS_S

    def predict(self, t_s) -> np.ndarray:
        if self.ahead is None:
            return self.fallback.predict(t_s)
        h = np.atleast_1d(np.asarray(t_s, np.float64)) - self.t[-1]
        hz = np.asarray(HORIZONS_S)
        out = np.stack([np.interp(h, hz, self.ahead[:, k]) for k in range(3)], axis=1)
        beyond = h > hz[-1]
        if beyond.any():
            rate = (self.ahead[-1] - self.ahead[-2]) / (hz[-1] - hz[-2])
            out[beyond] = self.ahead[-1] + (h[beyond] - hz[-1])[:, None] * rate
        return out[0] if np.ndim(t_s) == 0 else out
