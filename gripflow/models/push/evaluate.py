"""The push models rolled out over held-out windows beside the analytic model and the static object.

Per horizon k = 1..H: the mean position error (mm) of the object's origin, the mean
turn error (degrees, modulo the footprint's symmetry; discs have none) and the
normalised MSE of the pose change (x, y, θ), each dimension's squared error over the
variance of its true change (Bauza & Rodriguez 2017's measure: 1 is as good as
predicting the mean change).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from gripflow.datasets.push.mechanics import pushed_twist, wrap_angle
from gripflow.errors import CheckpointError
from gripflow.loaders.push.windows import PushWindows, load_push_data
from gripflow.models.push.nets import HybridTwist, LearnedTwist, NetConfig
from gripflow.models.push.physics import physics_rollout
from gripflow.models.push.rollout import rollout, static_rollout

__all__ = ["METHODS", "SCORED", "PushEvalResult", "analytic_twist_fn", "evaluate_push", "load_push_run", "net_twist_fn"]

METHODS = ("learned", "hybrid", "physics", "analytic", "static")
SCORED = ("learned", "hybrid", "physics")  # the models the analytic one is measured against


@dataclass(frozen=True)
class PushEvalResult:
    """``errors[measure][method]``: a list over k = 1..H; measures ``mm``, ``deg``, ``nmse``."""

    dataset: str
    run: str
    split: str
    episodes: list
    windows: int
    horizon: int
    errors: dict = field(default_factory=dict)

    def ratio(self, k: int, measure: str = "mm") -> float:
        """The best of the learned, hybrid and physics models' error at horizon k over the analytic model's."""
        e = self.errors[measure]
        return min(e[m][k - 1] for m in SCORED) / e["analytic"][k - 1]

    def networks_ratio(self, k: int, measure: str = "mm") -> float:
        """The better of the two trained networks (learned, hybrid) at horizon k over the analytic model."""
        e = self.errors[measure]
        return min(e["learned"][k - 1], e["hybrid"][k - 1]) / e["analytic"][k - 1]

    def best(self, k: int, measure: str = "mm") -> str:
        """The name of the model with the least error at horizon k."""
        return min(SCORED, key=lambda m: self.errors[measure][m][k - 1])

    def to_dict(self) -> dict:
        k = min(10, self.horizon)
        return {"dataset": self.dataset, "run": self.run, "split": self.split, "episodes": self.episodes,
                "windows": self.windows, "horizon": self.horizon, "errors": self.errors,
                f"best_model_h{k}_ratio": self.ratio(k)}

    def describe(self) -> list[str]:
        k = min(10, self.horizon)
        return [f"{self.run} on {self.dataset} ({self.split}: {len(self.episodes)} episodes, {self.windows} windows): "
                "object pose error per horizon", self.table(),
                f"best model ({self.best(k)}) / analytic at h{k}: {self.ratio(k):.3f} (mm), nmse "
                + ", ".join(f"{m} {self.errors['nmse'][m][k - 1]:.3f}" for m in (*SCORED, "analytic"))]

    def table(self) -> str:
        head = "k " + "".join(f" {m + ' ' + u:>12s}" for u in ("mm", "deg") for m in METHODS)
        rows = [head]
        for k in range(self.horizon):
            rows.append(f"{k + 1:<2d}" + "".join(f" {self.errors[u][m][k]:12.3f}" for u in ("mm", "deg")
                                                 for m in METHODS))
        return "\n".join(rows)


def analytic_twist_fn(windows, meta_by_card):
    """The analytic model's twist: the card's nominal c and μ, the rows' contacts."""
    c = np.array([meta_by_card[k].c_m for k in windows.card])
    mu = np.array([meta_by_card[k].mu_pusher for k in windows.card])

    def fn(r, n, v, g, seg, rows):
        out = np.zeros((len(rows), 3))
        for value in np.unique(np.stack([c[rows], mu[rows]], axis=1), axis=0):
            sel = (c[rows] == value[0]) & (mu[rows] == value[1])
            out[sel] = pushed_twist(r[sel], n[sel], v[sel], float(value[0]), float(value[1]), seg[sel]).twist
        return out

    return fn


def net_twist_fn(model, windows, meta_by_card):
    """A twist network's twist for the rows that touch, with each window's context."""
    c = torch.as_tensor([meta_by_card[k].c_m for k in windows.card], dtype=torch.float32)
    mu = torch.as_tensor([meta_by_card[k].mu_pusher for k in windows.card], dtype=torch.float32)
    context = torch.as_tensor(windows.context, dtype=torch.float32)

    analytic = analytic_twist_fn(windows, meta_by_card)

    @torch.no_grad()
    def fn(r, n, v, g, seg, rows):
        idx = torch.as_tensor(rows)
        f = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
        a = analytic(r, n, v, g, seg, rows)
        return model(f(r), f(n), f(v), f(g), f(a), context[idx], c[idx], mu[idx]).double().numpy()

    return fn


def horizon_errors(pred: np.ndarray, target: np.ndarray, periods: np.ndarray) -> dict:
    """Per horizon: mean mm, mean degrees (where the turn is observable), normalised MSE."""
    mm = np.linalg.norm(pred[..., :2] - target[..., :2], axis=-1).mean(axis=0) * 1000.0
    dth = np.abs(wrap_angle(pred[..., 2] - target[..., 2], periods[:, None]))
    seen = np.isfinite(dth)
    deg = np.degrees(np.where(seen, dth, 0).sum(axis=0) / np.maximum(seen.sum(axis=0), 1))
    nmse = []
    for k in range(pred.shape[1]):
        parts = []
        for d in range(3):
            t, p = target[:, k, d], pred[:, k, d]
            ok = np.isfinite(t)
            if ok.sum() > 1 and np.var(t[ok]) > 0:
                err = wrap_angle(p[ok] - t[ok], periods[ok]) if d == 2 else p[ok] - t[ok]
                parts.append(np.mean(err ** 2) / np.var(t[ok]))
        nmse.append(float(np.mean(parts)) if parts else math.nan)
    return {"mm": mm.tolist(), "deg": deg.tolist(), "nmse": nmse}


def load_push_run(run_dir: str | Path):
    """(config, learned model, hybrid model) of a ``gripflow train push`` run; state dicts only."""
    run = Path(run_dir)
    try:
        cfg = json.loads((run / "config.json").read_text())
        config = NetConfig(**cfg["config"])
        models = []
        for name, cls in (("learned", LearnedTwist), ("hybrid", HybridTwist)):
            m = cls(config)
            m.load_state_dict(torch.load(run / f"{name}.pt", weights_only=True))
            m.eval()
            models.append(m)
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as exc:
        raise CheckpointError(f"{run}: not a readable push run ({type(exc).__name__}: {exc}); train one with "
                              "`gripflow train push DATASET --out RUN`") from None
    return cfg, models[0], models[1]


def evaluate_push(run_dir: str | Path, dataset, *, split: str = "auto", horizon: int = 10, cards=None,
                  data=None) -> PushEvalResult:
    """Roll the run's models, the analytic model and the static object out over windows of ``dataset``.

    ``split="auto"``: the run's held-out episodes when ``dataset`` is what it trained on, else all;
    ``cards`` restricts the windows to those cards (the held-out-shape test).
    """
    cfg, learned, hybrid = load_push_run(run_dir)
    roots = [dataset] if isinstance(dataset, (str, Path)) else list(dataset)
    same = sorted(str(Path(r).resolve()) for r in roots) == sorted(cfg["dataset"]["roots"])
    data = data or load_push_data(roots)
    if split == "auto":
        split = "val" if same and cards is None else "all"
    if split == "val":
        if not same:
            from gripflow.errors import DatasetError

            raise DatasetError(f"{', '.join(map(str, roots))}: not the dataset {run_dir} was trained on, so it has no "
                               "held-out split of that run; use split 'all'")
        episodes = np.asarray(cfg["dataset"]["val_episodes"])
    else:
        episodes = data.episodes
    windows = PushWindows.from_data(data, episodes, horizon, cards=cards)
    meta = data.meta
    periods = np.array([2 * math.pi / max(meta[c].order, 1) for c in windows.card])
    preds = {"learned": rollout(windows, meta, net_twist_fn(learned, windows, meta)),
             "hybrid": rollout(windows, meta, net_twist_fn(hybrid, windows, meta)),
             "physics": physics_rollout(windows, data),
             "analytic": rollout(windows, meta, analytic_twist_fn(windows, meta)),
             "static": static_rollout(windows)}
    per = {m: horizon_errors(p, windows.target, periods) for m, p in preds.items()}
    errors = {u: {m: per[m][u] for m in METHODS} for u in ("mm", "deg", "nmse")}
    return PushEvalResult(", ".join(map(str, roots)), str(run_dir), split, sorted(set(episodes.tolist())),
                          len(windows), horizon, errors)
