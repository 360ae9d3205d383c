"""``gripflow view``: raw episodes, labelled datasets and model predictions in Rerun, logged in bulk.

Every episode is logged with ``send_columns`` (one call per entity for the whole
episode) on two timelines, ``frame`` (sequence) and ``time`` (duration, s).

Entities
--------
image                      the base camera (raw: the recorded JPEG bytes; dataset: the episode's AV1 clip)
image/nodes, image/rope    labelled nodes and the rope, coloured teal→gold by node order
image/truth                simulator ground-truth nodes (when present)
image/grasped              the grasped node, highlighted
image/gripper              the gripper pose as axes in image space
image/waypoint             the commanded next waypoint
image/prediction           model predictions for t+1…t+T, fading with the horizon (``--run``)
image/truth_t5, _t10       the labelled rope at t+5 and t+10 (``--run``)
world/...                  the same in plate coordinates, millimetres
quality/ok, quality/reason the label's verdict per frame (reasons as a text log)
rope/length_px             rope length per frame
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.layout import episode_index_of
from gripflow.datasets.outputs import check_not_input
from gripflow.datasets.rope import schema as rope_schema
from gripflow.errors import ViewError
from gripflow.viz.serve import WEB_PORT, free_port, serve_recording
from gripflow.viz.sources import resolve_source

__all__ = ["ViewSummary", "order_colours", "view"]

TEAL, GOLD = np.array([0, 150, 150]), np.array([240, 190, 20])
AXIS_M = 0.015  # gripper axes drawn 15 mm long


@dataclass(frozen=True)
class ViewSummary:
    kind: str
    path: str
    episode: int
    frames: int
    entities: tuple
    saved: str | None = None
    url: str | None = None


def order_colours(n: int) -> np.ndarray:
    """(n, 3) uint8 colours from teal (node 0, the tip) to gold (node n-1)."""
    f = np.linspace(0.0, 1.0, n)[:, None]
    return ((1 - f) * TEAL + f * GOLD).astype(np.uint8)


def _times(rr, t_s: np.ndarray):
    return [rr.TimeColumn("frame", sequence=np.arange(len(t_s))), rr.TimeColumn("time", duration=t_s)]


def _send_points(rr, rec, entity: str, t_s: np.ndarray, points: np.ndarray, *, radius: float, colours=None,
                 fade=None) -> None:
    """(F, K, 2) points per frame (NaN rows dropped) as one Points2D column."""
    f, k = points.shape[:2]
    colours = order_colours(k) if colours is None else np.broadcast_to(np.asarray(colours, np.uint8), (k, 3))
    finite = np.isfinite(points).all(axis=-1)
    rgba = np.concatenate([np.broadcast_to(colours, (f, k, 3)),
                           np.broadcast_to((255 * (fade if fade is not None else np.ones(k)))[None, :, None],
                                           (f, k, 1)).astype(np.uint8)], axis=-1)
    cols = rr.Points2D.columns(positions=points[finite], colors=rgba[finite],
                               radii=np.full(int(finite.sum()), radius, np.float32)).partition(finite.sum(axis=1))
    rr.send_columns(entity, indexes=_times(rr, t_s), columns=cols, recording=rec)


def _send_rope(rr, rec, entity: str, t_s: np.ndarray, nodes: np.ndarray, radius: float) -> None:
    """The rope as N-1 segments per frame, each coloured by its place along the rope."""
    f, n = nodes.shape[:2]
    seg = np.stack([nodes[:, :-1], nodes[:, 1:]], axis=2)  # (F, N-1, 2, 2)
    ok = np.isfinite(seg).all(axis=(2, 3))
    colours = np.broadcast_to(order_colours(n - 1), (f, n - 1, 3))
    cols = rr.LineStrips2D.columns(strips=list(seg[ok]), colors=colours[ok],
                                   radii=np.full(int(ok.sum()), radius, np.float32)).partition(ok.sum(axis=1))
    rr.send_columns(entity, indexes=_times(rr, t_s), columns=cols, recording=rec)


def _send_axes(rr, rec, entity: str, t_s: np.ndarray, origin: np.ndarray, x_tip: np.ndarray, y_tip: np.ndarray,
               radius: float) -> None:
    """Gripper axes: red along θ, green across, from origin (F, 2) to the tips (F, 2)."""
    ok = np.isfinite(origin).all(1) & np.isfinite(x_tip).all(1) & np.isfinite(y_tip).all(1)
    origins = np.stack([origin, origin], 1)[ok].reshape(-1, 2)
    vectors = np.stack([x_tip - origin, y_tip - origin], 1)[ok].reshape(-1, 2)
    colours = np.tile(np.array([[230, 40, 40], [40, 200, 60]], np.uint8), (int(ok.sum()), 1))
    cols = rr.Arrows2D.columns(origins=origins, vectors=vectors, colors=colours,
                               radii=np.full(len(origins), radius, np.float32)).partition(ok.astype(int) * 2)
    rr.send_columns(entity, indexes=_times(rr, t_s), columns=cols, recording=rec)


def _send_scalars(rr, rec, entity: str, t_s: np.ndarray, values: np.ndarray) -> None:
    rr.send_columns(entity, indexes=_times(rr, t_s), columns=rr.Scalars.columns(scalars=values), recording=rec)


def _axes_points(xy_m: np.ndarray, theta_rad: np.ndarray):
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return xy_m + AXIS_M * np.stack([c, s], 1), xy_m + AXIS_M * np.stack([-s, c], 1)


def blueprint(with_truth: bool, with_model: bool, with_quality: bool):
    import rerun.blueprint as rrb

    series = [rrb.TimeSeriesView(origin="rope", name="rope length (px)")]
    if with_quality:
        series += [rrb.TimeSeriesView(origin="quality/ok", name="label ok"),
                   rrb.TextLogView(origin="quality/reason", name="flag reasons")]
    return rrb.Blueprint(rrb.Horizontal(rrb.Spatial2DView(origin="image", name="base camera"),
                                        rrb.Spatial2DView(origin="world", name="plate (mm)"),
                                        rrb.Vertical(*series), column_shares=[3, 2, 2]),
                         rrb.TimePanel(state="expanded"), collapse_panels=False)


# ---------------------------------------------------------------- raw MCAP episodes
def log_episode_file(rr, rec, path: Path) -> tuple[int, list[str]]:
    """A raw episode: the JPEG bytes as they were recorded, simulator truth, gripper and command."""
    from gripflow.datasets.episode_reader import open_episode

    blobs, t_s, truth_px, truth_m, grip, cmd, media = [], [], [], [], [], [], "image/jpeg"
    with open_episode(path) as ep:
        cam = ep.header.camera
        for fr in ep.frames():
            blobs.append(fr.image.data)
            media = "image/png" if fr.image.format == "png" else "image/jpeg"
            t_s.append(fr.t_ns / 1e9)
            truth_px.append(fr.sim.get("rope/nodes_px", np.full((0, 2), np.nan)))
            truth_m.append(fr.sim.get("rope/nodes_m", np.full((0, 3), np.nan))[:, :2])
            g, c = fr.gripper, fr.command
            grip.append([np.nan] * 4 if g is None else [g.x_m, g.y_m, g.theta_rad, g.opening])
            cmd.append([np.nan] * 2 if c is None else [c.x_m, c.y_m])
    if not blobs:
        raise ViewError(f"{path}: the episode has no frames")
    t = np.asarray(t_s)
    rr.send_columns("image", indexes=_times(rr, t), columns=rr.EncodedImage.columns(
        blob=blobs, media_type=[media] * len(blobs)), recording=rec)
    entities = ["image"]
    if truth_px[0].size:
        n = max(len(p) for p in truth_px)
        px = np.stack([p if len(p) == n else np.full((n, 2), np.nan) for p in truth_px])
        m = np.stack([p if len(p) == n else np.full((n, 2), np.nan) for p in truth_m]) * 1000.0
        _send_points(rr, rec, "image/truth", t, px, radius=3.0)
        _send_rope(rr, rec, "image/rope", t, px, radius=1.5)
        _send_points(rr, rec, "world/truth", t, m, radius=1.5)
        _send_rope(rr, rec, "world/rope", t, m, radius=0.8)
        entities += ["image/truth", "image/rope", "world/truth", "world/rope"]
    grip, cmd = np.asarray(grip, float), np.asarray(cmd, float)
    xt, yt = _axes_points(grip[:, :2], grip[:, 2])
    _send_axes(rr, rec, "image/gripper", t, cam.project(grip[:, :2]), cam.project(xt), cam.project(yt), 1.5)
    _send_axes(rr, rec, "world/gripper", t, grip[:, :2] * 1000, xt * 1000, yt * 1000, 0.6)
    _send_points(rr, rec, "image/waypoint", t, cam.project(cmd)[:, None], radius=5.0, colours=[250, 250, 250])
    _send_points(rr, rec, "world/waypoint", t, cmd[:, None] * 1000, radius=2.0, colours=[250, 250, 250])
    _send_scalars(rr, rec, "gripper/opening", t, grip[:, 3])
    entities += ["image/gripper", "world/gripper", "image/waypoint", "world/waypoint", "gripper/opening"]
    return len(blobs), entities


# ---------------------------------------------------------------- labelled datasets
def _flat_nodes(cols: dict, key: str, lo: int, hi: int) -> np.ndarray | None:
    if key not in cols:
        return None
    v = cols[key][lo:hi]
    return v.reshape(len(v), -1, 2).astype(np.float64)


def log_dataset_episode(rr, rec, root: Path, episode: int | None, run: str | None = None) -> tuple[int, int, list]:
    """One episode of a LeRobot v3.0 dataset (labels, truth, gripper, quality; predictions with ``run``)."""
    from gripflow.datasets.lerobot_reader import read_columns, read_episode_table, read_info
    from gripflow.loaders.meta import dataset_units

    info = read_info(root)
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
    wanted = [k for k in (rope_schema.NODES, rope_schema.NODES_PX, rope_schema.SIM_NODES_PX,
                          rope_schema.SIM_NODES, rope_schema.GRASP_NODE, rope_schema.STATE, rope_schema.WAYPOINT,
                          rope_schema.ACTION, rope_schema.OK, rope_schema.LENGTH_PX) if k in feats]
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
        rr.send_columns("image", indexes=_times(rr, t), columns=rr.VideoFrameReference.columns_nanos(ts_ns),
                        recording=rec)
        entities.append("image")
    px = _flat_nodes(cols, rope_schema.NODES_PX, lo, hi)
    if px is not None:
        _send_points(rr, rec, "image/nodes", t, px, radius=3.0)
        _send_rope(rr, rec, "image/rope", t, px, radius=1.5)
        entities += ["image/nodes", "image/rope"]
    truth = _flat_nodes(cols, rope_schema.SIM_NODES_PX, lo, hi)
    if truth is not None:
        _send_points(rr, rec, "image/truth", t, truth, radius=2.0, colours=[255, 255, 255])
        entities.append("image/truth")
    norm = _flat_nodes(cols, rope_schema.NODES, lo, hi)
    world = units.to_m(norm) * 1000 if norm is not None and units.x_m is not None else None
    if world is not None:
        _send_points(rr, rec, "world/nodes", t, world, radius=1.5)
        _send_rope(rr, rec, "world/rope", t, world, radius=0.8)
        entities += ["world/nodes", "world/rope"]
        sim = _flat_nodes(cols, rope_schema.SIM_NODES, lo, hi)
        if sim is not None:
            _send_points(rr, rec, "world/truth", t, units.to_m(sim) * 1000, radius=1.0, colours=[255, 255, 255])
            entities.append("world/truth")
    if rope_schema.GRASP_NODE in cols and px is not None:
        g = cols[rope_schema.GRASP_NODE][lo:hi, 0]
        held = np.full((n_frames, 1, 2), np.nan)
        sel = g >= 0
        held[sel, 0] = px[np.flatnonzero(sel), g[sel]]
        _send_points(rr, rec, "image/grasped", t, held, radius=7.0, colours=[255, 60, 200])
        entities.append("image/grasped")
    if rope_schema.STATE in cols and units.x_m is not None:
        st = cols[rope_schema.STATE][lo:hi].astype(np.float64)
        xy = units.to_m(st[:, :2])
        xt, yt = _axes_points(xy, st[:, 2] * math.pi)
        _send_axes(rr, rec, "world/gripper", t, xy * 1000, xt * 1000, yt * 1000, 0.6)
        entities.append("world/gripper")
        if units.calibration is not None:
            to_px = units.calibration.grid_to_pixel
            _send_axes(rr, rec, "image/gripper", t, to_px(xy), to_px(xt), to_px(yt), 1.5)
            entities.append("image/gripper")
        _send_scalars(rr, rec, "gripper/opening", t, st[:, 3])
        entities.append("gripper/opening")
    wp_key = next((k for k in (rope_schema.WAYPOINT, rope_schema.ACTION) if k in cols), None)
    if wp_key and units.x_m is not None:
        wp = units.to_m(cols[wp_key][lo:hi, :2].astype(np.float64))
        _send_points(rr, rec, "world/waypoint", t, wp[:, None] * 1000, radius=2.0, colours=[250, 250, 250])
        entities.append("world/waypoint")
        if units.calibration is not None:
            _send_points(rr, rec, "image/waypoint", t, units.calibration.grid_to_pixel(wp)[:, None],
                         radius=5.0, colours=[250, 250, 250])
            entities.append("image/waypoint")
    if rope_schema.OK in cols:
        ok = cols[rope_schema.OK][lo:hi, 0].astype(bool)
        _send_scalars(rr, rec, "quality/ok", t, ok.astype(np.float64))
        entities.append("quality/ok")
        reasons = _reasons(root, e, n_frames)
        if reasons is not None and (~ok).any():
            bad = np.flatnonzero(~ok)
            rr.send_columns("quality/reason", indexes=[rr.TimeColumn("frame", sequence=bad),
                                                       rr.TimeColumn("time", duration=t[bad])],
                            columns=rr.TextLog.columns(text=[reasons[i] or "flagged" for i in bad],
                                                       level=["WARN"] * len(bad)), recording=rec)
            entities.append("quality/reason")
    if rope_schema.LENGTH_PX in cols:
        _send_scalars(rr, rec, "rope/length_px", t, cols[rope_schema.LENGTH_PX][lo:hi, 0].astype(np.float64))
        entities.append("rope/length_px")
    if run is not None:
        entities += _log_predictions(rr, rec, root, e, run, t, px, units)
    return e, n_frames, entities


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


def _log_predictions(rr, rec, root: Path, episode: int, run: str, t: np.ndarray, px, units) -> list[str]:
    """Predictions of the run's model from every frame of the episode, drawn over the image."""
    import torch

    from gripflow.loaders import GraphDLODataset
    from gripflow.models.graphdlo import load_checkpoint, predict, read_run_config, run_features

    cfg = read_run_config(run)
    model = load_checkpoint(run)
    ds = GraphDLODataset(root, horizon=model.config.horizon, split="all", episodes=[episode],
                         features=run_features(cfg),
                         require_ok=False, partial_targets=True)  # a prediction needs only X^t and the actions
    with torch.no_grad():
        b = ds.__getitems__(np.arange(len(ds)))
        pred = predict(model, b).numpy()  # (W, T, N, 2) normalised
    first = int(np.flatnonzero(ds.episode_index == episode)[0])
    frames = ds.starts - first  # frame index in the episode of each window
    n_frames, horizon, n = len(t), model.config.horizon, model.config.n_nodes
    if units.calibration is None:
        raise ViewError(f"{root}: predictions are drawn over the image through the dataset's calibration, "
                        f"and this dataset records none (meta/calibration.json)")
    full = np.full((n_frames, horizon * n, 2), np.nan)
    full[frames] = units.to_px(pred).reshape(len(frames), horizon * n, 2)
    fade = np.repeat(np.linspace(1.0, 0.25, horizon), n)
    colours = np.repeat(order_colours(n)[None], horizon, 0).reshape(-1, 3)
    _send_points(rr, rec, "image/prediction", t, full, radius=2.5, colours=colours, fade=fade)
    out = ["image/prediction"]
    if px is not None:
        for k in (5, 10):
            if k > horizon:
                continue
            ahead = np.full((n_frames, n, 2), np.nan)
            ahead[: n_frames - k] = px[k:]
            _send_rope(rr, rec, f"image/truth_t{k}", t, ahead, radius=1.0 if k == 5 else 0.7)
            out.append(f"image/truth_t{k}")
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
            n_frames, entities = log_episode_file(rr, rec, src.path)
            ep = episode_index_of(src.path) if episode is None else episode
            ep = 0 if ep is None else ep
            bp = blueprint(True, False, False)
        else:
            ep, n_frames, entities = log_dataset_episode(rr, rec, src.path, episode, run)
            bp = blueprint("image/truth" in entities, run is not None, "quality/ok" in entities)
        rec.send_blueprint(bp)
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
