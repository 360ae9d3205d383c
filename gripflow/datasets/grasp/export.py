"""``gripflow export dexnet``: a labelled grasp dataset as Dex-Net 2.0 tensors (:mod:`.dexnet`).

Every row of the dataset is one datapoint, in the dataset's order. The mapping:

==========================  =========================================================
Dex-Net field               from
==========================  =========================================================
``depth_ims_tf_table``      ``observation.depth.crop``, as (32, 32, 1)
``hand_poses``              ``label.grasp.hand_pose``
``camera_intrs``            ``observation.depth.intrinsics``
``camera_poses``            ``observation.depth.pose``
``obj_labels``              the object's identity (``label.grasp.object``'s second value)
``pose_labels``             one number per (scene, object): its stable pose, numbered in order
``image_labels``            the scene: the dataset's ``episode_index``
``collision_free``          ``label.grasp.collision_free``
``robust_ferrari_canny``,   the metrics (``force_closure`` as 0.0 / 1.0)
``ferrari_canny``,
``force_closure``
==========================  =========================================================
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from gripflow.datasets.grasp import schema
from gripflow.datasets.grasp.dexnet import IMAGE_PX, DexNetWriter
from gripflow.datasets.outputs import check_marked_output
from gripflow.errors import DatasetError

__all__ = ["MARKER", "dexnet_fields", "export_dexnet"]

MARKER = "gripflow-dexnet-export.json"


def dexnet_fields(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Dex-Net's fields from the grasp dataset's columns (schema names, plus ``episode_index``), row for row."""
    obj = np.asarray(cols[schema.OBJECT], np.int64).reshape(-1, 2)
    scene = np.asarray(cols["episode_index"], np.int64).ravel()
    _, pose = np.unique(np.stack([scene, obj[:, 0]], axis=1), axis=0, return_inverse=True)
    n = len(scene)
    return {
        "depth_ims_tf_table": np.asarray(cols[schema.CROP], np.float32).reshape(n, IMAGE_PX, IMAGE_PX, 1),
        "hand_poses": np.asarray(cols[schema.HAND_POSE], np.float32).reshape(n, 7),
        "camera_intrs": np.asarray(cols[schema.INTRINSICS], np.float32).reshape(n, 4),
        "camera_poses": np.asarray(cols[schema.SENSOR_POSE], np.float32).reshape(n, 7),
        "obj_labels": obj[:, 1].astype(np.uint32),
        "pose_labels": pose.ravel().astype(np.uint32),
        "image_labels": scene.astype(np.uint32),
        "collision_free": np.asarray(cols[schema.COLLISION_FREE]).ravel().astype(np.uint8),
        "robust_ferrari_canny": np.asarray(cols[schema.ROBUST], np.float32).ravel(),
        "ferrari_canny": np.asarray(cols[schema.FERRARI_CANNY], np.float32).ravel(),
        "force_closure": np.asarray(cols[schema.CLOSURE]).ravel().astype(np.float32),
    }


def export_dexnet(root: str | Path, out: str | Path, *, overwrite: bool = False, progress=None,
                  datapoints_per_file: int = 1000) -> dict:
    """Write the grasp dataset ``root`` as a Dex-Net tensor directory ``out`` (``config.json``, ``tensors/``).

    Returns {"tensors": files written}. Written under ``<out>.partial`` and renamed into place,
    so a failure leaves no half export.

    Raises
    ------
    DatasetError
        When ``root`` is not a grasp dataset (naming the features it lacks).
    OutputError
        When ``out`` exists without ``overwrite``, or is not an earlier export that ``overwrite`` may replace.
    """
    from gripflow.datasets.lerobot_reader import read_columns, read_info

    root, out = Path(root), Path(out)
    feats = read_info(root)["features"]
    missing = [k for k in schema.REQUIRED if k not in feats]
    if missing:
        raise DatasetError(f"{root}: not a grasp dataset (no {', '.join(missing)}); `gripflow label` makes one "
                           "from grasp episodes")
    check_marked_output(out, overwrite=overwrite, marker=MARKER, what="gripflow Dex-Net export")
    cols = read_columns(root, [*schema.REQUIRED, "episode_index"])
    fields = dexnet_fields(cols)
    work = out.with_name(out.name + ".partial")
    if work.exists():
        shutil.rmtree(work)
    writer = DexNetWriter(work, datapoints_per_file=datapoints_per_file)
    n = len(fields["hand_poses"])
    step = writer.per_file
    total = -(-n // step)
    for i, lo in enumerate(range(0, n, step), start=1):
        writer.add({k: v[lo:lo + step] for k, v in fields.items()})
        if progress is not None:
            progress(i, total)
    writer.close()
    files = len(list((work / "tensors").glob("*.npz")))
    (work / MARKER).write_text(json.dumps({"source": str(root), "datapoints": n}, indent=2) + "\n")
    if out.exists():
        shutil.rmtree(out) if out.is_dir() else out.unlink()
    work.rename(out)
    return {"tensors": files}
