"""RL episodes and datasets in the viewer: the reward and each of its terms (reach, touch, grasp, lift, collision,
step) as series, the return so far, the jaws' height, opening and claw, and the objects the observation
holds on the plate (mm)."""

from __future__ import annotations

import numpy as np

from gripflow.datasets.rl import schema
from gripflow.viz.layer import ViewLayer
from gripflow.viz.rerun_columns import send_points, send_scalars

__all__ = ["RLView"]


class RLView(ViewLayer):
    """``reward/<term>``, ``reward/total``, ``reward/return``, ``jaws/z_m``, ``jaws/opening_m``, ``jaws/closed``,
    ``world/objects_seen``."""

    kind = "rl"
    features = (schema.REWARD, schema.TERMS, schema.STATE, schema.ENV_STATE, schema.SUCCESS)

    def _draw(self, rr, rec, t, reward, terms, state, objects) -> list[str]:
        out = []
        for k, name in enumerate(schema.TERM_NAMES):
            send_scalars(rr, rec, f"reward/{name}", t, terms[:, k])
            out.append(f"reward/{name}")
        send_scalars(rr, rec, "reward/total", t, reward)
        send_scalars(rr, rec, "reward/return", t, np.cumsum(reward))
        for k, name in ((2, "z_m"), (5, "opening_m"), (6, "closed")):
            send_scalars(rr, rec, f"jaws/{name}", t, state[:, k])
        seen = objects.reshape(len(t), -1, 8)
        xy = np.where(seen[..., :1] > 0, seen[..., 1:3], np.nan) * 1000
        send_points(rr, rec, "world/objects_seen", t, xy, radius=2.0, colours=[255, 120, 60])
        send_points(rr, rec, "world/jaws", t, state[:, None, :2] * 1000, radius=1.5, colours=[200, 200, 200])
        return out + ["reward/total", "reward/return", "jaws/z_m", "jaws/opening_m", "jaws/closed",
                      "world/objects_seen", "world/jaws"]

    def episode(self, rr, rec, t, sims, camera) -> list[str]:
        if not sims or "rl/reward" not in sims[0]:
            return []
        reward = np.array([float(np.asarray(s["rl/reward"]).reshape(-1)[0]) for s in sims])
        terms = np.array([np.asarray(s["rl/terms"], np.float64).reshape(len(schema.TERM_NAMES)) for s in sims])
        state = np.array([np.asarray(s["rl/state"], np.float64).reshape(7) for s in sims])
        objects = np.array([np.asarray(s["rl/objects"], np.float64).reshape(-1) for s in sims])
        return self._draw(rr, rec, t, reward, terms, state, objects)

    def dataset(self, rr, rec, cols, lo, hi, t, units) -> list[str]:
        if schema.REWARD not in cols or schema.TERMS not in cols or schema.STATE not in cols:
            return []
        objects = cols[schema.ENV_STATE][lo:hi].astype(np.float64) if schema.ENV_STATE in cols \
            else np.zeros((hi - lo, 8))
        return self._draw(rr, rec, t, cols[schema.REWARD][lo:hi, 0].astype(np.float64),
                          cols[schema.TERMS][lo:hi].astype(np.float64), cols[schema.STATE][lo:hi].astype(np.float64),
                          objects)

    def series(self) -> list[tuple[str, str]]:
        return [("reward", "reward and its terms"), ("jaws", "the jaws")]
