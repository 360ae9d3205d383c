"""Scoring a predictor online, as the controller uses it: fed each track's observations in order, asked at each
window's newest observation for the poses ahead (pure numpy; the predictors may hold torch models)."""

from __future__ import annotations

import math

import numpy as np

from gripflow.loaders.moving.tracks import REPORT_S, Track, TrackWindows

__all__ = ["online_errors"]


def online_errors(predictor, tracks: list[Track], wins: TrackWindows, horizons_s=REPORT_S
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(position error (N, H) m, turn error (N, H) rad) of ``predictor`` at each window of ``wins`` and each of
    ``horizons_s`` after its newest observation, the predictor having seen that track's observations up to it."""
    pos = np.full((len(wins), len(horizons_s)), np.nan)
    turn = np.full_like(pos, np.nan)
    want: dict[int, dict[int, int]] = {}
    for i, (e, k) in enumerate(zip(wins.episode, wins.obs_index)):
        want.setdefault(int(e), {})[int(k)] = i
    h = np.asarray(horizons_s, np.float64)
    for tr in tracks:
        rows = want.get(tr.episode)
        if not rows:
            continue
        predictor.reset()
        last = max(rows)
        for k in range(last + 1):
            t = float(tr.obs_t_s[k])
            predictor.update(t, tr.obs_pose[k])
            i = rows.get(k)
            if i is None:
                continue
            got = predictor.predict(t + h)
            truth = tr.truth_at(t + h)
            pos[i] = np.hypot(got[:, 0] - truth[:, 0], got[:, 1] - truth[:, 1])
            turn[i] = np.abs((got[:, 2] - truth[:, 2] + math.pi) % (2 * math.pi) - math.pi)
    return pos, turn
