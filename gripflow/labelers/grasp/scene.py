"""A scene's grasps as Dex-Net datapoints: meshes from the episode's truth, antipodal samples per object, the
jaws' collision check against table and neighbours, the analytic labels, and the depth crop of each grasp.

Pure functions of the scene's truth (``/sim/objects``), its depth frame and the depth camera's
model. Primitive objects are rebuilt from their kind and dimensions, ``random_urdfs`` objects from
their collision mesh (:mod:`.urdf_mesh`); one that cannot be is skipped with its reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripflow.datasets.grasp import schema
from gripflow.datasets.grasp.dexnet import CROP_PX as CROP_WINDOW_PX
from gripflow.datasets.grasp.dexnet import grasp_crop
from gripflow.labelers.grasp.forces import gravity_wrench, max_contact_force
from gripflow.labelers.grasp.mesh import Mesh, box_mesh, cylinder_mesh, sample_surface, sphere_mesh
from gripflow.labelers.grasp.quality import ferrari_canny_l1
from gripflow.labelers.grasp.robust import GraspNoise, robust_ferrari_canny
from gripflow.labelers.grasp.sampling import Gripper, antipodal_grasps, jaw_collision
from gripflow.labelers.grasp.urdf_mesh import load_random_urdf

__all__ = ["SOFT_RADIUS_M", "SceneGrasps", "label_scene", "object_ids", "quaternion_matrix", "scene_meshes"]

#: Dex-Net 2.0's soft-finger contact radius (m).
SOFT_RADIUS_M = 0.005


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
    """One scene's grasps, each row a datapoint: ``rows`` maps the grasp dataset's feature names
    (:mod:`gripflow.datasets.grasp.schema`) to (N, n) arrays; objects skipped and samples rejected, by reason."""

    rows: dict
    skipped: dict  # object index -> reason
    rejected: dict  # sampler reason -> count

    @property
    def count(self) -> int:
        return len(self.rows[schema.HAND_POSE])


def object_ids(sim: dict) -> np.ndarray:
    """(K,) each object's identity: its ``random_urdfs`` number, or :data:`~schema.PRIMITIVE_ID_BASE` + its kind."""
    kind = np.asarray(sim["objects/kind"], np.int64)
    return np.where(kind == 3, np.asarray(sim["objects/urdf"], np.int64), schema.PRIMITIVE_ID_BASE + kind)


def label_scene(sim: dict, depth_mm: np.ndarray, camera, gripper: Gripper, rng: np.random.Generator, *,
                per_scene: int, noise: GraspNoise = GraspNoise(), samples_per_grasp: int = 4,
                soft_radius_m: float = SOFT_RADIUS_M) -> SceneGrasps:
    """Sample up to ``per_scene`` grasps over the scene's objects and label each.

    ``depth_mm`` is the depth frame ((H, W) uint16 mm), ``camera`` the depth camera's model.
    Every grasp gets force closure (it passed the sampler's test), Ferrari–Canny L1, the robust
    Ferrari–Canny, the force optimisation's largest contact force against the object's weight
    (the truth's mass, the mesh's centre of mass; soft fingers resist torsion up to 2/3 μ r f_n,
    a uniform disc of radius ``soft_radius_m``) and ``collision_free``; its crop comes from the depth frame.
    """
    meshes, reasons = scene_meshes(sim)
    skipped = {i: r for i, r in enumerate(reasons) if r}
    usable = [i for i, m in enumerate(meshes) if m is not None and not reasons[i]]
    depth_m = np.asarray(depth_mm, np.float64) / 1000.0
    depth32_m = depth_m.astype(np.float32)  # the crops' source, converted once rather than per grasp
    h, w = depth_m.shape
    ids = object_ids(sim)
    masses = np.asarray(sim["objects/mass_kg"], np.float64)
    # every object's surface (the grasped one's too, where it overhangs): what the jaws must not sweep through
    scene_points = np.vstack([sample_surface(meshes[i], 400, rng)[0] for i in usable]) if usable else np.zeros((0, 3))
    out: dict[str, list] = {k: [] for k in (schema.CROP, schema.HAND_POSE, schema.POSE, schema.CONTACTS,
                                            schema.CLOSURE, schema.FERRARI_CANNY, schema.ROBUST, schema.MAX_FORCE,
                                            schema.COLLISION_FREE, schema.OBJECT, schema.OK)}
    rejected: dict[str, int] = {}
    budget = per_scene
    torsion_m = 2.0 / 3.0 * gripper.mu * soft_radius_m
    for slot, i in enumerate(usable):
        want = int(np.ceil(budget / (len(usable) - slot)))
        mesh = meshes[i]
        grasps, why = antipodal_grasps(mesh, gripper, want * samples_per_grasp, rng)
        for k, v in why.items():
            rejected[k] = rejected.get(k, 0) + v
        com = mesh.centre_of_mass()
        weight = gravity_wrench(float(masses[i]), com, com)
        for g in grasps[:want]:
            uv = camera.project(g.centre_m[None])[0]
            tip = camera.project((g.centre_m + 0.01 * g.axis)[None])[0]
            angle = float(np.arctan2(tip[1] - uv[1], tip[0] - uv[0]))
            depth_here = float(camera.depth_m(g.centre_m[None])[0])
            width_px = g.width_m * camera.fx_px / max(depth_here, 1e-6)
            half = CROP_WINDOW_PX / 2 * np.sqrt(2)  # the rotated window's reach
            out[schema.OK].append([bool(half <= uv[0] <= w - 1 - half and half <= uv[1] <= h - 1 - half)])
            out[schema.CROP].append(grasp_crop(depth32_m, uv, angle).ravel())
            out[schema.HAND_POSE].append([uv[1], uv[0], depth_here, angle, uv[1] - camera.cy_px,
                                          uv[0] - camera.cx_px, width_px])
            out[schema.POSE].append([*g.centre_m, *g.axis, g.width_m])
            out[schema.CONTACTS].append([*g.contacts_m.ravel(), *g.normals.ravel()])
            out[schema.OBJECT].append([i, ids[i]])
            out[schema.COLLISION_FREE].append([jaw_collision(g, gripper, scene_points) == ""])
            out[schema.CLOSURE].append([True])
            out[schema.FERRARI_CANNY].append([ferrari_canny_l1(g.contacts_m, g.normals, gripper.mu, center_m=com,
                                                               soft_radius_m=soft_radius_m)])
            out[schema.ROBUST].append([robust_ferrari_canny(mesh, g, gripper, rng, com_m=com, noise=noise,
                                                            soft_radius_m=soft_radius_m)])
            force = max_contact_force(g.contacts_m, g.normals, gripper.mu, weight, torsion_m=torsion_m, center_m=com)
            out[schema.MAX_FORCE].append([force if np.isfinite(force) else np.nan])
        budget -= min(want, len(grasps))
    widths = {schema.CROP: schema.CROP_PX ** 2, schema.HAND_POSE: 7, schema.POSE: 7, schema.CONTACTS: 12,
              schema.OBJECT: 2}
    rows = {}
    for k, v in out.items():
        dtype = bool if k in (schema.OK, schema.CLOSURE, schema.COLLISION_FREE) else \
            np.int64 if k == schema.OBJECT else np.float32
        rows[k] = np.asarray(v, dtype=dtype).reshape(-1, widths.get(k, 1))
    n = len(rows[schema.HAND_POSE])
    rows[schema.INTRINSICS] = np.tile(np.float32([camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px]), (n, 1))
    # looking down: the camera turned by pi about x, as (w, x, y, z)
    rows[schema.SENSOR_POSE] = np.tile(np.float32([*camera.position_m, 0.0, 1.0, 0.0, 0.0]), (n, 1))
    return SceneGrasps(rows, skipped, rejected)
