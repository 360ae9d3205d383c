"""`gripflow label` on a grasp collection, `gripflow export dexnet`, and the tensors read back with numpy alone
(and the dataset through the real lerobot 0.6.1)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from gripflow.cli import main
from gripflow.datasets import load_card
from gripflow.datasets.grasp import schema
from gripflow.datasets.grasp.dexnet import POSITIVE_THRESHOLD
from gripflow.collectors.run import collect

ROOT = Path(__file__).resolve().parents[3]
LEROBOT_PY = ROOT / ".venv-lerobot" / "bin" / "python"


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("grasp-label")
    card = load_card("grasp-primitives", overrides={"grasps.per_scene": 12})
    collect(card, tmp / "col", episodes=3, seed=5)
    assert main(["label", str(tmp / "col"), "--out", str(tmp / "ds"), "--workers", "1", "--quiet"]) == 0
    assert main(["export", "dexnet", str(tmp / "ds"), "--out", str(tmp / "dn"), "--quiet"]) == 0
    return tmp


def _table(root: Path):
    return pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")


def test_one_row_per_grasp_with_its_labels(labelled):
    info = json.loads((labelled / "ds" / "meta" / "info.json").read_text())
    t = _table(labelled / "ds")
    n = t.num_rows
    assert info["total_episodes"] == 3 and info["total_frames"] == n and 3 < n <= 36
    for key in schema.REQUIRED + (schema.MAX_FORCE, schema.CONTACTS, schema.OK, schema.VIDEO):
        assert key in info["features"], key
    prov = json.loads((labelled / "ds" / "meta" / "gripflow.json").read_text())
    assert prov["task"] == "grasp" and prov["grasp"]["positive_threshold"] == POSITIVE_THRESHOLD
    pose = np.asarray(t[schema.POSE].to_pylist())
    contacts = np.asarray(t[schema.CONTACTS].to_pylist())
    # the grasp centre is the contacts' midpoint, the axis from jaw 1 to jaw 2, the width their distance
    p1, p2 = contacts[:, 0:3], contacts[:, 3:6]
    np.testing.assert_allclose(pose[:, :3], (p1 + p2) / 2, atol=1e-6)
    np.testing.assert_allclose(np.einsum("ij,ij->i", p2 - p1, pose[:, 3:6]), pose[:, 6], atol=1e-6)
    assert np.all(np.abs(pose[:, 5]) < 1e-6)  # top-down: a horizontal axis
    robust = np.asarray(t[schema.ROBUST].to_pylist()).ravel()
    plain = np.asarray(t[schema.FERRARI_CANNY].to_pylist()).ravel()
    assert np.all(plain > 0) and np.all(robust >= 0) and 0 < (robust > POSITIVE_THRESHOLD).sum() < n
    force = np.asarray(t[schema.MAX_FORCE].to_pylist()).ravel()
    assert np.all(np.isnan(force) | (force > 0))
    # the video has a frame per row: the scene's base image repeated
    eps = pq.read_table(labelled / "ds" / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert sum(e["length"] for e in eps) == n


def test_dexnet_tensors_read_back_with_numpy_alone(labelled):
    dn = labelled / "dn"
    cfg = json.loads((dn / "config.json").read_text())
    assert cfg["datapoints_per_file"] == 1000
    arrays = {}
    for name in cfg["fields"]:
        with np.load(dn / "tensors" / f"{name}_00000.npz") as f:
            arrays[name] = f["arr_0"]
    n = _table(labelled / "ds").num_rows
    shapes = {"depth_ims_tf_table": ((n, 32, 32, 1), np.float32), "hand_poses": ((n, 7), np.float32),
              "camera_intrs": ((n, 4), np.float32), "camera_poses": ((n, 7), np.float32),
              "obj_labels": ((n,), np.uint32), "pose_labels": ((n,), np.uint32), "image_labels": ((n,), np.uint32),
              "collision_free": ((n,), np.uint8), "robust_ferrari_canny": ((n,), np.float32),
              "ferrari_canny": ((n,), np.float32), "force_closure": ((n,), np.float32)}
    for name, (shape, dtype) in shapes.items():
        assert arrays[name].shape == shape and arrays[name].dtype == dtype, name
    # crop alignment: the grasp centre is the crop's centre, nearer the camera than the plate around it
    crops = arrays["depth_ims_tf_table"][..., 0]
    plate = arrays["camera_poses"][:, 2]
    centre = crops[:, 15:17, 15:17].mean(axis=(1, 2))
    assert np.all(centre < plate - 0.004)
    # the depth at the hand pose is the grasp's: within the object's height of the centre pixel's depth
    assert np.all(np.abs(arrays["hand_poses"][:, 2] - centre) < 0.04)
    t = _table(labelled / "ds")
    np.testing.assert_array_equal(arrays["robust_ferrari_canny"], np.asarray(t[schema.ROBUST].to_pylist()).ravel())
    positive = arrays["robust_ferrari_canny"] > POSITIVE_THRESHOLD
    assert positive.any() and not positive.all()
    assert set(arrays["image_labels"]) == {0, 1, 2}
    assert set(arrays["obj_labels"]) <= {schema.PRIMITIVE_ID_BASE + k for k in range(3)}


def test_the_crop_turns_the_grasp_axis_onto_x(labelled):
    """Across the crop's middle row the jaws close on the object: its edges (depth steps) lie on that row, at
    the jaw width, and the row's middle is the object."""
    with np.load(labelled / "dn" / "tensors" / "depth_ims_tf_table_00000.npz") as f:
        crops = f["arr_0"][..., 0]
    with np.load(labelled / "dn" / "tensors" / "hand_poses_00000.npz") as f:
        hand = f["arr_0"]
    width_crop_px = hand[:, 6] * 32 / 96
    row = crops[:, 16, :]
    inner = np.abs(np.arange(32) - 15.5) < width_crop_px[:, None] / 2 - 1
    outer = np.abs(np.arange(32) - 15.5) > width_crop_px[:, None] / 2 + 2
    nearer = [row[i, inner[i]].mean() < row[i, outer[i]].mean() - 0.003 for i in range(len(row))
              if inner[i].any() and outer[i].any()]
    assert len(nearer) > 3 and np.mean(nearer) > 0.9


def test_labels_are_the_same_bytes_every_run(labelled, tmp_path):
    assert main(["label", str(labelled / "col"), "--out", str(tmp_path / "again"), "--workers", "2", "--quiet"]) == 0
    a, b = _table(labelled / "ds"), _table(tmp_path / "again")
    for key in (schema.CROP, schema.HAND_POSE, schema.ROBUST, schema.MAX_FORCE, schema.COLLISION_FREE):
        assert a[key].to_pylist() == b[key].to_pylist(), key


def test_an_unsettled_scene_fails_with_its_reason_and_the_rest_are_labelled(tmp_path, capsys):
    card = load_card("grasp-primitives", overrides={"grasps.per_scene": 4, "grasp_objects.settle_steps": 1,
                                                    "grasp_objects.drop_height_m": 0.2})
    collect(card, tmp_path / "col", episodes=1, seed=1)
    code = main(["label", str(tmp_path / "col"), "--out", str(tmp_path / "ds"), "--quiet"])
    err = capsys.readouterr().err
    assert code != 0 and "never settled" in err and "Traceback" not in err


def test_export_refuses_other_datasets_and_keeps_foreign_folders(labelled, tmp_path, capsys):
    keep = tmp_path / "mine"
    keep.mkdir()
    (keep / "notes.txt").write_text("mine")
    code = main(["export", "dexnet", str(labelled / "ds"), "--out", str(keep), "--overwrite", "--quiet"])
    assert code != 0 and (keep / "notes.txt").exists()
    assert "not a gripflow Dex-Net export" in capsys.readouterr().err
    assert main(["export", "dexnet", str(labelled / "ds"), "--out", str(labelled / "dn"), "--quiet"]) != 0
    assert main(["export", "dexnet", str(labelled / "ds"), "--out", str(labelled / "dn"), "--overwrite",
                 "--quiet"]) == 0


def test_real_lerobot_serves_the_grasp_rows(labelled, tmp_path):
    if not LEROBOT_PY.exists():
        pytest.fail(f"{LEROBOT_PY} is missing: `make test` builds .venv-lerobot (lerobot[dataset]==0.6.1)")
    out = tmp_path / "lerobot.npz"
    run = subprocess.run([str(LEROBOT_PY), str(ROOT / "tests" / "lerobot_side" / "load_dataset.py"),
                          str(labelled / "ds"), str(out), schema.ROBUST], capture_output=True, text=True,
                         env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    got = dict(np.load(out))
    t = _table(labelled / "ds")
    for key in (schema.CROP, schema.HAND_POSE, schema.ROBUST, schema.OBJECT):
        ours = np.asarray(t[key].to_pylist())
        np.testing.assert_array_equal(got[f"data/{key}"].reshape(ours.shape), ours, err_msg=key)
