"""The grasp task's labeller, as ``gripflow label`` sees it."""

from __future__ import annotations

import numpy as np

from gripflow.datasets.grasp import schema
from gripflow.datasets.grasp.dexnet import POSITIVE_THRESHOLD
from gripflow.labelers.grasp.episode import LABELLER_VERSION, GraspParams, label_episode
from gripflow.labelers.labeller import Labeller
from gripflow.labelers.labels import EpisodeLabels

__all__ = ["GraspLabeller"]


class GraspLabeller(Labeller):
    """Antipodal grasps sampled on each scene, with force closure, (robust) Ferrari–Canny, the force SOCP,
    the jaws' collision check and the Dex-Net crop; one dataset row per grasp."""

    kind = "grasp"
    version = LABELLER_VERSION
    video = schema.VIDEO
    needs_calibration = False
    rows_are_frames = False
    rows_name = "grasps"

    def options(self, card) -> GraspParams:
        return GraspParams.from_card(card)

    def label(self, path, calibration, images=None) -> EpisodeLabels:
        return label_episode(path, images=images)

    def features(self, labelled, camera):
        return schema.grasp_features(camera.height_px, camera.width_px)

    def task_text(self, labels: EpisodeLabels) -> str:
        return f"grasp an object ({labels.card_name})"

    def summarise(self, labelled) -> dict:
        out: dict = {}
        for lab in labelled:
            d = out.setdefault(lab.card_name, {"scenes": 0, "grasps": 0, "positive": 0, "collision_free": 0,
                                               "force_feasible": 0})
            d["scenes"] += 1
            d["grasps"] += lab.frames
            d["positive"] += int((lab.arrays[schema.ROBUST] > POSITIVE_THRESHOLD).sum())
            d["collision_free"] += int(lab.arrays[schema.COLLISION_FREE].sum())
            d["force_feasible"] += int(np.isfinite(lab.arrays[schema.MAX_FORCE]).sum())
        return out

    def describe(self, details: dict) -> list[str]:
        return [f"{card}: {d['grasps']} grasps on {d['scenes']} scenes, {d['positive'] / max(d['grasps'], 1):.0%} "
                f"positive (robust Ferrari–Canny > {POSITIVE_THRESHOLD}), "
                f"{d['collision_free'] / max(d['grasps'], 1):.0%} collision-free, "
                f"{d['force_feasible'] / max(d['grasps'], 1):.0%} hold the object's weight"
                for card, d in details.items()]

    def provenance(self, card) -> dict:
        p = GraspParams.from_card(card)
        g, n = p.gripper, p.noise
        return {"grasp": {"gripper": {"max_width_m": g.max_width_m, "finger_thickness_m": g.finger_thickness_m,
                                      "finger_width_m": g.finger_width_m, "mu": g.mu},
                          "grasps_per_scene": p.per_scene, "positive_threshold": POSITIVE_THRESHOLD,
                          "torque_scaling_per_m": 1000.0, "soft_radius_m": 0.005,
                          "noise": {"grasp_sigma_m": n.grasp_sigma_m, "object_sigma_m": n.object_sigma_m,
                                    "mu_mean": n.mu_mean, "mu_sigma": n.mu_sigma, "samples": n.samples}}}

    def warm_up(self) -> None:
        from gripflow.labelers.grasp.mesh import box_mesh
        from gripflow.labelers.grasp.robust import robust_ferrari_canny
        from gripflow.labelers.grasp.sampling import Gripper, antipodal_grasps

        box = box_mesh([0.03, 0.03, 0.03]).transformed(np.eye(3), np.array([0.0, 0.0, 0.015]))
        rng = np.random.default_rng(0)
        grasps, _ = antipodal_grasps(box, Gripper(), 20, rng)
        for g in grasps[:1]:
            robust_ferrari_canny(box, g, Gripper(), rng, com_m=np.array([0.0, 0.0, 0.015]))

    def kernels_cached(self) -> bool:
        from gripflow.labelers.grasp import ray_kernel, wrench_kernel
        from gripflow.runtime import numba_cached

        return numba_cached((ray_kernel, wrench_kernel))
