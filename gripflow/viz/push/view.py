"""Push episodes and datasets in the viewer.

An episode: the object's true footprint in the image and on the plate, its heading, and
the fingers' contact with its normal, coloured by sticking (green) or sliding (orange).
A dataset: the labelled footprint over the image, the labelled and (simulated data) true
positions on the plate, the labelled contact with its motion cone, and the analytic
model's predicted velocity of the object, coloured by its mode.
"""

from __future__ import annotations

import numpy as np

from gripflow.datasets.push import schema
from gripflow.datasets.push.mechanics import rotate
from gripflow.viz.layer import ViewLayer
from gripflow.viz.rerun_columns import send_points, send_scalars, times

__all__ = ["PushView"]

_RED, _STICK, _SLIDE = [255, 70, 70], [60, 220, 90], [255, 160, 40]


class PushView(ViewLayer):
    """``image/object`` and ``world/object`` (the footprint), ``world/contact`` (point and normal, mm),
    ``object/theta_rad`` and ``object/contact_force_n`` (time series)."""

    kind = "push"
    features = (schema.POSE, schema.FOOTPRINT_PX, schema.CONTACT, schema.CONE, schema.TWIST, schema.MODE,
                schema.SIM_POSE)

    def episode(self, rr, rec, t, sims, camera) -> list[str]:
        if not sims or "object/pose_m" not in sims[0]:
            return []
        px = [np.vstack([s["object/footprint_px"], s["object/footprint_px"][:1]]) for s in sims]
        rr.send_columns("image/object", indexes=times(rr, t), columns=rr.LineStrips2D.columns(
            strips=px, colors=[_RED] * len(px)).partition(np.ones(len(px), int)), recording=rec)
        pose = np.array([s["object/pose_m"] for s in sims], np.float64)
        send_points(rr, rec, "world/object", t, pose[:, None, :2] * 1000, radius=2.0, colours=_RED)
        contact = np.array([s["object/contact_m"] for s in sims], np.float64)
        normal = np.array([s["object/contact_normal"] for s in sims], np.float64)
        sticking = np.array([int(s["object/sticking"]) for s in sims])
        ok = np.isfinite(contact).all(axis=1)
        colours = np.array([_STICK if k == 1 else _SLIDE for k in sticking], np.uint8)
        rr.send_columns("world/contact", indexes=times(rr, t), columns=rr.Arrows2D.columns(
            origins=contact[ok] * 1000, vectors=normal[ok] * 8.0, colors=colours[ok]).partition(ok.astype(int)),
            recording=rec)
        send_scalars(rr, rec, "object/theta_rad", t, pose[:, 2])
        send_scalars(rr, rec, "object/contact_force_n",
                     t, np.array([float(s["object/contact_force_n"]) for s in sims]))
        return ["image/object", "world/object", "world/contact", "object/theta_rad", "object/contact_force_n"]

    def dataset(self, rr, rec, cols, lo, hi, t, units) -> list[str]:
        entities = []
        if schema.FOOTPRINT_PX in cols:
            fp = cols[schema.FOOTPRINT_PX][lo:hi].astype(np.float64).reshape(hi - lo, -1, 2)
            strips = [np.vstack([f, f[:1]]) if np.isfinite(f).all() else np.zeros((0, 2)) for f in fp]
            rr.send_columns("image/object_label", indexes=times(rr, t), columns=rr.LineStrips2D.columns(
                strips=strips, colors=[[255, 255, 255]] * len(strips)).partition(np.ones(len(strips), int)),
                recording=rec)
            entities.append("image/object_label")
        if schema.POSE not in cols:
            return entities
        pose = cols[schema.POSE][lo:hi].astype(np.float64)
        send_points(rr, rec, "world/object_label", t, pose[:, None, :2] * 1000, radius=1.5, colours=[255, 255, 255])
        send_scalars(rr, rec, "object/theta_label_rad", t, pose[:, 2])
        entities += ["world/object_label", "object/theta_label_rad"]
        if schema.SIM_POSE in cols:
            truth = cols[schema.SIM_POSE][lo:hi].astype(np.float64)
            send_points(rr, rec, "world/object", t, truth[:, None, :2] * 1000, radius=2.0, colours=_RED)
            entities.append("world/object")
        theta = np.nan_to_num(pose[:, 2])
        if schema.CONTACT in cols:
            c = cols[schema.CONTACT][lo:hi].astype(np.float64)
            at = rotate(c[:, :2], theta) + pose[:, :2]
            ok = np.isfinite(at).all(axis=1)
            mode = cols[schema.MODE][lo:hi, 0] if schema.MODE in cols else np.ones(hi - lo, int)
            colours = np.array([_STICK if m == 1 else _SLIDE for m in mode], np.uint8)
            rr.send_columns("world/contact_label", indexes=times(rr, t), columns=rr.Arrows2D.columns(
                origins=at[ok] * 1000, vectors=rotate(c[ok, 2:], theta[ok]) * 8.0, colors=colours[ok]).partition(
                ok.astype(int)), recording=rec)
            entities.append("world/contact_label")
            if schema.CONE in cols:
                cone = cols[schema.CONE][lo:hi].astype(np.float64).reshape(hi - lo, 2, 2)
                has = ok & np.isfinite(cone).all(axis=(1, 2))
                rr.send_columns("world/motion_cone", indexes=times(rr, t), columns=rr.Arrows2D.columns(
                    origins=np.repeat(at[has] * 1000, 2, axis=0), vectors=cone[has].reshape(-1, 2) * 12.0,
                    colors=[[120, 170, 255]] * (2 * int(has.sum()))).partition(2 * has.astype(int)), recording=rec)
                entities.append("world/motion_cone")
        if schema.TWIST in cols:
            tw = cols[schema.TWIST][lo:hi].astype(np.float64)
            moving = np.isfinite(pose[:, :2]).all(axis=1) & (np.abs(tw[:, :2]).sum(axis=1) > 0)
            rr.send_columns("world/analytic_velocity", indexes=times(rr, t), columns=rr.Arrows2D.columns(
                origins=pose[moving, :2] * 1000, vectors=tw[moving, :2] * 1000,  # mm per s: 1 s of motion
                colors=[[255, 230, 80]] * int(moving.sum())).partition(moving.astype(int)), recording=rec)
            send_scalars(rr, rec, "object/analytic_mode", t, cols[schema.MODE][lo:hi, 0].astype(np.float64)
                         if schema.MODE in cols else np.zeros(hi - lo))
            entities += ["world/analytic_velocity", "object/analytic_mode"]
        return entities

    def predictions(self, rr, rec, root, episode: int, run: str, t, cols, lo, hi, units) -> list[str]:
        """The run's learned and hybrid models, the physics model and the analytic model, each rolled out 5
        frames from every contact frame of the episode: the predicted positions on the plate (mm), drawn at
        the start frame, beside where the object really was 5 frames later."""
        from gripflow.errors import ViewError
        from gripflow.loaders.push.windows import PushWindows, load_push_data
        from gripflow.models.push.evaluate import analytic_twist_fn, load_push_run, net_twist_fn
        from gripflow.models.push.physics import physics_rollout
        from gripflow.models.push.rollout import rollout

        _, learned, hybrid = load_push_run(run)
        data = load_push_data(root)
        ids = np.unique(data.episode)
        if episode not in ids:
            raise ViewError(f"{root}: no episode {episode}")
        try:
            w = PushWindows.from_data(data, [episode], 5)
        except Exception as exc:  # no contact window in this episode
            raise ViewError(f"{root}: episode {episode} has no push to predict ({exc})") from None
        first = int(np.flatnonzero(data.episode == episode)[0])
        frames = w.start - first
        theta0 = np.nan_to_num(w.pose0[:, 2])
        out = []
        preds = (("learned", rollout(w, data.meta, net_twist_fn(learned, w, data.meta)), [90, 160, 255]),
                 ("hybrid", rollout(w, data.meta, net_twist_fn(hybrid, w, data.meta)), [60, 220, 90]),
                 ("physics", physics_rollout(w, data), [240, 120, 240]),
                 ("analytic", rollout(w, data.meta, analytic_twist_fn(w, data.meta)), [255, 230, 80]))
        for name, rolled, colour in preds:
            pred = rolled[:, -1]
            at = rotate(pred[:, :2], theta0) + w.pose0[:, :2]
            full = np.full((len(t), 1, 2), np.nan)
            full[frames, 0] = at * 1000
            send_points(rr, rec, f"world/prediction/{name}", t, full, radius=1.2, colours=colour)
            out.append(f"world/prediction/{name}")
        truth = np.full((len(t), 1, 2), np.nan)
        later = data.pose[w.start + 5, :2]
        truth[frames, 0] = later * 1000
        send_points(rr, rec, "world/prediction/truth_t5", t, truth, radius=1.2, colours=[255, 255, 255])
        return out + ["world/prediction/truth_t5"]

    def series(self) -> list[tuple[str, str]]:
        return [("object", "object: heading (rad), contact force (N)")]
