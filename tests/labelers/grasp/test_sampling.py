"""Meshes, ray casting, antipodal sampling, the jaws' collision check and the robust metric, on primitives
whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.labelers.grasp.mesh import Mesh, box_mesh, cast_rays, cylinder_mesh, sample_surface, sphere_mesh
from gripflow.labelers.grasp.robust import GraspNoise, robust_ferrari_canny
from gripflow.labelers.grasp.sampling import Gripper, antipodal_grasps, close_jaws, jaw_collision


@pytest.mark.parametrize("mesh, volume", [
    (box_mesh((0.03, 0.02, 0.01)), 0.03 * 0.02 * 0.01),
    (cylinder_mesh(0.015, 0.04, 64), 64 / 2 * np.sin(2 * np.pi / 64) * 0.015 ** 2 * 0.04),  # the inscribed prism
    (sphere_mesh(0.02, 3), None),
])
def test_primitives_are_closed_and_wound_outwards(mesh, volume):
    assert mesh.is_watertight()
    centroids = mesh.triangles.mean(axis=1)
    assert (np.einsum("ij,ij->i", centroids, mesh.face_normals) > 0).all()
    if volume is not None:
        assert mesh.volume_m3() == pytest.approx(volume, rel=1e-9)
    else:
        assert mesh.volume_m3() == pytest.approx(4 / 3 * np.pi * 0.02 ** 3, rel=0.03)
    np.testing.assert_allclose(mesh.centre_of_mass(), 0, atol=1e-12)


def test_a_mesh_with_a_hole_or_a_flipped_face_is_not_watertight():
    box = box_mesh((0.02, 0.02, 0.02))
    assert not Mesh(box.vertices, box.faces[1:]).is_watertight()
    flipped = box.faces.copy()
    flipped[0] = flipped[0][::-1]
    assert not Mesh(box.vertices, flipped).is_watertight()
    assert not Mesh(box.vertices, np.vstack([box.faces, box.faces[:1]])).is_watertight()  # a face twice
    # the verdict is the surface's, whatever the vertex numbers (here shifted by -7 and by 2**40)
    assert Mesh(box.vertices, box.faces - 7).is_watertight() and Mesh(box.vertices, box.faces + 2 ** 40).is_watertight()


def test_rays_hit_the_first_face_in_front_of_them():
    box = box_mesh((0.04, 0.02, 0.02))
    hits = cast_rays(box, [[-1, 0, 0], [1, 0.005, 0.003], [0, 0, 0], [-1, 0.5, 0]],
                     [[1, 0, 0], [-1, 0, 0], [0, 0, 1], [1, 0, 0]])
    np.testing.assert_allclose(hits.t[:3], [0.98, 0.98, 0.01])
    np.testing.assert_allclose(hits.point[1], [0.02, 0.005, 0.003])
    assert not hits.hit[3] and hits.face[3] == -1 and np.isnan(hits.point[3]).all()
    np.testing.assert_allclose(box.face_normals[hits.face[0]], [-1, 0, 0])


def test_surface_samples_lie_on_the_surface_area_weighted():
    box = box_mesh((0.04, 0.02, 0.01))
    pts, faces = sample_surface(box, 4000, np.random.default_rng(0))
    on_face = np.isclose(np.abs(pts), [0.02, 0.01, 0.005]).any(axis=1)
    assert on_face.all()
    share_x = np.isclose(np.abs(pts[:, 0]), 0.02).mean()  # the x faces: 2*0.02*0.01 of 2*(8+4+2)e-4 m2
    assert share_x == pytest.approx(2 / 14, abs=0.03)


def test_closing_the_jaws_on_a_box_finds_its_faces():
    box = box_mesh((0.03, 0.05, 0.02)).transformed(np.eye(3), [0, 0, 0.01])
    g = close_jaws(box, [0.004, 0.001, 0.012], [1, 0, 0])
    np.testing.assert_allclose(g.contacts_m, [[-0.015, 0.001, 0.012], [0.015, 0.001, 0.012]], atol=1e-12)
    np.testing.assert_allclose(g.normals, [[1, 0, 0], [-1, 0, 0]], atol=1e-12)
    assert g.width_m == pytest.approx(0.03)
    assert close_jaws(box, [0, 0.2, 0.01], [1, 0, 0]) is None


def test_antipodal_grasps_of_a_box_squeeze_opposite_faces_within_the_opening():
    box = box_mesh((0.03, 0.06, 0.02)).transformed(np.eye(3), [0, 0, 0.01])
    gripper = Gripper(max_width_m=0.05)
    grasps, rejected = antipodal_grasps(box, gripper, 400, np.random.default_rng(1))
    assert len(grasps) >= 10
    assert gripper.usable_width_m == pytest.approx(0.046)  # the opening less 2 mm of clearance either side
    for g in grasps:  # the 60 mm side does not fit: every grasp is across x (30 mm)
        assert abs(g.axis[0]) > 0.89 and g.width_m <= gripper.usable_width_m and abs(g.axis[2]) < 1e-12
        assert g.width_m == pytest.approx(0.03 / abs(g.axis[0]), rel=1e-9)
    assert rejected["too wide"] > 0 and rejected["vertical surface normal"] > 0


def test_the_jaws_collide_with_the_table_and_with_neighbours():
    box = box_mesh((0.03, 0.03, 0.03)).transformed(np.eye(3), [0, 0, 0.015])
    gripper = Gripper()
    high = close_jaws(box, [0, 0, 0.02], [1, 0, 0])
    low = close_jaws(box, [0, 0, 0.003], [1, 0, 0])
    own, _ = sample_surface(box, 500, np.random.default_rng(0))
    assert jaw_collision(high, gripper, own) == ""
    assert jaw_collision(low, gripper, own) == "jaws hit the table"
    near_table = close_jaws(box, [0, 0, 0.006], [1, 0, 0])  # the tips stop above the table, short of 1 cm
    assert jaw_collision(near_table, gripper, own) == ""
    neighbour = box_mesh((0.01, 0.03, 0.03)).transformed(np.eye(3), [0.015 + 0.005, 0, 0.015])
    theirs, _ = sample_surface(neighbour, 500, np.random.default_rng(1))
    assert jaw_collision(high, gripper, np.vstack([own, theirs])) == "jaws hit an object"
    across = close_jaws(box, [0, 0, 0.02], [0, 1, 0])  # turned 90 degrees, the jaws miss it
    assert jaw_collision(across, gripper, np.vstack([own, theirs])) == ""


def test_robust_ferrari_canny_prefers_the_centre_of_a_face_to_its_edge():
    box = box_mesh((0.03, 0.03, 0.03)).transformed(np.eye(3), [0, 0, 0.015])
    com = box.centre_of_mass()
    gripper = Gripper()
    centre = close_jaws(box, [0, 0, 0.015], [1, 0, 0])
    edge = close_jaws(box, [0, 0.0135, 0.015], [1, 0, 0])
    rng = np.random.default_rng(3)
    q_centre = robust_ferrari_canny(box, centre, gripper, rng, com_m=com)
    q_edge = robust_ferrari_canny(box, edge, gripper, rng, com_m=com)
    assert q_centre > q_edge > 0
    # without noise the same grasp gives its plain quality every draw
    exact = GraspNoise(grasp_sigma_m=0, object_sigma_m=0, mu_sigma=0)
    a = robust_ferrari_canny(box, centre, gripper, np.random.default_rng(0), com_m=com, noise=exact)
    b = robust_ferrari_canny(box, centre, gripper, np.random.default_rng(9), com_m=com, noise=exact)
    assert a == pytest.approx(b) and a > q_centre * 0.9


def test_an_empty_or_degenerate_mesh_is_handled():
    empty = Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    assert not cast_rays(empty, [[0, 0, 0]], [[1, 0, 0]]).hit.any() and not empty.is_watertight()
    assert not Mesh(np.eye(3), np.array([[0, 0, 1], [0, 1, 0]])).is_watertight()


def test_the_cards_widest_grasp_is_the_labellers():
    # the planner is bounded by the card's usable width (the viewer has no labeller to ask): the two must agree
    from gripflow.datasets import load_card
    from gripflow.labelers.grasp.episode import GraspParams

    card = load_card("grasp-random-objects", overrides={"grasps.max_width_m": 0.07})
    assert GraspParams.from_card(card).gripper.usable_width_m == card.grasps.usable_width_m == pytest.approx(0.066)
