"""The push task's labeller, as ``gripflow label`` sees it."""

from __future__ import annotations

import numpy as np

from gripflow.datasets.push import schema
from gripflow.datasets.push.contact import block_size_m
from gripflow.datasets.side_files import normaliser_entry
from gripflow.labelers.labeller import Labeller
from gripflow.labelers.labels import EpisodeLabels, Normaliser
from gripflow.labelers.push.episode import LABELLER_VERSION, PushParams, label_episode

__all__ = ["PushLabeller"]

THETA_UNOBSERVABLE = "unobservable: the footprint is a disc, the same at every turn (written as NaN)"


class PushLabeller(Labeller):
    """The pushed object's pose, contact, pushes and analytic prediction, flagged with a reason where in doubt."""

    kind = "push"
    version = LABELLER_VERSION
    video = schema.VIDEO
    needs_calibration = True

    def options(self, card) -> PushParams:
        return PushParams.from_card(card)

    def label(self, path, calibration, images=None) -> EpisodeLabels:
        return label_episode(path, calibration, images=images)

    def features(self, labelled, camera):
        n_corners = labelled[0].arrays[schema.FOOTPRINT_PX].shape[1] // 2
        with_sim = all(schema.SIM_POSE in lab.arrays for lab in labelled)
        return schema.push_features(n_corners, camera.height_px, camera.width_px, with_sim=with_sim)

    def task_text(self, labels: EpisodeLabels) -> str:
        return f"push the object ({labels.card_name})"

    def summarise(self, labelled) -> dict:
        out: dict = {"pushes": {}, "theta": {}, "fit_rms_mm": {}}
        for lab in labelled:
            card = lab.card_name
            index = lab.arrays[schema.PUSH_INDEX].ravel()
            out["pushes"][card] = out["pushes"].get(card, 0) + int(index.max() + 1 if len(index) else 0)
            pose = lab.arrays[schema.POSE]
            ok = lab.arrays[schema.OK].ravel()
            if ok.any() and np.isnan(pose[ok, 2]).all():
                out["theta"][card] = THETA_UNOBSERVABLE
            out["fit_rms_mm"].setdefault(card, []).extend(lab.arrays[schema.FIT_RMS].ravel()[ok].tolist())
        out["fit_rms_mm"] = {k: float(np.mean(v)) for k, v in out["fit_rms_mm"].items() if v}
        return out

    def describe(self, details: dict) -> list[str]:
        lines = [f"{card}: {n} pushes, outline fit {details['fit_rms_mm'].get(card, float('nan')):.2f} mm RMS"
                 for card, n in details.get("pushes", {}).items()]
        lines += [f"{card}: theta {why}" for card, why in details.get("theta", {}).items()]
        return lines

    def provenance(self, card) -> dict:
        norm = Normaliser.from_card(card)
        params = PushParams.from_card(card)
        return normaliser_entry(norm.x_m, norm.y_m) | {"push": {
            "footprint_m": [list(p) for p in params.footprint_m], "disc_radius_m": params.disc_radius_m,
            "symmetry_order": params.order, "limit_surface_c_m": params.c_m, "com_nominal_m": list(params.com_m),
            "mu_pusher_nominal": params.mu_pusher, "mu_ground_nominal": card.push_object.mu_ground,
            "mass_kg": card.push_object.mass_kg, "pressure": card.push_object.pressure, "fps": card.fps,
            "height_m": card.push_object.height_m,
            # the block the cell collides, not the fingers as drawn: what the models roll out against
            "pusher_m": dict(zip(("length", "width"), block_size_m(card.gripper)))}}
