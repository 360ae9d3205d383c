"""Grasp scenes, trials and datasets in the viewer (plate coordinates in mm, seen from above).

A scene episode: each object's centre. A trial episode (``gripflow trial``): the jaws and the
grasped object every frame, the phase, the object's height and, on the last frame, the outcome.
A dataset episode (one scene, one row per grasp): every grasp of the scene as a jaw-to-jaw segment
coloured by its robust Ferrari–Canny (red 0, green at Dex-Net's 0.002 and above), the row's own
grasp drawn thicker, crossed out when its jaws would collide, and the metrics as series. With
``--run`` (a ``gripflow train gqcnn`` run): the GQ-CNN's probability for each row, and the
cross-entropy planner's choice on the scene's depth image, drawn in white.
"""

from __future__ import annotations

import numpy as np

from gripflow.datasets.grasp import schema
from gripflow.datasets.grasp.dexnet import POSITIVE_THRESHOLD
from gripflow.viz.layer import ViewLayer
from gripflow.viz.rerun_columns import send_points, send_scalars, times

__all__ = ["GraspView", "quality_colours"]

_JAWS, _OBJECT, _PLAN = [90, 160, 255], [255, 70, 70], [255, 255, 255]


def quality_colours(q: np.ndarray) -> np.ndarray:
    """(N, 3) uint8: red at quality 0 to green at the positive threshold and above."""
    f = np.clip(np.nan_to_num(np.asarray(q, np.float64)) / POSITIVE_THRESHOLD, 0.0, 1.0)[:, None]
    return ((1 - f) * np.array([230, 50, 40]) + f * np.array([40, 210, 70])).astype(np.uint8)


def _segments(contacts: np.ndarray) -> np.ndarray:
    """(N, 2, 2) jaw-to-jaw segments (mm) from (N, 12) contacts."""
    c = np.asarray(contacts, np.float64)
    return np.stack([c[:, 0:2], c[:, 3:5]], axis=1) * 1000.0


class GraspView(ViewLayer):
    """``world/objects``, ``world/jaws``, ``trial/*``; for datasets ``world/grasps``, ``world/grasp``,
    ``grasp/*`` and, with a run, ``world/plan`` and ``grasp/gqcnn``."""

    kind = "grasp"
    features = (schema.CONTACTS, schema.ROBUST, schema.FERRARI_CANNY, schema.COLLISION_FREE, schema.MAX_FORCE,
                schema.POSE, schema.CROP, schema.HAND_POSE)

    def episode(self, rr, rec, t, sims, camera) -> list[str]:
        if not sims or "objects/pose_m" not in sims[0]:
            return []
        poses = np.array([np.asarray(s["objects/pose_m"], np.float64)[:, :2] for s in sims]) * 1000.0
        send_points(rr, rec, "world/objects", t, poses, radius=3.0, colours=_OBJECT)
        out = ["world/objects"]
        if "trial/fingers_m" in sims[0]:
            jaws = np.array([np.asarray(s["trial/fingers_m"], np.float64)[:, :2] for s in sims]) * 1000.0
            send_points(rr, rec, "world/jaws", t, jaws, radius=2.5, colours=_JAWS)
            send_scalars(rr, rec, "trial/phase", t, np.array([float(s["trial/phase"][0]) for s in sims]))
            heights = np.array([np.asarray(s["objects/pose_m"], np.float64)[:, 2].max() for s in sims])
            send_scalars(rr, rec, "trial/highest_object_m", t, heights)
            last = sims[-1]
            if "trial/success" in last:
                outcome = "held" if int(last["trial/success"][0]) else "dropped or missed"
                rr.log("trial/outcome", rr.TextDocument(f"{outcome}: lifted {float(last['trial/lift_m'][0]):.3f} m "
                                                        f"(dataset row {int(last['trial/row'][0])})"),
                       static=True, recording=rec)
                out.append("trial/outcome")
            out += ["world/jaws", "trial/phase", "trial/highest_object_m"]
        return out

    def dataset(self, rr, rec, cols, lo, hi, t, units) -> list[str]:
        if schema.CONTACTS not in cols:
            return []
        seg = _segments(cols[schema.CONTACTS][lo:hi])
        robust = cols[schema.ROBUST][lo:hi, 0].astype(np.float64) if schema.ROBUST in cols else np.zeros(hi - lo)
        colours = quality_colours(robust)
        rr.log("world/grasps", rr.LineStrips2D(list(seg), colors=colours, radii=0.4), static=True, recording=rec)
        rr.send_columns("world/grasp", indexes=times(rr, t), columns=rr.LineStrips2D.columns(
            strips=list(seg), colors=colours, radii=np.full(len(seg), 1.2, np.float32)).partition(np.ones(len(seg), int)),
            recording=rec)
        out = ["world/grasps", "world/grasp"]
        if schema.COLLISION_FREE in cols:
            hit = ~cols[schema.COLLISION_FREE][lo:hi, 0].astype(bool)
            mid = seg.mean(axis=1)
            send_points(rr, rec, "world/collision", t, np.where(hit[:, None], mid, np.nan)[:, None, :], radius=2.0,
                        colours=[255, 140, 0])
            out.append("world/collision")
        for key, name in ((schema.ROBUST, "robust_ferrari_canny"), (schema.FERRARI_CANNY, "ferrari_canny"),
                          (schema.MAX_FORCE, "max_force_n")):
            if key in cols:
                send_scalars(rr, rec, f"grasp/{name}", t, cols[key][lo:hi, 0].astype(np.float64))
                out.append(f"grasp/{name}")
        return out

    def predictions(self, rr, rec, root, episode: int, run: str, t, cols, lo, hi, units) -> list[str]:
        """The run's GQ-CNN probability for every row of the episode, and the planner's grasp on its scene."""
        from gripflow.datasets.card import card_from_dict
        from gripflow.datasets.episode_reader import open_episode
        from gripflow.datasets.side_files import read_provenance
        from gripflow.errors import ViewError
        from gripflow.models.grasp.evaluate import load_gqcnn_run
        from gripflow.models.grasp.gqcnn import predict
        from gripflow.models.grasp.planner import plan_grasp

        _, model = load_gqcnn_run(run)
        if schema.CROP not in cols or schema.HAND_POSE not in cols:
            raise ViewError(f"{root}: no depth crops to score (not a grasp dataset of gripflow label)")
        crops = cols[schema.CROP][lo:hi].astype(np.float32).reshape(hi - lo, 32, 32)
        prob = predict(model, crops, cols[schema.HAND_POSE][lo:hi, 2:3].astype(np.float32))
        send_scalars(rr, rec, "grasp/gqcnn", t, prob)
        out = ["grasp/gqcnn"]
        sources = (read_provenance(root) or {}).get("episodes") or []
        if episode < len(sources):
            try:
                with open_episode(sources[episode]) as ep:
                    cam = ep.header.cameras.get("depth")
                    grasps = card_from_dict(ep.header.card).grasps
                    frame = next(iter(ep.frames()))
                    depth = frame.images["depth"].decode() / 1000.0 if "depth" in frame.images else None
            except Exception as exc:  # the scene moved or is damaged: the scores are still drawn
                raise ViewError(f"{sources[episode]}: cannot read the scene (or its card) to plan on ({exc})") from None
            if cam is not None and depth is not None:
                # within the labeller's widest grasp, as the GQ-CNN was trained
                g = plan_grasp(model, depth, cam, np.random.default_rng(episode), max_width_m=grasps.usable_width_m,
                               mu=grasps.mu)
                if g is not None:
                    centre, axis, width = g.in_world(cam)
                    ends = np.stack([centre[:2] - axis[:2] * width / 2, centre[:2] + axis[:2] * width / 2]) * 1000
                    rr.log("world/plan", rr.LineStrips2D([ends], colors=[_PLAN], radii=1.5,
                                                         labels=[f"plan q={g.quality:.2f}"]), static=True,
                           recording=rec)
                    out.append("world/plan")
        return out

    def series(self) -> list[tuple[str, str]]:
        return [("grasp", "grasp quality"), ("trial", "trial")]
