"""A scene's grasps as Dex-Net datapoints: meshes from the episode's truth, antipodal samples per object, the
jaws' collision check against table and neighbours, the analytic labels, and the depth crop of each grasp.

Pure functions of the scene's truth (``/sim/objects``), its depth frame and the depth camera's
model. Primitive objects are rebuilt from their kind and dimensions, ``random_urdfs`` objects from
their collision mesh (:mod:`.urdf_mesh`); one that cannot be is skipped with its reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripflow.datasets.grasp.dexnet import grasp_crop
from gripflow.labelers.grasp.mesh import Mesh, box_mesh, cylinder_mesh, sample_surface, sphere_mesh
from gripflow.labelers.grasp.quality import ferrari_canny_l1
from gripflow.labelers.grasp.robust import GraspNoise, robust_ferrari_canny
from gripflow.labelers.grasp.sampling import Gripper, antipodal_grasps, jaw_collision
from gripflow.labelers.grasp.urdf_mesh import load_random_urdf

__all__ = ["SceneGrasps", "label_scene", "quaternion_matrix", "scene_meshes"]


def quaternion_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion (x, y, z, w), PyBullet's order."""
    x, y, z, w = np.asarray(q_xyzw, dtype=np.float64) / np.linalg.norm(q_xyzw)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def scene_meshes(sim: dict) -> tuple[list[Mesh | None], list[str]]:
    """Each object's mesh in the world (None where it cannot be rebuilt) and why not ("" where it can)."""
    meshes, reasons = [], []
    for pose, kind, dims, urdf in zip(sim["objects/pose_m"], sim["objects/kind"], sim["objects/dims_m"],
                                      sim["objects/urdf"]):
        if kind == 0:
            local = box_mesh(dims)
        elif kind == 1:
            local = cylinder_mesh(dims[0], dims[1], 32)
        elif kind == 2:
            local = sphere_mesh(dims[0], 2)
        else:
            try:
                local = load_random_urdf(int(urdf), float(dims[0]))
            except (OSError, ValueError) as exc:
                meshes.append(None)
                reasons.append(f"random_urdfs/{int(urdf):03d}: cannot read its mesh ({exc})")
                continue
        meshes.append(local.transformed(quaternion_matrix(pose[3:]), pose[:3]))
        reasons.append("" if local.is_watertight() else "mesh not watertight")
    return meshes, reasons


@dataclass(frozen=True)
class SceneGrasps:
    """One scene's datapoints, each row a grasp: Dex-Net's fields (see :mod:`gripflow.datasets.grasp.dexnet`)."""

    fields: dict
    skipped: dict  # object index -> reason
    rejected: dict  # sampler reason -> count

    @property
    def count(self) -> int:
        return len(self.fields["hand_poses"])


def label_scene(sim: dict, depth_mm: np.ndarray, camera, gripper: Gripper, rng: np.random.Generator, *,
                per_scene: int, noise: GraspNoise = GraspNoise(), samples_per_grasp: int = 4,
                image_label: int = 0, pose_label: int = 0) -> SceneGrasps:
    """Sample up to ``per_scene`` grasps over the scene's objects and label each.

    ``depth_mm`` is the depth frame ((H, W) uint16 mm), ``camera`` the depth camera's model.
    Every grasp gets force closure (it passed the sampler's test: 1), Ferrari–Canny L1, the robust
    Ferrari–Canny and ``collision_free``; its crop comes from the depth frame.
    """
    meshes, reasons = scene_meshes(sim)
    skipped = {i: r for i, r in enumerate(reasons) if r}
    usable = [i for i, m in enumerate(meshes) if m is not None and not reasons[i]]
    depth_m = np.asarray(depth_mm, np.float64) / 1000.0
    # every object's surface (the grasped one's too, where it overhangs): what the jaws must not sweep through
    scene_points = np.vstack([sample_surface(meshes[i], 400, rng)[0] for i in usable]) if usable else np.zeros((0, 3))
    rows: dict[str, list] = {k: [] for k in ("depth_ims_tf_table", "hand_poses", "camera_intrs", "camera_poses",
                                             "obj_labels", "pose_labels", "image_labels", "collision_free",
                                             "robust_ferrari_canny", "ferrari_canny", "force_closure")}
    rejected: dict[str, int] = {}
    budget = per_scene
    intr = [camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px]
    cam_pose = [*camera.position_m, 0.0, 1.0, 0.0, 0.0]  # looking down: turned by pi about x (w, x, y, z)
    for slot, i in enumerate(usable):
        want = int(np.ceil(budget / (len(usable) - slot)))
        mesh = meshes[i]
        grasps, why = antipodal_grasps(mesh, gripper, want * samples_per_grasp, rng)
        for k, v in why.items():
            rejected[k] = rejected.get(k, 0) + v
        com = mesh.centre_of_mass()
        for g in grasps[:want]:
            uv = camera.project(g.centre_m[None])[0]
            tip = camera.project((g.centre_m + 0.01 * g.axis)[None])[0]
            angle = float(np.arctan2(tip[1] - uv[1], tip[0] - uv[0]))
            width_px = g.width_m * camera.fx_px / max(camera.depth_m(g.centre_m[None])[0], 1e-6)
            depth_here = float(camera.depth_m(g.centre_m[None])[0])
            rows["depth_ims_tf_table"].append(grasp_crop(depth_m, uv, angle)[..., None])
            rows["hand_poses"].append([uv[1], uv[0], depth_here, angle, uv[1] - camera.cy_px, uv[0] - camera.cx_px,
                                       width_px])
            rows["camera_intrs"].append(intr)
            rows["camera_poses"].append(cam_pose)
            rows["obj_labels"].append(i)
            rows["pose_labels"].append(pose_label)
            rows["image_labels"].append(image_label)
            rows["collision_free"].append(int(jaw_collision(g, gripper, scene_points) == ""))
            rows["force_closure"].append(1.0)
            rows["ferrari_canny"].append(ferrari_canny_l1(g.contacts_m, g.normals, gripper.mu, center_m=com))
            rows["robust_ferrari_canny"].append(robust_ferrari_canny(mesh, g, gripper, rng, com_m=com, noise=noise))
        budget -= min(want, len(grasps))
    dtypes = {"obj_labels": np.uint32, "pose_labels": np.uint32, "image_labels": np.uint32, "collision_free": np.uint8}
    fields = {k: np.asarray(v, dtype=dtypes.get(k, np.float32)) for k, v in rows.items()}
    fields["depth_ims_tf_table"] = fields["depth_ims_tf_table"].reshape(-1, 32, 32, 1)
    fields["hand_poses"] = fields["hand_poses"].reshape(-1, 7)
    fields["camera_intrs"] = fields["camera_intrs"].reshape(-1, 4)
    fields["camera_poses"] = fields["camera_poses"].reshape(-1, 7)
    return SceneGrasps(fields, skipped, rejected)
