"""Moving-object episodes and datasets in the viewer.

On the plate (mm): the object's true position (red), the observer's last observation (white, 5 Hz,
late and noisy), the controller's predicted pose for its grasp (yellow) and its chosen grasp (the
jaws' closing line, cyan). Series: the observation's error against the truth when it was made, the
prediction's error, the turn dψ, and whether the object is still on its carrier.
"""

from __future__ import annotations

import math

import numpy as np

from gripflow.datasets.moving import schema
from gripflow.viz.layer import ViewLayer
from gripflow.viz.rerun_columns import send_points, send_scalars, times

__all__ = ["MovingView"]

_RED, _WHITE, _YELLOW, _CYAN = [255, 70, 70], [255, 255, 255], [255, 230, 80], [80, 220, 255]


class MovingView(ViewLayer):
    """``world/object``, ``world/observed``, ``world/predicted``, ``world/grasp``; ``object/observation_error_mm``,
    ``object/prediction_error_mm``, ``object/dpsi_rad``, ``object/carried``."""

    kind = "moving"
    features = (schema.OBSERVED_POSE, schema.OBSERVED, schema.AGE, schema.TRUE_POSE, schema.PREDICTED,
                schema.GRASP, schema.CARRIED)

    def _draw(self, rr, rec, t, truth, observed, age, predicted, grasp, carried) -> list[str]:
        send_points(rr, rec, "world/object", t, truth[:, None, :2] * 1000, radius=2.0, colours=_RED)
        send_points(rr, rec, "world/observed", t, observed[:, None, :2] * 1000, radius=1.5, colours=_WHITE)
        send_points(rr, rec, "world/predicted", t, predicted[:, None, :2] * 1000, radius=1.5, colours=_YELLOW)
        ok = np.isfinite(grasp).all(axis=1)
        half = np.where(ok, grasp[:, 4] / 2 + 0.004, 0.0)
        vec = np.stack([np.cos(np.nan_to_num(grasp[:, 3])), np.sin(np.nan_to_num(grasp[:, 3]))], axis=1) * half[:, None]
        rr.send_columns("world/grasp", indexes=times(rr, t), columns=rr.Arrows2D.columns(
            origins=(grasp[ok, :2] - vec[ok]) * 1000, vectors=2 * vec[ok] * 1000,
            colors=[_CYAN] * int(ok.sum())).partition(ok.astype(int)), recording=rec)
        # each observation against the truth when it was made (it arrived its age later)
        fps = 1.0 / np.median(np.diff(t)) if len(t) > 1 else 1.0
        made = np.clip(np.arange(len(t)) - np.rint(age * fps).astype(np.int64), 0, len(t) - 1)
        obs_err = np.hypot(*(observed[:, :2] - truth[made, :2]).T) * 1000
        send_scalars(rr, rec, "object/observation_error_mm", t, obs_err)
        # the controller predicts for the end of the step: the next row's truth
        ahead = np.concatenate([truth[1:], truth[-1:]])
        pred_err = np.hypot(*(predicted[:, :2] - ahead[:, :2]).T) * 1000
        send_scalars(rr, rec, "object/prediction_error_mm", t, np.where(np.isfinite(pred_err), pred_err, math.nan))
        send_scalars(rr, rec, "object/dpsi_rad", t, truth[:, 2])
        send_scalars(rr, rec, "object/carried", t, carried.astype(np.float64))
        return ["world/object", "world/observed", "world/predicted", "world/grasp", "object/observation_error_mm",
                "object/prediction_error_mm", "object/dpsi_rad", "object/carried"]

    def episode(self, rr, rec, t, sims, camera) -> list[str]:
        if not sims or "moving/true_pose" not in sims[0]:
            return []

        def col(name, width):
            return np.array([np.asarray(s[name], np.float64).reshape(width) for s in sims])

        truth = col("moving/true_pose", 4)[:, [0, 1, 3]]
        return self._draw(rr, rec, t, truth, col("moving/observed_pose", 3), col("moving/age_s", 1)[:, 0],
                          col("moving/predicted", 3), col("moving/grasp", 5), col("moving/carried", 1)[:, 0] > 0.5)

    def dataset(self, rr, rec, cols, lo, hi, t, units) -> list[str]:
        if schema.TRUE_POSE not in cols or schema.OBSERVED_POSE not in cols:
            return []
        n = hi - lo

        def col(name, width, fill=np.nan):
            return (cols[name][lo:hi].astype(np.float64).reshape(n, width) if name in cols
                    else np.full((n, width), fill))

        truth = col(schema.TRUE_POSE, 4)[:, [0, 1, 3]]
        return self._draw(rr, rec, t, truth, col(schema.OBSERVED_POSE, 3), col(schema.AGE, 1, 0.0)[:, 0],
                          col(schema.PREDICTED, 3), col(schema.GRASP, 5), col(schema.CARRIED, 1, 1.0)[:, 0] > 0.5)

    def series(self) -> list[tuple[str, str]]:
        return [("object/observation_error_mm", "observation error (mm)"),
                ("object/prediction_error_mm", "prediction error (mm)"), ("object/dpsi_rad", "turn dψ (rad)")]
