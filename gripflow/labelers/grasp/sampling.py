"""Antipodal grasp sampling for a parallel-jaw gripper, and the jaws' collision check (pure numpy).

Dex-Net 2.0's sampler: draw a surface point, draw the grasp axis inside the friction
cone about its inward normal, close the jaws along that axis from outside the
object (the first surface hit from either side is where each jaw touches), and
keep the pair when the jaw width fits and the two contacts pass Nguyen's force
closure test. For top-down grasps (the overhead camera's), the axis is laid
horizontal, so that the approach is the table normal.

The collision check models each jaw as a box just outside its contact, descending
from above to the grasp height, its tip ``grip_depth_m`` below the contacts or just
above the table, whichever is higher: anything of the scene (the other objects, the
object itself where it overhangs) inside a jaw's swept footprint above its tip is a
collision, and so is a grasp too low for the pads to reach above the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripflow.datasets.grasp.card import JAW_CLEARANCE_M
from gripflow.labelers.grasp.mesh import Mesh, cast_rays, sample_surface
from gripflow.labelers.grasp.quality import force_closure_two

__all__ = ["Grasp", "Gripper", "antipodal_grasps", "close_jaws", "close_jaws_many", "jaw_collision"]


@dataclass(frozen=True)
class Gripper:
    """A parallel-jaw gripper: opening, finger size (m) and the jaws' friction against objects."""

    max_width_m: float = 0.05
    min_width_m: float = 0.002
    finger_thickness_m: float = 0.006  # along the grasp axis
    finger_width_m: float = 0.012  # across it, horizontally
    grip_depth_m: float = 0.01  # fingertips this far below the grasp centre, or as far as the table lets them
    table_clearance_m: float = 0.002  # the fingertips stop this far above the table
    clearance_m: float = JAW_CLEARANCE_M  # the open jaws stand this far outside the contacts
    mu: float = 0.5

    @property
    def usable_width_m(self) -> float:
        """The widest grasp the sampler keeps (m): the opening less the clearance on either side."""
        return self.max_width_m - 2 * self.clearance_m


@dataclass(frozen=True)
class Grasp:
    """A grasp: jaw 1 at ``contacts_m[0]`` pushing along ``axis``, jaw 2 at ``contacts_m[1]`` pushing back.

    ``normals`` are the surface's inward unit normals at the contacts (2, 3); ``width_m`` is the
    distance between the contacts along the axis; ``centre_m`` their midpoint.
    """

    centre_m: np.ndarray
    axis: np.ndarray
    width_m: float
    contacts_m: np.ndarray
    normals: np.ndarray


def close_jaws(mesh: Mesh, centre_m: np.ndarray, axis: np.ndarray, *, reach_m: float = 1.0) -> Grasp | None:
    """Close two jaws along the line through ``centre_m`` in direction ``axis``: each stops at the first
    surface it meets coming from outside. None when the line misses the object."""
    v = np.asarray(axis, dtype=np.float64)
    v = v / np.linalg.norm(v)
    c = np.asarray(centre_m, dtype=np.float64)
    hits = cast_rays(mesh, np.stack([c - reach_m * v, c + reach_m * v]), np.stack([v, -v]))
    if not hits.hit.all():
        return None
    normals = -mesh.face_normals[hits.face]
    p1, p2 = hits.point
    width = float((p2 - p1) @ v)
    if width <= 0:
        return None
    return Grasp((p1 + p2) / 2, v, width, hits.point, normals)


def close_jaws_many(mesh: Mesh, centres_m: np.ndarray, axes: np.ndarray, *, reach_m: float = 1.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`close_jaws` for many centres (S, 3), along one axis (3,) or one each (S, 3), in one ray cast.

    Returns contacts (S, 2, 3) m, inward normals (S, 2, 3), widths (S,) m and ``hit`` (S,): False where the
    line misses the object (its other values are then meaningless).
    """
    c = np.atleast_2d(np.asarray(centres_m, dtype=np.float64))
    s = len(c)
    v = np.broadcast_to(np.asarray(axes, dtype=np.float64), (s, 3))
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    hits = cast_rays(mesh, np.concatenate([c - reach_m * v, c + reach_m * v]), np.concatenate([v, -v]))
    normals = -mesh.face_normals[np.where(hits.hit, hits.face, 0)]
    contacts = np.nan_to_num(np.stack([hits.point[:s], hits.point[s:]], axis=1))
    normals = np.stack([normals[:s], normals[s:]], axis=1)
    ok = hits.hit[:s] & hits.hit[s:]
    width = np.where(ok, np.einsum("sk,sk->s", contacts[:, 1] - contacts[:, 0], v), 0.0)
    return contacts, normals, width, ok & (width > 0)


def _cone_axes(inward: np.ndarray, mu: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) directions drawn uniformly (by solid angle) inside the friction cone about each inward normal."""
    half = np.arctan(mu)
    cos_a = 1 - rng.random(len(inward)) * (1 - np.cos(half))
    sin_a = np.sqrt(1 - cos_a ** 2)
    phi = rng.random(len(inward)) * 2 * np.pi
    n = inward / np.linalg.norm(inward, axis=1, keepdims=True)
    # tangents as contacts.tangent_basis: the cross with x, or with y where the normal is near x
    helper = np.where((np.abs(n[:, 0]) < 0.9)[:, None], np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return cos_a[:, None] * n + sin_a[:, None] * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2)


def antipodal_grasps(mesh: Mesh, gripper: Gripper, n_samples: int, rng: np.random.Generator, *,
                     top_down: bool = True, min_separation_m: float = 0.003,
                     min_axis_angle_deg: float = 10.0) -> tuple[list[Grasp], dict[str, int]]:
    """Sample force-closure grasps of ``mesh`` (in the world frame, the table at z = 0 below it).

    Returns the grasps (near-duplicates dropped: centres within ``min_separation_m`` and axes
    within ``min_axis_angle_deg``) and how many samples each check rejected, by reason.
    """
    points, faces = sample_surface(mesh, n_samples, rng)
    inward = -mesh.face_normals[faces]
    axes = _cone_axes(inward, gripper.mu, rng)
    rejected = {"vertical surface normal": 0, "missed": 0, "too wide": 0, "too narrow": 0, "no force closure": 0,
                "duplicate": 0}
    kept: list[Grasp] = []
    cos_min = np.cos(np.deg2rad(min_axis_angle_deg))
    # a horizontal axis is inside the friction cone only where the surface is steeper than atan(mu)
    steep = np.abs(inward[:, 2]) < np.sin(np.arctan(gripper.mu))
    if top_down:
        axes = axes * np.array([1.0, 1.0, 0.0])
        flat = ~steep | (np.linalg.norm(axes, axis=1) < 1e-6)
        rejected["vertical surface normal"] = int(flat.sum())
        points, axes = points[~flat], axes[~flat]
    if len(points) == 0:
        return kept, rejected
    contacts, normals, width, hit = close_jaws_many(mesh, points, axes)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    for i in range(len(points)):
        if not hit[i]:
            rejected["missed"] += 1
            continue
        if width[i] > gripper.usable_width_m:
            rejected["too wide"] += 1
            continue
        if width[i] < gripper.min_width_m:
            rejected["too narrow"] += 1
            continue
        p, n = contacts[i], normals[i]
        if not force_closure_two(p[0], n[0], p[1], n[1], gripper.mu):
            rejected["no force closure"] += 1
            continue
        centre = (p[0] + p[1]) / 2
        if any(np.linalg.norm(k.centre_m - centre) < min_separation_m and abs(k.axis @ axes[i]) > cos_min
               for k in kept):
            rejected["duplicate"] += 1
            continue
        kept.append(Grasp(centre, axes[i], float(width[i]), p, n))
    return kept, rejected


def _jaw_footprints(grasp: Grasp, gripper: Gripper) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Each jaw as (centre (2,), unit axis (2,), half extents (2,)) in the horizontal plane."""
    v = grasp.axis[:2] / np.linalg.norm(grasp.axis[:2])
    half = np.array([gripper.finger_thickness_m / 2, gripper.finger_width_m / 2])
    out = []
    for contact, sign in ((grasp.contacts_m[0], -1.0), (grasp.contacts_m[1], 1.0)):
        centre = contact[:2] + sign * v * (gripper.clearance_m + gripper.finger_thickness_m / 2)
        out.append((centre, v, half))
    return out


def jaw_collision(grasp: Grasp, gripper: Gripper, obstacle_points_m: np.ndarray, *, table_z_m: float = 0.0) -> str:
    """Why the open jaws, descending from above to the grasp, would hit something; "" when they would not.

    ``obstacle_points_m`` (P, 3) samples every surface in the scene (the grasped object's included).
    Top-down grasps only (a horizontal axis).
    """
    lowest = table_z_m + gripper.table_clearance_m
    if grasp.centre_m[2] < lowest + gripper.table_clearance_m:  # the pads would have to touch the table
        return "jaws hit the table"
    tip_z = max(grasp.centre_m[2] - gripper.grip_depth_m, lowest)
    pts = np.asarray(obstacle_points_m, dtype=np.float64)
    pts = pts[pts[:, 2] > tip_z]
    if len(pts) == 0:
        return ""
    for centre, v, half in _jaw_footprints(grasp, gripper):
        w = np.array([-v[1], v[0]])
        rel = pts[:, :2] - centre
        inside = (np.abs(rel @ v) <= half[0]) & (np.abs(rel @ w) <= half[1])
        if inside.any():
            return "jaws hit an object"
    return ""
