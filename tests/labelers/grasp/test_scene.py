"""A collected scene's grasps as Dex-Net datapoints: meshes rebuilt from the truth, crops on the objects."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.collectors.run import collect
from gripflow.datasets import load_card, open_episode
from gripflow.datasets.grasp import schema
from gripflow.datasets.grasp.dexnet import DexNetWriter, read_dexnet
from gripflow.datasets.grasp.export import dexnet_fields
from gripflow.labelers.grasp.robust import GraspNoise
from gripflow.labelers.grasp.sampling import Gripper
from gripflow.labelers.grasp.scene import label_scene, quaternion_matrix, scene_meshes


def test_quaternions_turn_as_pybullet_does():
    np.testing.assert_allclose(quaternion_matrix([0, 0, 0, 1]), np.eye(3))
    s = np.sqrt(0.5)
    np.testing.assert_allclose(quaternion_matrix([0, 0, s, s]) @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # 90 deg about z


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    card = load_card("grasp-primitives", overrides={"grasp_objects.shapes": ["box", "cube30"],
                                                    "grasp_objects.per_scene": [2, 2]})
    out = tmp_path_factory.mktemp("gscene")
    collect(card, out, episodes=1, seed=2)
    with open_episode(out / "episodes" / "episode_000000.mcap") as ep:
        frame = next(iter(ep.frames()))
        return card, ep.header.cameras["depth"], dict(frame.sim), frame.images["depth"].decode()


def test_meshes_rebuilt_from_the_truth_rest_on_the_plate(scene):
    _, _, sim, _ = scene
    meshes, reasons = scene_meshes(sim)
    assert reasons == ["", ""]
    for m in meshes:
        assert m.is_watertight() and m.vertices[:, 2].min() == pytest.approx(0.0, abs=0.002)


def test_a_scenes_grasps_become_datapoints_dexnet_reads(scene, tmp_path):
    card, cam, sim, depth = scene
    g = card.grasps
    gripper = Gripper(max_width_m=g.max_width_m, finger_thickness_m=g.finger_thickness_m,
                      finger_width_m=g.finger_width_m, mu=g.mu)
    res = label_scene(sim, depth, cam, gripper, np.random.default_rng(0), per_scene=12,
                      noise=GraspNoise(samples=5))
    assert 0 < res.count <= 12
    rows = res.rows
    assert set(rows[schema.OBJECT][:, 0]) <= {0, 1}
    f = dexnet_fields({**rows, "episode_index": np.zeros(res.count, np.int64)})
    assert set(f["obj_labels"]) <= {schema.PRIMITIVE_ID_BASE}  # both boxes (the cube is a box)
    assert set(f["pose_labels"]) <= {0, 1}
    # the crop is centred on the object: its middle is nearer than the plate by the grasp's height
    middle = f["depth_ims_tf_table"][:, 14:18, 14:18, 0].mean(axis=(1, 2))
    assert np.all(middle < cam.position_m[2] - 0.004)
    assert np.all(f["ferrari_canny"] > 0) and np.all(f["robust_ferrari_canny"] >= 0)
    assert np.all(f["robust_ferrari_canny"] <= f["ferrari_canny"] * 3)
    w = DexNetWriter(tmp_path / "dn", datapoints_per_file=5)
    w.add(f)
    w.close()
    back = read_dexnet(tmp_path / "dn")
    np.testing.assert_array_equal(back["hand_poses"], f["hand_poses"])


def test_random_urdf_meshes_match_what_the_camera_saw(tmp_path):
    from gripflow.labelers.grasp.urdf_mesh import load_random_urdf

    card = load_card("grasp-random-objects", overrides={"grasp_objects.per_scene": [1, 1]})
    collect(card, tmp_path / "r", episodes=3, seed=4)
    for path in sorted((tmp_path / "r" / "episodes").glob("*.mcap")):
        with open_episode(path) as ep:
            cam = ep.header.cameras["depth"]
            frame = next(iter(ep.frames()))
        sim = dict(frame.sim)
        meshes, reasons = scene_meshes(sim)
        assert reasons == [""] and meshes[0].is_watertight()
        m = meshes[0]
        assert m.vertices[:, 2].min() == pytest.approx(0.0, abs=0.002)  # resting on the plate
        # where the mesh at its pose projects, the camera sees the object, and nothing above the mesh's top
        # (a spike thinner than a pixel may go unseen: the seen top is at least half the mesh's)
        depth = frame.images["depth"].decode().astype(float) / 1000
        px = np.rint(cam.project(m.vertices)).astype(int)
        u0, v0 = px.min(axis=0)
        u1, v1 = px.max(axis=0)
        top_seen = cam.position_m[2] - depth[v0:v1 + 1, u0:u1 + 1].min()
        top = m.vertices[:, 2].max()
        assert 0.5 * top - 0.002 < top_seen < top + 0.003, (top_seen, top)
    small = load_random_urdf(1, 0.5)
    assert np.allclose(small.vertices, load_random_urdf(1, 1.0).vertices * 0.5)
