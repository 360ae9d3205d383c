"""Pose-prediction windows: what a pose predictor learns from and is scored on, read once from a moving-object
dataset.

Each episode becomes a :class:`Track`: its noisy observations (5 Hz) and its truth (every step).
From each observation k with :data:`HISTORY` observations up to it, while the object is still on
its carrier for the next second, a window holds

- the history: those observations' times and poses in the **canonical frame** of the newest one
  (:func:`canonical`: its pose at the origin, the history's overall direction of travel along +x),
  so that a learned predictor sees every heading as one;
- the targets: the true pose at each of :data:`HORIZONS_S` (0 to 1 s after the newest observation,
  interpolated between steps) in the same frame.

Episodes are split into train and held-out by a seeded permutation, as every task's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.lerobot_reader import DatasetError, read_columns, read_dataset_kind, read_info
from gripflow.datasets.moving import schema
from gripflow.datasets.moving.paths import KINDS

__all__ = ["HISTORY", "HORIZONS_S", "REPORT_S", "Track", "TrackWindows", "canonical", "from_canonical",
           "load_tracks", "split_tracks", "windows"]

HISTORY = 10  # observations a window holds, the newest included (2 s at 5 Hz: a sinusoid's sway needs it)
HORIZONS_S = tuple(round(0.1 * k, 3) for k in range(11))  # 0, 0.1, ..., 1 s after the newest observation
REPORT_S = (0.2, 0.5, 1.0)  # the look-aheads the errors are reported at
POSITION_SCALE = 100.0  # canonical positions in cm, so that the networks see numbers near 1


@dataclass(frozen=True)
class Track:
    """One episode's observations and truth.

    Attributes
    ----------
    episode : int
    kind : str
        The path's kind (:data:`~gripflow.datasets.moving.paths.KINDS`).
    obs_t_s : (M,) float64
        When each observation was made (s from the episode's start; it arrived its latency later).
    obs_pose : (M, 3) float64
        Observed x, y (m), dψ (rad).
    t_s : (T,) float64
        Each step's time.
    truth : (T, 3) float64
        The true x, y (m), dψ (rad) at each step.
    carried : (T,) bool
        Still on its carrier (its motion is the path's).
    """

    episode: int
    kind: str
    obs_t_s: np.ndarray
    obs_pose: np.ndarray
    t_s: np.ndarray
    truth: np.ndarray
    carried: np.ndarray

    def truth_at(self, t_s) -> np.ndarray:
        """(N, 3) the true pose at times ``t_s`` (N,), linearly between steps."""
        t = np.atleast_1d(np.asarray(t_s, np.float64))
        return np.stack([np.interp(t, self.t_s, self.truth[:, k]) for k in range(3)], axis=1)

    def carried_until_s(self) -> float:
        """The last time the object was on its carrier."""
        off = np.nonzero(~self.carried)[0]
        return float(self.t_s[off[0] - 1]) if len(off) and off[0] > 0 else float(self.t_s[-1])


def canonical(t_s: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, float]]:
    """A history in its newest observation's canonical frame.

    Parameters
    ----------
    t_s : (H,) float
        The observations' times (s), oldest first.
    poses : (H, 3) float
        Their x, y (m) and dψ (rad).

    Returns
    -------
    features : (H, 4) float32
        Time before the newest (s, <= 0), x and y (cm) rotated so that the history's travel (oldest to
        newest) points along +x, and dψ (rad) from the newest.
    frame : ((3,) origin, angle rad)
        What :func:`from_canonical` maps back with.
    """
    t = np.asarray(t_s, np.float64)
    q = np.asarray(poses, np.float64)
    origin = q[-1].copy()
    d = q[-1, :2] - q[0, :2]
    angle = math.atan2(d[1], d[0]) if np.hypot(*d) > 1e-4 else 0.0
    c, s = math.cos(angle), math.sin(angle)
    rel = q - origin
    x = c * rel[:, 0] + s * rel[:, 1]
    y = -s * rel[:, 0] + c * rel[:, 1]
    feats = np.stack([t - t[-1], x * POSITION_SCALE, y * POSITION_SCALE, rel[:, 2]], axis=1)
    return feats.astype(np.float32), (origin, angle)


def to_canonical(poses: np.ndarray, frame) -> np.ndarray:
    """(K, 3) world poses in ``frame`` (:func:`canonical`'s): x, y in cm, dψ from the origin's."""
    origin, angle = frame
    rel = np.asarray(poses, np.float64) - origin
    c, s = math.cos(angle), math.sin(angle)
    return np.stack([(c * rel[:, 0] + s * rel[:, 1]) * POSITION_SCALE,
                     (-s * rel[:, 0] + c * rel[:, 1]) * POSITION_SCALE, rel[:, 2]], axis=1)


def from_canonical(out: np.ndarray, frame) -> np.ndarray:
    """(..., 3) canonical poses (x, y cm, dψ) back in the world (m, rad)."""
    origin, angle = frame
    o = np.asarray(out, np.float64)
    c, s = math.cos(angle), math.sin(angle)
    x, y = o[..., 0] / POSITION_SCALE, o[..., 1] / POSITION_SCALE
    return np.stack([origin[0] + c * x - s * y, origin[1] + s * x + c * y, origin[2] + o[..., 2]], axis=-1)


def load_tracks(root: str | Path) -> list[Track]:
    """Every episode of the moving-object dataset ``root`` as a :class:`Track`.

    Raises
    ------
    DatasetError
        When ``root`` is not a moving-object dataset or lacks the features a predictor needs.
    """
    info = read_info(root)
    kind = read_dataset_kind(root, info)
    if kind != "moving":
        raise DatasetError(f"{root}: a {kind} dataset; pose predictors train on a moving dataset "
                           "(`gripflow collect` on a moving card, then `gripflow label`)")
    missing = [k for k in (*schema.REQUIRED, schema.CARRIED) if k not in info["features"]]
    if missing:
        raise DatasetError(f"{root}: no {', '.join(missing)} in meta/info.json; label it again with `gripflow label`")
    cols = read_columns(root, [schema.OBSERVED_POSE, schema.OBSERVED, schema.AGE, schema.TRUE_POSE, schema.PATH,
                               schema.CARRIED, "episode_index", "frame_index"])
    ep = np.asarray(cols["episode_index"], np.int64).reshape(-1)
    frame = np.asarray(cols["frame_index"], np.int64).reshape(-1)
    n = len(ep)
    seen = np.asarray(cols[schema.OBSERVED]).reshape(n).astype(bool)
    age = np.asarray(cols[schema.AGE], np.float64).reshape(n)
    observed = np.asarray(cols[schema.OBSERVED_POSE], np.float64).reshape(n, 3)
    truth = np.asarray(cols[schema.TRUE_POSE], np.float64).reshape(n, 4)[:, [0, 1, 3]]
    path = np.asarray(cols[schema.PATH], np.float64).reshape(n, 10)
    carried = np.asarray(cols[schema.CARRIED]).reshape(n).astype(bool)
    fps = float(info["fps"])
    out = []
    for e in np.unique(ep):
        rows = np.nonzero(ep == e)[0]
        rows = rows[np.argsort(frame[rows], kind="stable")]
        t = frame[rows] / fps
        s = seen[rows]
        made = t[s] - age[rows][s]  # when each observation was made (it arrived its latency later)
        out.append(Track(int(e), KINDS[int(round(path[rows[0], 0]))], made, observed[rows][s], t, truth[rows],
                         carried[rows]))
    return out


def split_tracks(tracks: list[Track], *, val_share: float = 0.2, seed: int = 0) -> tuple[list[Track], list[Track]]:
    """(train, held out): ``val_share`` of the episodes (at least one each way where there are two), by ``seed``."""
    eps = np.array(sorted(t.episode for t in tracks))
    n_val = int(round(len(eps) * val_share))
    if len(eps) > 1:
        n_val = min(max(n_val, 1), len(eps) - 1)
    val = set(np.random.default_rng(seed).permutation(eps)[:n_val].tolist())
    return [t for t in tracks if t.episode not in val], [t for t in tracks if t.episode in val]


@dataclass(frozen=True)
class TrackWindows:
    """Windows of tracks (N of them).

    Attributes
    ----------
    history : (N, HISTORY, 4) float32
        Each window's history in its canonical frame (:func:`canonical`).
    targets : (N, len(HORIZONS_S), 3) float32
        The true pose at each horizon, in the same frame.
    origin : (N, 3) float64 and angle : (N,) float64
        Each window's frame.
    t_s : (N,) float64
        The newest observation's time.
    episode : (N,) int64
    obs_index : (N,) int64
        The newest observation's index in its track.
    kind : (N,) int64
        The path kind's index.
    """

    history: np.ndarray
    targets: np.ndarray
    origin: np.ndarray
    angle: np.ndarray
    t_s: np.ndarray
    episode: np.ndarray
    obs_index: np.ndarray
    kind: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    def truth_world(self, tracks: list[Track], horizon_s: float) -> np.ndarray:
        """(N, 3) the true world pose ``horizon_s`` after each window's newest observation."""
        by = {t.episode: t for t in tracks}
        return np.concatenate([by[int(e)].truth_at([t + horizon_s]) for e, t in zip(self.episode, self.t_s)])


def windows(tracks: list[Track], *, history: int = HISTORY) -> TrackWindows:
    """Every window of ``tracks`` (see the module's docstring)."""
    cols: dict[str, list] = {k: [] for k in ("history", "targets", "origin", "angle", "t_s", "episode", "obs_index",
                                             "kind")}
    horizons = np.asarray(HORIZONS_S)
    for tr in tracks:
        until = tr.carried_until_s()
        for k in range(history - 1, len(tr.obs_t_s)):
            t = tr.obs_t_s[k]
            if t + horizons[-1] > until + 1e-9:
                break
            feats, frame = canonical(tr.obs_t_s[k - history + 1:k + 1], tr.obs_pose[k - history + 1:k + 1])
            cols["history"].append(feats)
            cols["targets"].append(to_canonical(tr.truth_at(t + horizons), frame).astype(np.float32))
            cols["origin"].append(frame[0])
            cols["angle"].append(frame[1])
            cols["t_s"].append(t)
            cols["episode"].append(tr.episode)
            cols["obs_index"].append(k)
            cols["kind"].append(KINDS.index(tr.kind))
    if not cols["t_s"]:
        return TrackWindows(np.zeros((0, history, 4), np.float32), np.zeros((0, len(horizons), 3), np.float32),
                            np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64),
                            np.zeros(0, np.int64))
    return TrackWindows(np.stack(cols["history"]), np.stack(cols["targets"]), np.stack(cols["origin"]),
                        np.asarray(cols["angle"]), np.asarray(cols["t_s"]), np.asarray(cols["episode"], np.int64),
                        np.asarray(cols["obs_index"], np.int64), np.asarray(cols["kind"], np.int64))
