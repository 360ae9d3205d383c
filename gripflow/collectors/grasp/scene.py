"""A grasp scene in PyBullet: objects dropped onto the plate until they rest, and the overhead depth camera.

Objects are primitives (boxes, cylinders, spheres, the 30 mm cube) built from their
dimensions, or pybullet_data's ``random_urdfs`` meshes, scaled. Each is dropped from
above the plate at a random place and turn, one above the other, and the world is
stepped until every object rests (its stable pose) or the card's step budget runs out.

The depth camera renders through PyBullet's TinyRenderer with a projection built from
the camera model's intrinsics, so that depth pixel (u, v) is where
:meth:`~gripflow.datasets.camera.CameraModel.project` puts a point; depth is along
the optical axis, as a depth camera measures it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripflow.collectors.cell import OBJECT, SOLID, build_plate, build_walls, connect, pybullet as p
from gripflow.datasets.camera import CameraModel
from gripflow.datasets.grasp.objects import urdf_path

__all__ = ["GraspScene", "SceneObject", "draw_objects", "gl_projection", "gl_view", "render_depth_m"]

NEAR_M, FAR_M = 0.05, 3.0


@dataclass(frozen=True)
class SceneObject:
    """One object as drawn: ``kind`` (a :data:`KINDS` name), ``dims_m`` (box extents; cylinder radius,
    height; sphere radius; a URDF's scale in the first slot), ``urdf`` index (-1 for primitives),
    mass and friction."""

    kind: str
    dims_m: tuple[float, float, float]
    urdf: int
    mass_kg: float
    mu: float


def gl_view(camera: CameraModel) -> list[float]:
    """The camera's pose as PyBullet's (OpenGL, column-major) view matrix: x right, y up, looking along -z."""
    r_cw = camera.R.T  # camera from world
    flip = np.diag([1.0, -1.0, -1.0])
    m = np.eye(4)
    m[:3, :3] = flip @ r_cw
    m[:3, 3] = -flip @ r_cw @ np.asarray(camera.position_m)
    return m.T.reshape(-1).tolist()


def gl_projection(camera: CameraModel, near_m: float = NEAR_M, far_m: float = FAR_M) -> list[float]:
    """An OpenGL projection from the pinhole intrinsics (pixel centres at integer u, v; no distortion)."""
    w, h = camera.width_px, camera.height_px
    m = np.zeros((4, 4))
    m[0, 0] = 2 * camera.fx_px / w
    m[0, 2] = 1 - 2 * (camera.cx_px + 0.5) / w
    m[1, 1] = 2 * camera.fy_px / h
    m[1, 2] = 2 * (camera.cy_px + 0.5) / h - 1
    m[2, 2] = -(far_m + near_m) / (far_m - near_m)
    m[2, 3] = -2 * far_m * near_m / (far_m - near_m)
    m[3, 2] = -1
    return m.T.reshape(-1).tolist()


def render_depth_m(cid: int, camera: CameraModel, gl=None) -> tuple[np.ndarray, np.ndarray]:
    """(depth (H, W) m along the optical axis, NaN where nothing is seen; body id per pixel, -1 for none).

    ``gl`` is ``(gl_view(camera), gl_projection(camera))`` where the caller keeps them (a camera that never moves).
    """
    w, h = camera.width_px, camera.height_px
    view, projection = gl if gl is not None else (gl_view(camera), gl_projection(camera))
    img = p.getCameraImage(w, h, view, projection, renderer=p.ER_TINY_RENDERER, physicsClientId=cid)
    z = np.reshape(np.asarray(img[3], np.float64), (h, w))
    seg = np.reshape(np.asarray(img[4], np.int64), (h, w))
    depth = FAR_M * NEAR_M / (FAR_M - (FAR_M - NEAR_M) * z)
    depth[(seg < 0) | (z >= 1.0)] = np.nan
    return depth, np.where(seg < 0, -1, seg & 0xFFFFFF)


class GraspScene:
    """One scene's physics: the plate and walls, the objects dropped and settled.

    Parameters
    ----------
    card : Card
        A grasp card.
    objects : list of SceneObject
    rng : numpy.random.Generator
        Draws where and how each object is dropped.
    poses : (K, 7) array, optional
        Each object's recorded resting pose (position, quaternion x, y, z, w as :meth:`poses` gives
        them): the objects are placed there instead of dropped (a physical trial replays a scene).
    """

    def __init__(self, card, objects: list[SceneObject], rng: np.random.Generator | None = None,
                 poses: np.ndarray | None = None):
        self.card = card
        self.cid = connect(card.sim)
        p.setGravity(0, 0, -9.81, physicsClientId=self.cid)
        self.plate = build_plate(self.cid, card.workspace)
        self.walls = build_walls(self.cid, card.workspace)
        self.objects = objects
        if poses is None and rng is None:
            raise ValueError("a scene is either dropped (rng) or placed (poses)")
        self.bodies = [self._drop(o, k, rng, None if poses is None else poses[k]) for k, o in enumerate(objects)]

    def _drop(self, obj: SceneObject, k: int, rng: np.random.Generator | None, pose: np.ndarray | None) -> int:
        cid, g = self.cid, self.card.grasp_objects
        if pose is None:
            (x0, x1), (y0, y1) = self.card.workspace.enclosure_x_m, self.card.workspace.enclosure_y_m
            m = self.card.workspace.margin_m + 0.01
            pos = [float(rng.uniform(x0 + m, x1 - m)), float(rng.uniform(y0 + m, y1 - m)),
                   g.drop_height_m * (k + 1)]
            q = rng.normal(size=4)
            orn = (q / np.linalg.norm(q)).tolist()
        else:
            pos, orn = [float(v) for v in pose[:3]], [float(v) for v in pose[3:]]
        if obj.kind == "urdf":
            body = p.loadURDF(urdf_path(obj.urdf), pos, orn, globalScaling=obj.dims_m[0], physicsClientId=cid)
        else:
            if obj.kind in ("box", "cube30"):
                shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[d / 2 for d in obj.dims_m], physicsClientId=cid)
            elif obj.kind == "cylinder":
                shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=obj.dims_m[0], height=obj.dims_m[1],
                                               physicsClientId=cid)
            else:
                shape = p.createCollisionShape(p.GEOM_SPHERE, radius=obj.dims_m[0], physicsClientId=cid)
            body = p.createMultiBody(obj.mass_kg, shape, basePosition=pos, baseOrientation=orn, physicsClientId=cid)
        p.changeDynamics(body, -1, mass=obj.mass_kg, lateralFriction=obj.mu, rollingFriction=0.0005,
                         spinningFriction=0.0005, physicsClientId=cid)
        p.setCollisionFilterGroupMask(body, -1, OBJECT, SOLID | OBJECT, physicsClientId=cid)
        if pose is not None:  # the recorded pose is the base's inertial frame, as getBasePositionAndOrientation's
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=cid)
        return body

    def settle(self) -> tuple[int, bool]:
        """Step until every object rests (checked every 10 steps) or the budget runs out: (steps, at rest).

        Rest is judged by how far each object moved over the last 10 steps (its base by the card's
        ``rest_speed_m_s``, its turn by that speed over 2 cm), not by the velocity the solver reports:
        a body resting on a sharp mesh edge can report a spin it never makes.
        """
        g = self.card.grasp_objects
        dt = p.getPhysicsEngineParameters(physicsClientId=self.cid)["fixedTimeStep"]
        last = self.poses()
        for step in range(1, g.settle_steps + 1):
            p.stepSimulation(physicsClientId=self.cid)
            if step % 10 == 0:
                now = self.poses()
                if self._still(last, now, 10 * dt):
                    return step, True
                last = now
        return g.settle_steps, False

    def _still(self, before: np.ndarray, after: np.ndarray, seconds: float) -> bool:
        speed = self.card.grasp_objects.rest_speed_m_s
        moved = np.linalg.norm(after[:, :3] - before[:, :3], axis=1)
        dots = np.clip(np.abs(np.einsum("ij,ij->i", after[:, 3:], before[:, 3:])), 0.0, 1.0)
        turned = 2 * np.arccos(dots)  # rad
        return bool(np.all(moved / seconds <= speed) and np.all(turned * 0.02 / seconds <= speed))

    def poses(self) -> np.ndarray:
        """(K, 7) each object's base position (m) and orientation quaternion (x, y, z, w)."""
        out = []
        for b in self.bodies:
            pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=self.cid)
            out.append([*pos, *orn])
        return np.asarray(out, np.float64).reshape(-1, 7)

    def footprints_px(self, camera: CameraModel) -> list[np.ndarray]:
        """Each object's outline in ``camera``'s image: the convex hull of its bounding box's projected corners."""
        import cv2

        out = []
        for b in self.bodies:
            lo, hi = p.getAABB(b, physicsClientId=self.cid)
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            px = camera.project(corners).astype(np.float32)
            out.append(cv2.convexHull(px).reshape(-1, 2).astype(np.float64))
        return out

    def close(self) -> None:
        if self.cid is not None:
            p.disconnect(physicsClientId=self.cid)
            self.cid = None


def draw_objects(card, rng: np.random.Generator) -> list[SceneObject]:
    """The scene's objects as the card's ``[grasp_objects]`` draws them."""
    g = card.grasp_objects
    n = int(rng.integers(g.per_scene[0], g.per_scene[1] + 1))
    out = []
    for _ in range(n):
        mass = float(rng.uniform(*g.mass_kg))
        mu = float(rng.uniform(*g.mu))
        if g.source == "random_urdfs":
            pool = [i for i in range(1000) if g.split == "all" or (i % 10 == 0) == (g.split == "test")]
            out.append(SceneObject("urdf", (float(rng.uniform(*g.scale)), 0.0, 0.0), int(rng.choice(pool)), mass, mu))
            continue
        kind = str(rng.choice(list(g.shapes)))
        a, b, c = (float(v) for v in rng.uniform(*g.size_m, 3))
        dims = {"box": (a, b, c), "cube30": (0.03, 0.03, 0.03), "cylinder": (a / 2, b, 0.0),
                "sphere": (a / 2, 0.0, 0.0)}[kind]
        out.append(SceneObject(kind, dims, -1, mass, mu))
    return out

