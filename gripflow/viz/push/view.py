"""Push episodes in the viewer: the object's true footprint in the image and on the plate, its heading, and the
fingers' contact with its normal, coloured by sticking (green) or sliding (orange)."""

from __future__ import annotations

import numpy as np

from gripflow.viz.layer import ViewLayer
from gripflow.viz.rerun_columns import send_points, send_scalars, times

__all__ = ["PushView"]

_RED, _STICK, _SLIDE = [255, 70, 70], [60, 220, 90], [255, 160, 40]


class PushView(ViewLayer):
    """``image/object`` and ``world/object`` (the footprint), ``world/contact`` (point and normal, mm),
    ``object/theta_rad`` and ``object/contact_force_n`` (time series)."""

    kind = "push"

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

    def series(self) -> list[tuple[str, str]]:
        return [("object", "object: heading (rad), contact force (N)")]
