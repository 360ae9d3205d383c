"""The constant-acceleration Kalman filter that predicts a moving object's pose (the seed's first predictor).

Nine states: x, y (m) and dψ (rad), each with its rate and its acceleration. The predict step runs
the constant-acceleration model over the time since the last observation, driven by white jerk
(``jerk_m`` on x and y, ``jerk_rad`` on dψ: the spectral densities' square roots), from a start at the
first observation at rest, within ``rate_*`` and ``accel_*`` (one σ); the update step
corrects it with each observation (σ ``noise_m``, ``noise_rad``). A prediction is the state run
forward to the asked time with no update. filterpy holds the filter.
"""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

__all__ = ["KalmanPredictor", "StaticPredictor", "transition"]


def transition(dt_s: float) -> np.ndarray:
    """(9, 9) the constant-acceleration model over ``dt_s``, states ordered (x, ẋ, ẍ, y, ẏ, ÿ, ψ, ψ̇, ψ̈)."""
    f = np.array([[1.0, dt_s, 0.5 * dt_s * dt_s], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])
    return np.kron(np.eye(3), f)


class KalmanPredictor:
    """Online: :meth:`update` with each observation, :meth:`predict` any later time."""

    name = "kalman"

    def __init__(self, *, noise_m: float = 0.002, noise_rad: float = 0.02, jerk_m: float = 0.05,
                 jerk_rad: float = 0.5, rate_m_s: float = 0.05, rate_rad_s: float = 1.0, accel_m_s2: float = 0.02,
                 accel_rad_s2: float = 0.2):
        self.noise_m, self.noise_rad = float(noise_m), float(noise_rad)
        self.jerk_m, self.jerk_rad = float(jerk_m), float(jerk_rad)
        self.rate_m_s, self.rate_rad_s = float(rate_m_s), float(rate_rad_s)
        self.accel_m_s2, self.accel_rad_s2 = float(accel_m_s2), float(accel_rad_s2)
        self.reset()

    def params(self) -> dict:
        return {"noise_m": self.noise_m, "noise_rad": self.noise_rad, "jerk_m": self.jerk_m, "jerk_rad": self.jerk_rad,
                "rate_m_s": self.rate_m_s, "rate_rad_s": self.rate_rad_s, "accel_m_s2": self.accel_m_s2,
                "accel_rad_s2": self.accel_rad_s2}

    def reset(self) -> None:
        self.kf: KalmanFilter | None = None
        self.t_s = None

    def _q(self, dt_s: float) -> np.ndarray:
        q = np.zeros((9, 9))
        for k, jerk in enumerate((self.jerk_m, self.jerk_m, self.jerk_rad)):
            q[3 * k:3 * k + 3, 3 * k:3 * k + 3] = Q_continuous_white_noise(3, dt_s, jerk ** 2)
        return q

    def update(self, t_s: float, pose) -> None:
        """Take the observation ``pose`` (3,) x, y (m), dψ (rad) made at ``t_s``."""
        z = np.asarray(pose, np.float64).reshape(3)
        if self.kf is None:
            kf = KalmanFilter(dim_x=9, dim_z=3)
            kf.x = np.zeros(9)
            kf.x[[0, 3, 6]] = z
            kf.P = np.diag(np.array([[self.noise_m ** 2, self.rate_m_s ** 2, self.accel_m_s2 ** 2]] * 2
                                    + [[self.noise_rad ** 2, self.rate_rad_s ** 2, self.accel_rad_s2 ** 2]]
                                    ).reshape(-1))
            kf.H = np.zeros((3, 9))
            kf.H[[0, 1, 2], [0, 3, 6]] = 1.0
            kf.R = np.diag([self.noise_m ** 2, self.noise_m ** 2, self.noise_rad ** 2])
            self.kf, self.t_s = kf, float(t_s)
            return
        dt = max(float(t_s) - self.t_s, 0.0)
        if dt > 0:
            self.kf.predict(F=transition(dt), Q=self._q(dt))
        self.kf.update(z)
        self.t_s = float(t_s)

    def predict(self, t_s) -> np.ndarray:
        """(3,) the pose at ``t_s`` (or (N, 3) at each of ``t_s`` (N,)), the state run forward without updates."""
        if self.kf is None:
            raise ValueError("no observation yet: update() before predict()")
        t = np.atleast_1d(np.asarray(t_s, np.float64))
        out = np.stack([(transition(max(v - self.t_s, 0.0)) @ self.kf.x)[[0, 3, 6]] for v in t])
        return out[0] if np.ndim(t_s) == 0 else out


class StaticPredictor:
    """The baseline that assumes the object stays where it was last seen."""

    name = "static"

    def reset(self) -> None:
        self.last = None

    def __init__(self):
        self.reset()

    def update(self, t_s: float, pose) -> None:
        self.last = np.asarray(pose, np.float64).reshape(3)

    def predict(self, t_s) -> np.ndarray:
        if self.last is None:
            raise ValueError("no observation yet: update() before predict()")
        return self.last.copy() if np.ndim(t_s) == 0 else np.repeat(self.last[None], len(np.atleast_1d(t_s)), 0)
