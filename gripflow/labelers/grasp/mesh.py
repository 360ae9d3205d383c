"""Triangle meshes as arrays: ray casting, surface sampling, watertightness (pure numpy, no spatial index).

A mesh is ``vertices`` (V, 3) in m and ``faces`` (F, 3) vertex indices, wound
counter-clockwise seen from outside, so that face normals point out. The objects
grasped here have a few thousand faces at most: casting every ray against every
face (Möller–Trumbore, compiled in :mod:`.ray_kernel`) is quick and needs no acceleration structure.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

__all__ = ["Mesh", "RayHits", "box_mesh", "cast_rays", "cylinder_mesh", "sample_surface", "sphere_mesh"]


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh: ``vertices`` (V, 3) m, ``faces`` (F, 3) int, outward ``face_normals`` (F, 3)."""

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def triangles(self) -> np.ndarray:
        """(F, 3, 3) the faces' corners."""
        return self.vertices[self.faces]

    @functools.cached_property
    def face_normals(self) -> np.ndarray:
        """(F, 3) outward unit normals, computed once per mesh (read-only)."""
        tri = self.triangles
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        out = n / np.where(length > 0, length, 1.0)
        out.flags.writeable = False
        return out

    @property
    def face_areas(self) -> np.ndarray:
        tri = self.triangles
        return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)

    def is_watertight(self) -> bool:
        """Every edge shared by exactly two faces, in opposite directions (a closed, consistently wound surface)."""
        f = np.asarray(self.faces)
        if len(f) == 0 or (f[:, 0] == f[:, 1]).any() or (f[:, 1] == f[:, 2]).any() or (f[:, 2] == f[:, 0]).any():
            return False  # no faces, or a face with a repeated corner
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]).astype(np.int64)
        edges -= edges.min()
        span = int(edges.max()) + 1
        codes = np.sort(edges[:, 0] * span + edges[:, 1])  # each directed edge (a, b) as one integer
        if (codes[1:] == codes[:-1]).any():  # a directed edge used twice: inconsistent winding or a non-manifold edge
            return False
        # the directed edges are distinct, so every one's reverse is among them when the reversed set is the same set
        return bool(np.array_equal(np.sort(edges[:, 1] * span + edges[:, 0]), codes))

    def volume_m3(self) -> float:
        """Enclosed volume (signed tetrahedra about the origin; positive when outward-wound)."""
        tri = self.triangles
        return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)

    def centre_of_mass(self) -> np.ndarray:
        """(3,) centroid of the solid, uniform density."""
        tri = self.triangles
        vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
        total = vol.sum()
        if abs(total) < 1e-18:
            return self.vertices.mean(axis=0)
        return (vol[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0) / total

    def transformed(self, rotation: np.ndarray, translation_m: np.ndarray) -> "Mesh":
        """The mesh moved by ``x -> R x + t``."""
        return Mesh(self.vertices @ np.asarray(rotation).T + np.asarray(translation_m), self.faces)


@dataclass(frozen=True)
class RayHits:
    """For each ray: distance ``t`` to its first hit (inf if none), the face hit (-1), the hit point."""

    t: np.ndarray  # (R,)
    face: np.ndarray  # (R,)
    point: np.ndarray  # (R, 3)

    @property
    def hit(self) -> np.ndarray:
        return np.isfinite(self.t)


def cast_rays(mesh: Mesh, origins: np.ndarray, directions: np.ndarray) -> RayHits:
    """The first intersection (t > 0) of each ray ``origin + t * direction`` with the mesh.

    Parameters
    ----------
    origins, directions : (R, 3)
        Directions need not be unit; ``t`` is in their units.
    """
    from gripflow.labelers.grasp.ray_kernel import first_hits

    o = np.ascontiguousarray(np.atleast_2d(np.asarray(origins, dtype=np.float64)))
    d = np.ascontiguousarray(np.atleast_2d(np.asarray(directions, dtype=np.float64)))
    tri = mesh.triangles
    if len(tri) == 0:
        return RayHits(np.full(len(o), np.inf), np.full(len(o), -1, dtype=np.int64), np.full((len(o), 3), np.nan))
    v0 = np.ascontiguousarray(tri[:, 0])
    best_t, best_f = first_hits(v0, np.ascontiguousarray(tri[:, 1] - v0), np.ascontiguousarray(tri[:, 2] - v0),
                                o, d, 1e-9, 1e-12)
    point = o + np.where(np.isfinite(best_t), best_t, 0.0)[:, None] * d
    point[~np.isfinite(best_t)] = np.nan
    return RayHits(best_t, best_f, point)


def sample_surface(mesh: Mesh, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points drawn uniformly over the surface (area-weighted), and their faces: (n, 3), (n,)."""
    area = mesh.face_areas
    if area.sum() <= 0:
        raise ValueError("the mesh has no area")
    face = rng.choice(len(area), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    flip = r1 + r2 > 1
    r1, r2 = np.where(flip, 1 - r1, r1), np.where(flip, 1 - r2, r2)
    tri = mesh.triangles[face]
    points = tri[:, 0] + r1[:, None] * (tri[:, 1] - tri[:, 0]) + r2[:, None] * (tri[:, 2] - tri[:, 0])
    return points, face


def box_mesh(extents_m) -> Mesh:
    """A box of ``extents_m`` (x, y, z) centred on the origin, 12 outward-wound triangles."""
    hx, hy, hz = np.asarray(extents_m, dtype=np.float64) / 2
    v = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])
    # corners indexed by bits (x, y, z); each face as two triangles, counter-clockwise seen from outside
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))]
    return Mesh(v, np.array(faces))


def cylinder_mesh(radius_m: float, height_m: float, segments: int = 32) -> Mesh:
    """A closed cylinder about z, centred on the origin, its side in ``segments`` flat facets."""
    a = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius_m * np.cos(a), radius_m * np.sin(a)], 1)
    h = height_m / 2
    v = np.vstack([np.column_stack([ring, np.full(segments, -h)]), np.column_stack([ring, np.full(segments, h)]),
                   [[0, 0, -h], [0, 0, h]]])
    bottom, top = 2 * segments, 2 * segments + 1
    faces = []
    for i in range(segments):
        j = (i + 1) % segments
        faces += [(i, j, segments + j), (i, segments + j, segments + i), (bottom, j, i),
                  (top, segments + i, segments + j)]
    return Mesh(v, np.array(faces))


def sphere_mesh(radius_m: float, subdivisions: int = 2) -> Mesh:
    """An icosphere of ``radius_m`` centred on the origin (20 · 4^subdivisions faces)."""
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
         (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
         (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, dtype=np.float64) / np.linalg.norm(p) for p in v]
    for _ in range(subdivisions):
        cache: dict = {}

        def mid(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        nf = []
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = nf
    return Mesh(radius_m * np.array(verts), np.array(f))
