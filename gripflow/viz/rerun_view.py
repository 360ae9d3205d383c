"""``gripflow view``: raw episodes, labelled datasets and model predictions in Rerun, logged in bulk.

Every episode is logged with ``send_columns`` (one call per entity for the whole
episode) on two timelines, ``frame`` (sequence) and ``time`` (duration, s).

Entities every task has
------------------------
image                      the base camera (raw: the recorded JPEG bytes; dataset: the episode's AV1 clip)
image/gripper              the gripper pose as axes in image space
image/waypoint             the commanded next waypoint
world/...                  the same in plate coordinates, millimetres
gripper/opening            the gripper's opening per frame
quality/ok, quality/reason the label's verdict per frame (reasons as a text log)

Each task's view layer (``gripflow/viz/<kind>/``, :mod:`gripflow.viz.layer`) adds its
own: the rope's nodes, truth, grasped node, length and predictions
(:mod:`gripflow.viz.rope.view`), the calibration cube's centroid.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets import schema
from gripflow.datasets.layout import episode_index_of
from gripflow.datasets.outputs import check_not_input
from gripflow.errors import ViewError
from gripflow.viz.layer import ViewLayer, view_layer
from gripflow.viz.rerun_columns import axes_points, order_colours, send_axes, send_points, send_scalars, times
from gripflow.viz.serve import WEB_PORT, free_port, serve_recording
from gripflow.viz.sources import resolve_source

__all__ = ["ViewSummary", "order_colours", "view"]

@dataclass(frozen=True)
class ViewSummary:
    kind: str
    path: str
    episode: int
    frames: int
    entities: tuple
    saved: str | None = None
    url: str | None = None


def blueprint(layer: ViewLayer, with_quality: bool):
    """The panels: the base camera, the plate in mm, the task's time series and the quality flags."""
    import rerun.blueprint as rrb

    series = [rrb.TimeSeriesView(origin=origin, name=name) for origin, name in layer.series()]
    series.append(rrb.TimeSeriesView(origin="gripper", name="gripper opening"))
    if with_quality:
        series += [rrb.TimeSeriesView(origin="quality/ok", name="label ok"),
                   rrb.TextLogView(origin="quality/reason", name="flag reasons")]
    return rrb.Blueprint(rrb.Horizontal(rrb.Spatial2DView(origin="image", name="base camera"),
                                        rrb.Spatial2DView(origin="cameras", name="other cameras"),
                                        rrb.Spatial2DView(origin="world", name="plate (mm)"),
                                        rrb.Vertical(*series), column_shares=[3, 2, 2, 2]),
                         rrb.TimePanel(state="expanded"), collapse_panels=False)


# ---------------------------------------------------------------- raw MCAP episodes
def log_episode_file(rr, rec, path: Path) -> tuple[int, list[str], ViewLayer]:
    """A raw episode: the JPEG bytes as they were recorded, gripper and command, and its task's truth."""
    from gripflow.datasets.episode_reader import open_episode

    blobs, t_s, sims, grip, cmd, others, media = [], [], [], [], [], [], "image/jpeg"
    with open_episode(path) as ep:
        cam = ep.header.camera
        layer = view_layer(ep.header.kind)
        for fr in ep.frames():
            blobs.append(fr.image.data)
            media = "image/png" if fr.image.format == "png" else "image/jpeg"
            t_s.append(fr.t_ns / 1e9)
            sims.append(fr.sim)
            others.append(fr.images)
            g, c = fr.gripper, fr.command
            grip.append([np.nan] * 4 if g is None else [g.x_m, g.y_m, g.theta_rad, g.opening])
            cmd.append([np.nan] * 2 if c is None else [c.x_m, c.y_m])
    if not blobs:
        raise ViewError(f"{path}: the episode has no frames")
    t = np.asarray(t_s)
    rr.send_columns("image", indexes=times(rr, t), columns=rr.EncodedImage.columns(
        blob=blobs, media_type=[media] * len(blobs)), recording=rec)
    entities = ["image"] + layer.episode(rr, rec, t, sims, cam) + _log_other_cameras(rr, rec, t, others)
    grip, cmd = np.asarray(grip, float), np.asarray(cmd, float)
    xt, yt = axes_points(grip[:, :2], grip[:, 2])
    send_axes(rr, rec, "image/gripper", t, cam.project(grip[:, :2]), cam.project(xt), cam.project(yt), 1.5)
    send_axes(rr, rec, "world/gripper", t, grip[:, :2] * 1000, xt * 1000, yt * 1000, 0.6)
    send_points(rr, rec, "image/waypoint", t, cam.project(cmd)[:, None], radius=5.0, colours=[250, 250, 250])
    send_points(rr, rec, "world/waypoint", t, cmd[:, None] * 1000, radius=2.0, colours=[250, 250, 250])
    send_scalars(rr, rec, "gripper/opening", t, grip[:, 3])
    entities += ["image/gripper", "world/gripper", "image/waypoint", "world/waypoint", "gripper/opening"]
    return len(blobs), entities, layer


def _log_other_cameras(rr, rec, t: np.ndarray, others: list[dict]) -> list[str]:
    """The other cameras' images, each on ``cameras/<name>`` (depth as a depth image in millimetres)."""
    names = sorted({n for frame in others for n in frame})
    for name in names:
        for k, frame in enumerate(others):
            im = frame.get(name)
            if im is None:
                continue
            rr.set_time("frame", sequence=k, recording=rec)
            rr.set_time("time", duration=float(t[k]), recording=rec)
            entity = rr.DepthImage(im.decode(), meter=1000.0) if im.format == "raw" else rr.EncodedImage(
                contents=im.data, media_type="image/png" if im.format == "png" else "image/jpeg")
            rr.log(f"cameras/{name}", entity, recording=rec)
    return [f"cameras/{name}" for name in names]


# ---------------------------------------------------------------- labelled datasets
def log_dataset_episode(rr, rec, root: Path, episode: int | None,
                        run: str | None = None) -> tuple[int, int, list, ViewLayer]:
    """One episode of a LeRobot v3.0 dataset (gripper, waypoint, quality, its task's labels and truth;
    predictions with ``run``)."""
    from gripflow.datasets.lerobot_reader import read_columns, read_dataset_kind, read_episode_table, read_info
    from gripflow.loaders.meta import dataset_units

    info = read_info(root)
    layer = view_layer(read_dataset_kind(root, info))
    table = read_episode_table(root)
    valid = sorted(table)
    if not valid:
        raise ViewError(f"{root}: the dataset has no episodes")
    e = valid[0] if episode is None else episode
    if e not in table:
        raise ViewError(f"{root}: episode {e} out of range; the dataset holds episodes "
                        f"{valid[0]}-{valid[-1]}" if valid else f"{root}: the dataset has no episodes")
    row = table[e]
    lo, hi = int(row["dataset_from_index"]), int(row["dataset_to_index"])
    feats = info["features"]
    wanted = [k for k in dict.fromkeys((*layer.features, schema.STATE, schema.WAYPOINT, schema.ACTION, schema.OK))
              if k in feats]
    cols = read_columns(root, wanted + ["timestamp"])
    units = dataset_units(root)
    t = cols["timestamp"][lo:hi, 0].astype(np.float64)
    n_frames = hi - lo
    entities = []
    videos = [k for k, f in feats.items() if f.get("dtype") == "video"]
    if videos:
        from gripflow.viz.video_clip import clip_episode

        key = videos[0]
        k = f"videos/{key}/"
        path = root / info["video_path"].format(video_key=key, chunk_index=int(row[k + "chunk_index"]),
                                                file_index=int(row[k + "file_index"]))
        try:
            clip = clip_episode(path, float(row[k + "from_timestamp"]), float(row[k + "to_timestamp"]), info["fps"])
        except Exception as exc:  # noqa: BLE001 (PyAV raises many kinds for a missing or truncated file)
            raise ViewError(f"{path}: cannot read episode {e}'s video ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0] if str(exc) else 'damaged'}); the dataset is damaged: "
                            "label it again") from None
        rr.log("image", rr.AssetVideo(contents=clip.mp4, media_type="video/mp4"), static=True, recording=rec)
        ts_ns = ((np.arange(n_frames) + clip.lead_frames) * 1e9 / info["fps"]).astype(np.int64)
        rr.send_columns("image", indexes=times(rr, t), columns=rr.VideoFrameReference.columns_nanos(ts_ns),
                        recording=rec)
        entities.append("image")
    entities += layer.dataset(rr, rec, cols, lo, hi, t, units)
    if schema.STATE in cols and units.x_m is not None:
        st = cols[schema.STATE][lo:hi].astype(np.float64)
        xy = units.to_m(st[:, :2])
        xt, yt = axes_points(xy, st[:, 2] * math.pi)
        send_axes(rr, rec, "world/gripper", t, xy * 1000, xt * 1000, yt * 1000, 0.6)
        entities.append("world/gripper")
        if units.calibration is not None:
            to_px = units.calibration.grid_to_pixel
            send_axes(rr, rec, "image/gripper", t, to_px(xy), to_px(xt), to_px(yt), 1.5)
            entities.append("image/gripper")
        send_scalars(rr, rec, "gripper/opening", t, st[:, 3])
        entities.append("gripper/opening")
    wp_key = next((k for k in (schema.WAYPOINT, schema.ACTION) if k in cols), None)
    if wp_key and units.x_m is not None:
        wp = units.to_m(cols[wp_key][lo:hi, :2].astype(np.float64))
        send_points(rr, rec, "world/waypoint", t, wp[:, None] * 1000, radius=2.0, colours=[250, 250, 250])
        entities.append("world/waypoint")
        if units.calibration is not None:
            send_points(rr, rec, "image/waypoint", t, units.calibration.grid_to_pixel(wp)[:, None],
                         radius=5.0, colours=[250, 250, 250])
            entities.append("image/waypoint")
    if schema.OK in cols:
        ok = cols[schema.OK][lo:hi, 0].astype(bool)
        send_scalars(rr, rec, "quality/ok", t, ok.astype(np.float64))
        entities.append("quality/ok")
        reasons = _reasons(root, e, n_frames)
        if reasons is not None and (~ok).any():
            bad = np.flatnonzero(~ok)
            rr.send_columns("quality/reason", indexes=[rr.TimeColumn("frame", sequence=bad),
                                                       rr.TimeColumn("time", duration=t[bad])],
                            columns=rr.TextLog.columns(text=[reasons[i] or "flagged" for i in bad],
                                                       level=["WARN"] * len(bad)), recording=rec)
            entities.append("quality/reason")
    if run is not None:
        entities += layer.predictions(rr, rec, root, e, run, t, cols, lo, hi, units)
    return e, n_frames, entities, layer


def _reasons(root: Path, episode: int, n_frames: int) -> list[str] | None:
    """Per-frame flag reasons, from ``meta/gripflow_reasons.parquet`` when the dataset has it."""
    from gripflow.datasets.side_files import read_reasons

    found = read_reasons(root, episode)
    if found is None:
        return None
    out = [""] * n_frames
    for (_, f), r in found.items():
        if 0 <= f < n_frames:
            out[f] = r
    return out


# ---------------------------------------------------------------- entry point
def view(path: str | Path, *, episode: int | None = None, run: str | None = None, save: str | None = None,
         spawn: bool = False, serve: bool = False, bind: str = "127.0.0.1", port: int = 9876,
         web_port: int = WEB_PORT) -> ViewSummary:
    """Log ``path`` (an episode, a collection or a dataset) to Rerun.

    Exactly one sink: ``save`` (an .rrd file), ``spawn`` (a native viewer) or
    ``serve`` (a web viewer on ``bind``, localhost by default, on ``web_port`` with gRPC on
    ``port``; both must be free, or 0 to pick free ones). With none, saves next to the input as
    ``<name>.rrd``. The recording is written under a temporary name and renamed when whole, so a
    failure leaves no stub; ``serve`` blocks until Ctrl-C, which stops the viewer server and
    raises ``KeyboardInterrupt``.
    """
    if sum(map(bool, (save, spawn, serve))) > 1:
        raise ViewError("choose one of --save, --spawn and --serve")
    src = resolve_source(path, episode)
    if run is not None and src.kind != "dataset":
        raise ViewError(f"{path}: --run draws a model's predictions over a labelled dataset; this is a raw episode")
    if save:
        check_not_input(save, [src.path, run], option="--save")
        if Path(save).is_dir():
            raise ViewError(f"{save}: is a directory; --save names the .rrd file to write")
    if serve:
        port, web_port = free_port(bind, port), free_port(bind, web_port)
    import rerun as rr

    rec = rr.RecordingStream("gripflow", recording_id=f"{src.path.name}-{episode or 0}")
    tmpdir = Path(tempfile.mkdtemp(prefix="gripflow-view-")) if serve and not save else None
    out = str(tmpdir / "view.rrd") if tmpdir else save
    if spawn:
        rec.spawn(default_blueprint=None)
    elif out is None:
        out = str(src.path.with_suffix(".rrd") if src.kind == "episode" else src.path / "view.rrd")
    partial = None
    try:
        if out:
            try:
                Path(out).parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ViewError(f"{out}: cannot write the recording there ({exc.strerror or exc})") from None
            partial = Path(out).with_name(f".{Path(out).name}.{os.getpid()}.partial.rrd")
            rec.save(str(partial))
        if src.kind == "episode":
            n_frames, entities, layer = log_episode_file(rr, rec, src.path)
            ep = episode_index_of(src.path) if episode is None else episode
            ep = 0 if ep is None else ep
        else:
            ep, n_frames, entities, layer = log_dataset_episode(rr, rec, src.path, episode, run)
        rec.send_blueprint(blueprint(layer, "quality/ok" in entities))
        rec.flush()
        rec.disconnect()
        if partial is not None:
            os.replace(partial, out)
            partial = None
        url = serve_recording(out, bind, port, web_port) if serve else None
    finally:
        if partial is not None:
            rec.disconnect()
            partial.unlink(missing_ok=True)
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)
    return ViewSummary(src.kind, str(src.path), ep, n_frames, tuple(entities), out, url)
