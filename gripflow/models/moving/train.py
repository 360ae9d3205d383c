"""Training the pose predictors on a moving-object dataset's tracks: the Kalman filter's noise read off the data
and its jerk tuned by grid, the MLP and the LSTM fitted by Adam, each on the train episodes.

``gripflow train pose DATASET RUN`` writes ``mlp.pt`` and ``lstm.pt`` (state dicts) and
``config.json`` (the split, the Kalman filter's parameters, the networks' sizes, the loss histories).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from gripflow.datasets.outputs import check_run_dir
from gripflow.errors import CheckpointError, DatasetError
from gripflow.loaders.moving.tracks import HISTORY, HORIZONS_S, REPORT_S, load_tracks, split_tracks, windows
from gripflow.models.moving.kalman import KalmanPredictor
from gripflow.models.moving.nets import NETS, NetPredictor
from gripflow.models.moving.online import online_errors

__all__ = ["MODEL", "PoseSettings", "PoseTrainResult", "load_pose_run", "make_run_predictor", "replace_kf",
           "train_from_options", "train_pose_run", "tune_kalman"]

MODEL = "pose"
#: the turn's weight in the loss: 0.1 rad counts as 1 cm
TURN_WEIGHT = 10.0
JERKS_M = (0.0003, 0.001, 0.003, 0.01, 0.03, 0.1, 0.3)
JERKS_RAD = (0.03, 0.1, 0.3, 1.0, 3.0)
ACCELS_M = (0.001, 0.003, 0.01, 0.03)  # the start's acceleration σ (m/s²)
MAX_HISTORY = 50
PICK_SHARE = 0.15  # of the train episodes, on which each network's epoch is picked


@dataclass(frozen=True)
class PoseSettings:
    minutes: float = 4.0  # for both networks together
    epochs: int = 400
    batch_size: int = 256
    lr: float = 1e-3
    seed: int = 0
    hidden_mlp: int = 128
    hidden_lstm: int = 64
    history: int = HISTORY  # observations a window holds


@dataclass(frozen=True)
class PoseTrainResult:
    run_dir: str
    train_windows: int
    val_windows: int
    kalman: dict
    val_mm_1s: dict
    minutes: float

    def describe(self) -> list[str]:
        mm = ", ".join(f"{k} {v:.2f}" for k, v in self.val_mm_1s.items())
        return [f"{self.run_dir}: trained on {self.train_windows} windows ({self.val_windows} held out) in "
                f"{self.minutes:.1f} min",
                f"Kalman filter: noise {self.kalman['noise_m'] * 1000:.2f} mm, {self.kalman['noise_rad']:.3f} rad; "
                f"jerk {self.kalman['jerk_m']} m/s³, {self.kalman['jerk_rad']} rad/s³, start acceleration σ "
                f"{self.kalman['accel_m_s2']} m/s²",
                f"held-out position error 1 s ahead (mm): {mm}"]


def _loss(pred: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    d = pred - y
    return (d[..., :2] ** 2).sum(-1).mean() + TURN_WEIGHT ** 2 * (d[..., 2] ** 2).mean()


def _fit(name: str, settings: PoseSettings, train, val, budget_s: float, progress=None):
    torch.manual_seed(settings.seed)
    model = NETS[name](history=settings.history,
                       hidden=settings.hidden_mlp if name == "mlp" else settings.hidden_lstm)
    opt = torch.optim.Adam(model.parameters(), lr=settings.lr)
    x, y = torch.from_numpy(train.history), torch.from_numpy(train.targets)
    xv, yv = torch.from_numpy(val.history), torch.from_numpy(val.targets)
    g = torch.Generator().manual_seed(settings.seed)
    best, best_state, history, val_history = math.inf, None, [], []
    t0 = time.perf_counter()
    steps = 0
    for epoch in range(settings.epochs):
        order = torch.randperm(len(x), generator=g)
        total = 0.0
        model.train()
        for i in range(0, len(x), settings.batch_size):
            b = order[i:i + settings.batch_size]
            loss = _loss(model(x[b]), y[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
            steps += 1
        history.append(total / len(x))
        model.eval()
        with torch.no_grad():
            v = float(_loss(model(xv), yv)) if len(xv) else history[-1]
        val_history.append(v)
        if v < best:  # the picking windows (train episodes the fit does not see) choose the epoch kept
            best, best_state = v, {k: t.clone() for k, t in model.state_dict().items()}
        elapsed = time.perf_counter() - t0
        if progress is not None:
            progress(epoch + 1, steps, history[-1], elapsed, budget_s)
        if elapsed > budget_s:
            break
    if best_state is not None:  # else every picking loss was NaN: the last epoch stands
        model.load_state_dict(best_state)
    return model.eval(), history, val_history


def tune_kalman(tracks, wins) -> KalmanPredictor:
    """The Kalman filter whose observation noise is the tracks' own (observed minus true) and whose jerk
    and starting acceleration minimise the mean position error at :data:`REPORT_S` over ``wins``, by grid (the
turn's jerk then minimises the turn's error)."""
    res = np.concatenate([tr.obs_pose - tr.truth_at(tr.obs_t_s) for tr in tracks])
    noise_m = float(np.sqrt((res[:, :2] ** 2).mean()))
    noise_rad = float(np.sqrt((res[:, 2] ** 2).mean()))
    best, best_kf = math.inf, None
    for jm in JERKS_M:
        for am in ACCELS_M:
            kf = KalmanPredictor(noise_m=noise_m, noise_rad=noise_rad, jerk_m=jm, accel_m_s2=am)
            err = float(np.nanmean(online_errors(kf, tracks, wins)[0]))
            if err < best:
                best, best_kf = err, kf
    best = math.inf
    jm, am = best_kf.jerk_m, best_kf.accel_m_s2
    for jr in JERKS_RAD:
        kf = KalmanPredictor(noise_m=noise_m, noise_rad=noise_rad, jerk_m=jm, accel_m_s2=am, jerk_rad=jr)
        err = float(np.nanmean(online_errors(kf, tracks, wins)[1]))
        if err < best:
            best, best_kf = err, kf
    return best_kf


def train_pose_run(dataset: str | Path, run_dir: str | Path, settings: PoseSettings = PoseSettings(), *,
                   val_share: float = 0.2, overwrite: bool = False, progress=None, threads: int = 2) -> PoseTrainResult:
    """Tune the Kalman filter and train the MLP and the LSTM on ``dataset``'s train episodes into ``run_dir``."""
    run = check_run_dir(run_dir, [dataset], overwrite=overwrite)
    tracks = load_tracks(dataset)
    train_t, val_t = split_tracks(tracks, val_share=val_share, seed=settings.seed)
    # the epoch kept is picked on a slice of the train episodes: the held-out ones only score
    fit_t, pick_t = split_tracks(train_t, val_share=PICK_SHARE, seed=settings.seed + 1)
    h = settings.history
    train_w, val_w = windows(train_t, history=h), windows(val_t, history=h)
    fit_w, pick_w = windows(fit_t, history=h), windows(pick_t, history=h)
    if len(train_w) == 0:
        raise DatasetError(f"{dataset}: no windows to train on ({len(tracks)} episodes; a window needs {h} "
                           f"observations and {HORIZONS_S[-1]} s of carried motion after them); record longer or "
                           "more episodes")
    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    kf = tune_kalman(train_t, train_w)
    budget = max(settings.minutes * 60.0 - (time.perf_counter() - t0), 1.0)
    nets, hist = {}, {}
    for i, name in enumerate(NETS):
        share = budget / len(NETS)
        # one bar over both networks: each reports its own clock, offset by the shares before it
        report = None if progress is None else (
            lambda e, s, loss, el, _b, off=i * share: progress(e, s, loss, off + min(el, share), budget))
        nets[name], losses, picks = _fit(name, settings, fit_w if len(fit_w) else train_w,
                                         pick_w if len(pick_w) else train_w, share, report)
        hist[name] = {"history": losses, "pick_history": picks}
    minutes = (time.perf_counter() - t0) / 60.0
    val_mm = {}
    if len(val_w):
        for name, pred in (("kalman", kf), *((n, NetPredictor(n, m, replace_kf(kf), history=h))
                                             for n, m in nets.items())):
            val_mm[name] = float(np.nanmean(online_errors(pred, val_t, val_w, (1.0,))[0]) * 1000)
    run.mkdir(parents=True, exist_ok=True)  # everything computed: the run's files are written together
    for name, model in nets.items():
        torch.save(model.state_dict(), run / f"{name}.pt")
    cfg = {"model": MODEL, "history": h, "horizons_s": list(HORIZONS_S), "report_s": list(REPORT_S),
           "kalman": kf.params(),
           "nets": {"mlp": {"hidden": settings.hidden_mlp}, "lstm": {"hidden": settings.hidden_lstm}},
           "dataset": {"roots": [str(Path(dataset).resolve())], "val_share": val_share, "seed": settings.seed,
                       "val_episodes": sorted(t.episode for t in val_t)},
           "train": {**asdict(settings), "windows": len(train_w), "val_windows": len(val_w), "minutes": minutes,
                     **hist, "val_mm_1s": val_mm}}
    (run / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    return PoseTrainResult(str(run), len(train_w), len(val_w), kf.params(), val_mm, minutes)


def replace_kf(kf: KalmanPredictor) -> KalmanPredictor:
    """A fresh filter with ``kf``'s parameters."""
    return KalmanPredictor(**kf.params())


def train_from_options(dataset, run_dir, options: dict, *, overwrite: bool = False, progress=None):
    """:func:`train_pose_run` from the command line's options."""
    settings = replace(PoseSettings(), **{k: options[k] for k in ("minutes", "epochs", "batch_size", "lr", "seed",
                                                                   "history") if k in options})
    return train_pose_run(dataset, run_dir, settings, val_share=options.get("val_share", 0.2), overwrite=overwrite,
                          progress=progress)


def load_pose_run(run_dir: str | Path) -> tuple[dict, KalmanPredictor, dict]:
    """(config, the tuned Kalman filter, {"mlp": model, "lstm": model}) of a `gripflow train pose` run.

    Raises
    ------
    CheckpointError
        When ``run_dir`` is not a readable pose run, or its networks do not load.
    """
    run = Path(run_dir)
    try:
        cfg = json.loads((run / "config.json").read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{run / 'config.json'}: not readable ({exc}); is {run} a `gripflow train pose` run?"
                              ) from None
    if not isinstance(cfg, dict) or cfg.get("model") != MODEL:
        raise CheckpointError(f"{run}: holds a run of model {cfg.get('model') if isinstance(cfg, dict) else None!r}, "
                              f"not {MODEL}")
    history = cfg.get("history")
    if not isinstance(history, int) or not 2 <= history <= MAX_HISTORY or \
            [round(h, 3) for h in cfg.get("horizons_s", [])] != list(HORIZONS_S):
        raise CheckpointError(f"{run}: trained on {history!r} observations and horizons {cfg.get('horizons_s')}; "
                              f"this gripflow's predictors read 2-{MAX_HISTORY} observations and horizons "
                              f"{list(HORIZONS_S)}: train it again")
    try:
        kf = KalmanPredictor(**cfg["kalman"])
        hidden = {name: int(cfg["nets"][name]["hidden"]) for name in NETS}
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{run / 'config.json'}: not a pose run's config (its kalman or nets entry: {exc!r}); "
                              "train it again with `gripflow train pose`") from None
    nets = {}
    for name, cls in NETS.items():
        model = cls(history=history, hidden=hidden[name])
        try:
            model.load_state_dict(torch.load(run / f"{name}.pt", map_location="cpu", weights_only=True))
        except Exception as exc:  # noqa: BLE001 (a truncated or foreign file fails in many ways: pickle, EOF, shapes)
            raise CheckpointError(f"{run / (name + '.pt')}: does not load ({type(exc).__name__}: {exc}); train it "
                                  "again with `gripflow train pose`") from None
        nets[name] = model.eval()
    return cfg, kf, nets


def make_run_predictor(name: str, run_dir: str | Path | None):
    """The predictor ``name`` ("kalman", "mlp", "lstm"): a pose run's (the Kalman filter as it tuned it), or the
    default Kalman filter where ``run_dir`` is None."""
    if run_dir is None:
        if name != "kalman":
            raise CheckpointError(f"the {name} predictor needs a `gripflow train pose` run")
        return KalmanPredictor()
    _cfg, kf, nets = load_pose_run(run_dir)
    if name == "kalman":
        return kf
    return NetPredictor(name, nets[name], replace_kf(kf), history=_cfg["history"])
