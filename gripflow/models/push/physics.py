"""The physics model: quasi-static pushing over the card's pressure distribution, with each episode's centre
of mass and pusher friction learned from its own earlier pushes.

This is the hybrid "learned parameters" model of Kloss et al. 2020, with the analytic model's physics
taken one step back, before its ellipsoid:

* **The physics.** The plate's friction is integrated over a grid of support points spread over the
  card's footprint under its nominal pressure (``uniform`` or ``rim``), so the limit surface is that
  of the pressure distribution itself, not the ellipsoid fitted to it. The fingers' block meets the
  object's outline exactly, and every step is the quasi-static balance that
  :mod:`gripflow.datasets.push.quasistatic_kernel` solves (a point contact sticks or slides; a face
  on a face is a line contact). The grid (``support_points``) is the model's own, finer than a
  simulator's, and the block is the one the dataset's provenance records (the collision block).
* **The learned parameters.** What the card does not know, each episode's centre of mass and pusher
  friction, is estimated from the episode's labelled contact steps before a window's start: an
  extended Kalman filter over (c_x, c_y, μ_p), each step's observation the object's labelled motion
  over one frame against the model's replay of it from the labelled pose (finite-difference
  Jacobians). A disc's turn is not seen in its labels, so the filter also carries it (the model's
  own turn, integrated over the steps), and the centre of mass turns with it.

The analytic model never sees these parameters; this one learns them from the same labels the
networks train on, causally (a window at t₀ uses the steps that end by t₀).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from gripflow.datasets.push.mechanics import support_points, support_weights, wrap_angle
from gripflow.datasets.push.quasistatic_kernel import quasi_static_step

__all__ = ["EpisodeEstimates", "PhysicsConfig", "PhysicsModel", "identify_episodes", "physics_rollout"]

# no walls: the collector keeps its pushes 10 mm from them, and a window's frame is the object's, not the plate's
_FAR_WALLS = np.array([-1e3, 1e3, -1e3, 1e3])
_WEIGHT_N = 0.03  # the plate's total friction (N); quasi-static motion does not depend on it


@dataclass(frozen=True)
class PhysicsConfig:
    """The physics model's settings.

    Attributes
    ----------
    support_points : int
        Support points spread over the footprint under its pressure (at least this many).
    substeps : int
        Quasi-static steps per frame (the fingers' path between frames taken as straight).
    com_prior_m : float
        Prior standard deviation of the centre of mass about the card's nominal one, per axis, m.
    mu_prior : float
        Prior standard deviation of the pusher friction, relative to the nominal μ_p.
    noise_mm : float
        A labelled frame-to-frame motion's noise (two poses' label errors and the model's), mm.
    noise_rad : float
        The same for the turn, rad.
    turn_noise_rad : float
        A disc's carried turn's drift per step, rad.
    """

    support_points: int = 60
    substeps: int = 10
    com_prior_m: float = 0.003
    mu_prior: float = 0.3
    noise_mm: float = 0.12
    noise_rad: float = 0.003
    turn_noise_rad: float = 0.005


@njit(cache=True)
def _replay(pose0, pusher, pushing, foot, disc_r, sup, limits, half, walls, mu_p, substeps, out):
    """Step each row's object along its fingers' path: pose0 (W, 3), pusher (W, K + 1, 3), pushing (W, K),
    limits (W, n), mu_p (W,); out (W, K, 3) the pose at each frame's end."""
    res = np.empty(11)
    for w in range(pose0.shape[0]):
        pose = pose0[w].copy()
        guess = np.zeros(3)
        b0 = pusher[w, 0].copy()
        for k in range(pusher.shape[1] - 1):
            a, b = pusher[w, k], pusher[w, k + 1]
            for s in range(1, substeps + 1):
                b1 = a + (b - a) * (s / substeps)
                if pushing[w, k]:
                    quasi_static_step(pose, foot, disc_r, sup, limits[w], b0, b1, half, True, walls, mu_p[w], 0.5,
                                      guess, res)
                    if res[0] != 0.0 or res[1] != 0.0 or res[2] != 0.0:
                        pose[0] += res[0]
                        pose[1] += res[1]
                        pose[2] += res[2]
                        guess[0], guess[1], guess[2] = res[0] * 1e3, res[1] * 1e3, res[2]
                    else:
                        guess[:] = 0.0
                b0 = b1
            out[w, k] = pose


class PhysicsModel:
    """The quasi-static model of one dataset's object and fingers (:class:`~gripflow.loaders.push.windows.PushMeta`).

    Parameters
    ----------
    meta : PushMeta
        The dataset's nominal object and pusher (its footprint, pressure and collision block).
    config : PhysicsConfig
        The support grid's size and the steps a frame.
    """

    def __init__(self, meta, config: PhysicsConfig = PhysicsConfig()):
        self.meta, self.config = meta, config
        self.disc_r = float(meta.disc_radius_m or 0.0)
        self.foot = np.zeros((0, 2)) if self.disc_r else np.ascontiguousarray(meta.footprint_m, np.float64)
        self.support = np.ascontiguousarray(support_points(meta.footprint_m, meta.pressure, config.support_points))
        self.half = np.array([meta.pusher_m[0] / 2, meta.pusher_m[1] / 2])

    def replay(self, pose0: np.ndarray, pusher: np.ndarray, pushing: np.ndarray, com_m: np.ndarray,
               mu_pusher: np.ndarray) -> np.ndarray:
        """(W, K, 3) the object's pose (x, y m, θ rad) at the end of each of K frames.

        Parameters
        ----------
        pose0 : (W, 3) array
            Each row's start pose (plate or any fixed frame).
        pusher : (W, K + 1, 3) array
            The fingers' block (x, y, θ) at each frame, same frame.
        pushing : (W, K) bool array
            Whether the block is down (can touch the object) over each frame.
        com_m : (W, 2) array
            Each row's centre of mass in the object's frame, m.
        mu_pusher : (W,) array
            Each row's friction between fingers and object.
        """
        w_n, k_n = len(pose0), pusher.shape[1] - 1
        limits = np.stack([support_weights(self.support, c) for c in np.asarray(com_m, np.float64)]) * _WEIGHT_N
        out = np.zeros((w_n, k_n, 3))
        if w_n and k_n:
            _replay(np.ascontiguousarray(pose0, np.float64), np.ascontiguousarray(pusher, np.float64),
                    np.ascontiguousarray(pushing, np.bool_), self.foot, self.disc_r, self.support,
                    np.ascontiguousarray(limits), self.half, _FAR_WALLS, np.ascontiguousarray(mu_pusher, np.float64),
                    int(self.config.substeps), out)
        return out


@dataclass(frozen=True)
class EpisodeEstimates:
    """The filter's estimates after each of an episode's contact steps (S of them, in time order).

    ``frame`` (S,) the step's frame t (its observation ends at t + 1); ``com_m`` (S, 2), ``mu_pusher``
    (S,) and ``turn_rad`` (S,) (a disc's carried turn, else 0) after that step; ``prior`` the values
    before any step.
    """

    frame: np.ndarray
    com_m: np.ndarray
    mu_pusher: np.ndarray
    turn_rad: np.ndarray
    prior: tuple

    def at(self, t0: int) -> tuple[np.ndarray, float, float]:
        """(com_m (2,) m, mu_pusher, turn_rad) known at frame t₀ (an index into the dataset's frames): after
        the steps whose motion ends by t₀, else the prior."""
        i = int(np.searchsorted(self.frame, t0, side="left")) - 1  # steps t < t₀ end at t + 1 <= t₀
        if i < 0:
            return self.prior
        return self.com_m[i], float(self.mu_pusher[i]), float(self.turn_rad[i])


def _filter_episode(model: PhysicsModel, data, frames: np.ndarray) -> EpisodeEstimates:
    """Run the extended Kalman filter over one episode's contact steps ``frames`` (in time order).

    A step whose poses or fingers are not all finite, or whose observation lies beyond the filter's
    99.9 % gate (a bad pose fit, a wall), leaves the estimates as they were.
    """
    cfg, meta = model.config, model.meta
    disc = model.disc_r > 0
    x = np.array([meta.com_m[0], meta.com_m[1], meta.mu_pusher], np.float64)
    P = np.diag([cfg.com_prior_m ** 2, cfg.com_prior_m ** 2, (cfg.mu_prior * meta.mu_pusher) ** 2])
    turn = 0.0
    prior = (x[:2].copy(), float(x[2]), 0.0)
    h = np.array([2e-4, 2e-4, 0.02 * meta.mu_pusher])  # finite-difference steps
    out_c, out_mu, out_turn = [], [], []
    n_obs = 2 if disc else 3  # a disc's turn is not in its labels
    R = np.diag([cfg.noise_mm ** 2, cfg.noise_mm ** 2, cfg.noise_rad ** 2][:n_obs])
    gate = (13.8, 16.3)[n_obs - 2]  # χ² at 99.9 %, 2 and 3 degrees of freedom
    # the centre of mass stays well inside the footprint's box (where the linear pressure still balances it)
    foot = np.asarray(meta.footprint_m)
    mid, half = (foot.min(axis=0) + foot.max(axis=0)) / 2, (foot.max(axis=0) - foot.min(axis=0)) / 2
    lo_c, hi_c = mid - 0.6 * half, mid + 0.6 * half
    period = 2 * np.pi / meta.order if not disc else 2 * np.pi
    for t in frames:
        pose, nxt = data.pose[t].copy(), data.pose[t + 1]
        pusher = data.pusher[t:t + 2]
        pose[2] = turn if disc else pose[2]
        if np.isfinite(pose).all() and np.isfinite(pusher).all() and np.isfinite(nxt[:n_obs]).all():
            rows = np.repeat(x[None], 4, axis=0)
            rows[1:, :] += np.diag(h)
            pushing = np.full((4, 1), bool(data.lowered[t] and data.lowered[t + 1]))
            end = model.replay(np.repeat(pose[None], 4, axis=0), np.repeat(pusher[None], 4, axis=0), pushing,
                               rows[:, :2], rows[:, 2])[:, 0]
            move = end - pose  # (4, 3) the predicted motion over the frame
            z_hat = np.concatenate([move[:, :2] * 1e3, move[:, 2:3]], axis=1)  # mm, mm, rad
            z = np.array([(nxt[0] - pose[0]) * 1e3, (nxt[1] - pose[1]) * 1e3,
                          0.0 if disc else float(wrap_angle(nxt[2] - pose[2], period))])
            J = (z_hat[1:] - z_hat[0]).T / h  # (3 observations, 3 parameters)
            H = J[:n_obs]
            S = H @ P @ H.T + R
            nu = z[:n_obs] - z_hat[0, :n_obs]
            if np.isfinite(S).all() and np.isfinite(nu).all() and float(nu @ np.linalg.solve(S, nu)) <= gate:
                K = np.linalg.solve(S, H @ P).T
                x_new = x + K @ nu
                x_new[:2] = np.clip(x_new[:2], lo_c, hi_c)
                x_new[2] = np.clip(x_new[2], 0.02, 1.5)
                A = np.eye(3) - K @ H
                P = A @ P @ A.T + K @ R @ K.T  # Joseph's form: stays symmetric and positive
                P = (P + P.T) / 2
                if disc:  # the disc turns as the model says, with the parameters as now estimated
                    turn += float(z_hat[0, 2] + J[2] @ (x_new - x))
                    # the carried turn drifts, and the centre of mass's place with it
                    off = max(float(np.linalg.norm(x_new[:2] - meta.com_m)), 0.001)
                    P[:2, :2] += np.eye(2) * (cfg.turn_noise_rad * off) ** 2
                x = x_new
        out_c.append(x[:2].copy())
        out_mu.append(float(x[2]))
        out_turn.append(turn)
    n = len(frames)
    return EpisodeEstimates(np.asarray(frames, np.int64), np.asarray(out_c).reshape(n, 2), np.asarray(out_mu),
                            np.asarray(out_turn), prior)


def identify_episodes(data, episodes, config: PhysicsConfig = PhysicsConfig()) -> dict:
    """Each episode's centre of mass and pusher friction, learned from its labelled contact steps.

    Parameters
    ----------
    data : PushData
        A push dataset's frames (:func:`~gripflow.loaders.push.windows.load_push_data`).
    episodes : array of int
        The episodes to run the filter over.
    config : PhysicsConfig

    Returns
    -------
    dict
        {episode: :class:`EpisodeEstimates`}, the estimates after each of its contact steps (an episode
        without one is left out: its windows get the nominal values).
    """
    models: dict = {}
    out = {}
    frames = data.steps["frame"]
    for ep in np.asarray(episodes).tolist():
        f = np.sort(frames[data.episode[frames] == ep])
        if not len(f):
            continue
        card = data.card[f[0]]
        if card not in models:
            models[card] = PhysicsModel(data.meta[card], config)
        out[ep] = _filter_episode(models[card], data, f)
    return out


def physics_rollout(windows, data, config: PhysicsConfig = PhysicsConfig(),
                    estimates: dict | None = None) -> np.ndarray:
    """The physics model rolled out over push windows, each with its episode's parameters as known at t₀.

    Parameters
    ----------
    windows : PushWindows
        Windows of ``data`` (their fingers' path in t₀'s object frame).
    data : PushData
        The dataset they come from (its episodes' earlier contact steps teach the parameters).
    config : PhysicsConfig
    estimates : dict, optional
        :func:`identify_episodes`' result, when already at hand.

    Returns
    -------
    (W, H, 3) ndarray
        The object's poses over t₀+1..t₀+H in t₀'s object frame (m, rad), as
        :func:`~gripflow.models.push.rollout.rollout` gives them.
    """
    eps = np.unique(data.episode[windows.start])
    estimates = estimates if estimates is not None else identify_episodes(data, eps, config)
    w_n, h = len(windows), windows.horizon
    out = np.zeros((w_n, h, 3))
    pushing = windows.lowered[:, :-1] & windows.lowered[:, 1:] if windows.lowered is not None else \
        np.ones((w_n, h), bool)
    for card in np.unique(windows.card):
        rows = np.flatnonzero(windows.card == card)
        model = PhysicsModel(data.meta[card], config)
        com = np.zeros((len(rows), 2))
        mu = np.zeros(len(rows))
        pose0 = np.zeros((len(rows), 3))
        for i, w in enumerate(rows):
            t0 = int(windows.start[w])
            est = estimates.get(int(data.episode[t0]))
            c, m, turn = est.at(t0) if est is not None else (data.meta[card].com_m, data.meta[card].mu_pusher, 0.0)
            com[i], mu[i] = c, m
            pose0[i, 2] = turn if model.disc_r else 0.0
        poses = model.replay(pose0, windows.pusher[rows], pushing[rows], com, mu)
        poses[..., 2] -= pose0[:, None, 2]
        out[rows] = poses
    return out
