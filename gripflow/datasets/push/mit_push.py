"""The MIT push dataset's format (Yu et al. 2016): one HDF5 file per push, its parameters in its name.

A file ``<surface>/<shape>/motion_surface=<surface>_shape=<shape>_a=0_v=<mm/s>_i=<face>_s=<place>_t=<angle>.h5``
holds three tables, each row a sample, times in seconds, lengths in metres, angles in radians:

==================  =======  ===================================================================
dataset             shape    columns
==================  =======  ===================================================================
``tip_pose``        (N, 4)   t, x, y, yaw of the pusher (the closed fingers' centre and turn)
``object_pose``     (N, 4)   t, x, y, yaw of the object (its frame's origin; 0 where the turn is
                             unobservable, a disc's: the file's ``yaw_observable`` attribute is 0)
``ft_wrench``       (N, 7)   t, fx, fy, fz, tx, ty, tz on the pusher (N, N m): *simulated*, the
                             simulator's contact force (``ft_simulated`` = 1); NaN for real data
==================  =======  ===================================================================

The name's fields are the MIT grid's: ``a`` the acceleration (0: constant speed), ``v`` the
speed in mm/s, ``i`` the face pushed (its index in the card's footprint), ``s`` the place along
it (0-1, from its first corner), ``t`` the angle between the push and the face's inward normal.
A push repeated with the same rounded parameters gets ``_rep=NNNN`` (as the MIT repeats do).
Each push spans its approach (the fingers lowered, before contact) and its contact frames.
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.push import schema
from gripflow.datasets.outputs import check_marked_output
from gripflow.errors import DatasetError

__all__ = ["MitPush", "export_mit_push", "face_place_angle", "mit_name", "read_mit_push"]

MARKER = ".gripflow-mit-push"
README = "README.txt"


@dataclass(frozen=True)
class MitPush:
    """One push file's tables (see the module's table) and its name's parameters."""

    name: str
    tip_pose: np.ndarray
    object_pose: np.ndarray
    ft_wrench: np.ndarray
    attrs: dict


def face_place_angle(footprint_m: np.ndarray, contact_m, direction_rad: float, *, disc: bool = False):
    """(face, place 0-1, angle to the face's inward normal) of a push at ``contact_m`` (object frame) along
    ``direction_rad`` (object frame). A disc has one face; its place is the contact's angle / 2π."""
    c = np.asarray(contact_m, np.float64)
    if disc:
        inward = -c / max(float(np.linalg.norm(c)), 1e-12)
        place = (math.atan2(c[1], c[0]) % (2 * math.pi)) / (2 * math.pi)
        face = 0
    else:
        poly = np.asarray(footprint_m, np.float64)
        a, d = poly, np.roll(poly, -1, axis=0) - poly
        t = np.clip(((c - a) * d).sum(axis=1) / (d * d).sum(axis=1), 0.0, 1.0)
        dist = np.linalg.norm(a + t[:, None] * d - c, axis=1)
        face = int(np.argmin(dist))
        place = float(t[face])
        e = d[face] / np.linalg.norm(d[face])
        inward = np.array([-e[1], e[0]])  # counter-clockwise footprint: left is inside
    normal_angle = math.atan2(inward[1], inward[0])
    angle = (direction_rad - normal_angle + math.pi) % (2 * math.pi) - math.pi
    return face, place, angle


def mit_name(surface: str, shape: str, speed_m_s: float, face: int, place: float, angle: float) -> str:
    """The MIT file name (without ``.h5``) of a push."""
    return (f"motion_surface={surface}_shape={shape}_a=0_v={speed_m_s * 1000:.0f}_i={float(face):.3f}"
            f"_s={place:.3f}_t={angle:.3f}")


def read_mit_push(path: str | Path) -> MitPush:
    """Read one push file."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return MitPush(Path(path).stem, f["tip_pose"][()], f["object_pose"][()], f["ft_wrench"][()],
                           {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()})
    except (OSError, KeyError) as exc:
        raise DatasetError(f"{path}: not an MIT push file ({exc})") from None


def _write(path: Path, push: MitPush) -> None:
    import h5py

    with h5py.File(path, "w") as f:
        f.create_dataset("tip_pose", data=push.tip_pose.astype(np.float64))
        f.create_dataset("object_pose", data=push.object_pose.astype(np.float64))
        f.create_dataset("ft_wrench", data=push.ft_wrench.astype(np.float64))
        for k, v in push.attrs.items():
            f.attrs[k] = v


def _pushes(cols: dict, lo: int, hi: int):
    """(first row, contact rows) of each push of one episode's rows: its lowered approach and its contact."""
    index = cols[schema.PUSH_INDEX][lo:hi, 0]
    for k in np.unique(index[index >= 0]):
        rows = np.flatnonzero(index == k)
        start = rows[0]
        # the approach: the frames before contact while the fingers are down and moving on (MIT: 3 cm)
        v = cols[schema.PUSHER_VELOCITY][lo:hi]
        while start > 0 and index[start - 1] < 0 and np.isfinite(v[start - 1]).all() and \
                np.linalg.norm(v[start - 1]) > 1e-6:
            start -= 1
        yield int(k), lo + start, lo + rows


def export_mit_push(root: str | Path, out: str | Path, *, surface: str = "acrylic", overwrite: bool = False,
                    progress=None) -> dict:
    """Write every push of the push dataset ``root`` as an MIT push file under ``out``.

    Returns {shape name: files written}. The files go to ``<out>.partial`` first and are renamed into
    place, so a failure leaves no half export.

    Raises
    ------
    DatasetError
        When ``root`` is not a push dataset (listing the features it lacks).
    OutputError
        When ``out`` exists without ``overwrite``, or is not an earlier export that ``overwrite`` may replace.
    """
    from gripflow.datasets.lerobot_reader import read_columns, read_episode_table, read_info
    from gripflow.datasets.side_files import read_normaliser, read_provenance

    root, out = Path(root), Path(out)
    info = read_info(root)
    feats = info["features"]
    missing = [k for k in schema.REQUIRED + (schema.PUSH_PARAMS,) if k not in feats]
    if missing:
        raise DatasetError(f"{root}: not a push dataset (no {', '.join(missing)}); `gripflow label` makes one "
                           "from push episodes")
    prov = read_provenance(root) or {}
    push_meta, norm = prov.get("push"), read_normaliser(root, prov)
    if not isinstance(push_meta, dict) or norm is None:
        raise DatasetError(f"{root / 'meta' / 'gripflow.json'}: no push footprint or normaliser entry; export "
                           "datasets written by `gripflow label`")
    check_marked_output(out, overwrite=overwrite, marker=MARKER, what="gripflow MIT push export")
    footprint = np.asarray(push_meta["footprint_m"], np.float64)
    disc = push_meta.get("disc_radius_m") is not None
    names = [schema.STATE, schema.POSE, schema.PUSH_INDEX, schema.PUSH_PARAMS, schema.PUSHER_VELOCITY, "timestamp",
             "episode_index"] + ([schema.SIM_CONTACT] if schema.SIM_CONTACT in feats else [])
    cols = read_columns(root, names)
    table = read_episode_table(root)
    (x0, x1), (y0, y1) = norm
    work = out.with_name(out.name + ".partial")
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    written: dict[str, int] = {}
    seen: dict[str, int] = {}
    ep = cols["episode_index"].ravel()
    order = sorted(table)
    try:
        for done, e in enumerate(order, start=1):
            rows = np.flatnonzero(ep == e)
            if not len(rows):
                continue
            lo, hi = int(rows[0]), int(rows[-1]) + 1
            shape = _shape_name(table[e])
            folder = work / surface / shape
            folder.mkdir(parents=True, exist_ok=True)
            for k, first, contact_rows in _pushes(cols, lo, hi):
                params = cols[schema.PUSH_PARAMS][contact_rows[0]].astype(np.float64)
                face, place, angle = face_place_angle(footprint, params[:2], params[2], disc=disc)
                name = mit_name(surface, shape, params[3], face, place, angle)
                rep = seen.get(name, 0)
                seen[name] = rep + 1
                fname = name if rep == 0 else f"{name}_rep={rep:04d}"
                span = slice(first, int(contact_rows[-1]) + 1)
                t = cols["timestamp"][span, 0].astype(np.float64)
                st = cols[schema.STATE][span].astype(np.float64)
                tip = np.column_stack([t, x0 + st[:, 0] * (x1 - x0), y0 + st[:, 1] * (y1 - y0), st[:, 2] * math.pi])
                pose = cols[schema.POSE][span].astype(np.float64)
                yaw_seen = bool(np.isfinite(pose[:, 2]).any())
                obj = np.column_stack([t, pose[:, 0], pose[:, 1], np.nan_to_num(pose[:, 2])])
                if schema.SIM_CONTACT in cols:
                    force = -np.nan_to_num(cols[schema.SIM_CONTACT][span, 2:4].astype(np.float64))  # on the pusher
                    ft = np.column_stack([t, force, np.zeros((len(t), 4))])
                else:
                    ft = np.column_stack([t, np.full((len(t), 6), np.nan)])
                _write(folder / f"{fname}.h5", MitPush(fname, tip, obj, ft, {
                    "ft_simulated": int(schema.SIM_CONTACT in cols), "yaw_observable": int(yaw_seen),
                    "source": str(root), "episode_index": int(e), "push_index": int(k)}))
                written[shape] = written.get(shape, 0) + 1
            if progress is not None:
                progress(done, len(order))
        (work / README).write_text(_readme(root, surface, written, schema.SIM_CONTACT in cols))
        (work / MARKER).touch()
        if out.exists():
            shutil.rmtree(out)
        os.replace(work, out)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return written


def _shape_name(row: dict) -> str:
    """The shape's name in the file names: the episode's card (from its task text), less ``push-``."""
    import re

    tasks = row.get("tasks")
    text = tasks[0] if isinstance(tasks, list) and tasks else str(tasks or "")
    m = re.search(r"\(([^)]+)\)\s*$", text)
    card = m.group(1) if m else "object"
    return re.sub(r"[^A-Za-z0-9]+", "", card.removeprefix("push-")) or "object"


def _readme(root: Path, surface: str, written: dict, simulated: bool) -> str:
    lines = [f"MIT push dataset files exported by gripflow from {root}.", "",
             "One HDF5 file per push: tip_pose (t, x, y, yaw), object_pose (t, x, y, yaw), ft_wrench",
             "(t, fx, fy, fz, tx, ty, tz); seconds, metres, radians, newtons. Names:",
             f"motion_surface={surface}_shape=<shape>_a=0_v=<mm/s>_i=<face>_s=<place 0-1>_t=<angle rad>.", "",
             "ft_wrench is SIMULATED: the simulator's contact force on the pusher, not a force sensor's."
             if simulated else "ft_wrench is NaN: the dataset has no force (no simulator truth).",
             "object_pose's yaw is 0 where the object's turn is unobservable (a disc; attribute yaw_observable = 0).",
             "", "pushes per shape: " + ", ".join(f"{k} {v}" for k, v in written.items())]
    return "\n".join(lines) + "\n"
