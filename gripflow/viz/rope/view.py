"""Rope episodes and datasets in the viewer: labelled nodes and the rope teal→gold by node order, simulator
truth, the grasped node, the rope's length, and GraphDLO's predictions fading with the horizon.

Entities: ``image/nodes``, ``image/rope`` (labelled), ``image/truth`` (simulator), ``image/grasped``,
``world/nodes``, ``world/rope``, ``world/truth`` (mm), ``rope/length_px``; with ``--run``,
``image/prediction`` (t+1…t+T) and ``image/truth_t5``, ``image/truth_t10`` (the labelled rope ahead).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gripflow.datasets.rope import schema
from gripflow.errors import ViewError
from gripflow.viz.layer import ViewLayer
from gripflow.viz.rerun_columns import order_colours, send_chain, send_points, send_scalars

__all__ = ["RopeView"]


def _flat_nodes(cols: dict, key: str, lo: int, hi: int) -> np.ndarray | None:
    if key not in cols:
        return None
    v = cols[key][lo:hi]
    return v.reshape(len(v), -1, 2).astype(np.float64)


def _stack(rows: list[np.ndarray], dims: int) -> np.ndarray:
    n = max(len(p) for p in rows)
    return np.stack([p[:, :dims] if len(p) == n else np.full((n, dims), np.nan) for p in rows])


class RopeView(ViewLayer):
    kind = "rope"
    features = (schema.NODES, schema.NODES_PX, schema.SIM_NODES_PX, schema.SIM_NODES, schema.GRASP_NODE,
                schema.LENGTH_PX)

    def episode(self, rr, rec, t, sims, camera) -> list[str]:
        truth_px = [s.get("rope/nodes_px", np.full((0, 2), np.nan)) for s in sims]
        if not truth_px or not truth_px[0].size:
            return []
        px = _stack(truth_px, 2)
        m = _stack([s.get("rope/nodes_m", np.full((0, 3), np.nan)) for s in sims], 2) * 1000.0
        send_points(rr, rec, "image/truth", t, px, radius=3.0)
        send_chain(rr, rec, "image/rope", t, px, radius=1.5)
        send_points(rr, rec, "world/truth", t, m, radius=1.5)
        send_chain(rr, rec, "world/rope", t, m, radius=0.8)
        return ["image/truth", "image/rope", "world/truth", "world/rope"]

    def dataset(self, rr, rec, cols, lo, hi, t, units) -> list[str]:
        entities = []
        n_frames = hi - lo
        px = _flat_nodes(cols, schema.NODES_PX, lo, hi)
        if px is not None:
            send_points(rr, rec, "image/nodes", t, px, radius=3.0)
            send_chain(rr, rec, "image/rope", t, px, radius=1.5)
            entities += ["image/nodes", "image/rope"]
        truth = _flat_nodes(cols, schema.SIM_NODES_PX, lo, hi)
        if truth is not None:
            send_points(rr, rec, "image/truth", t, truth, radius=2.0, colours=[255, 255, 255])
            entities.append("image/truth")
        norm = _flat_nodes(cols, schema.NODES, lo, hi)
        world = units.to_m(norm) * 1000 if norm is not None and units.x_m is not None else None
        if world is not None:
            send_points(rr, rec, "world/nodes", t, world, radius=1.5)
            send_chain(rr, rec, "world/rope", t, world, radius=0.8)
            entities += ["world/nodes", "world/rope"]
            sim = _flat_nodes(cols, schema.SIM_NODES, lo, hi)
            if sim is not None:
                send_points(rr, rec, "world/truth", t, units.to_m(sim) * 1000, radius=1.0, colours=[255, 255, 255])
                entities.append("world/truth")
        if schema.GRASP_NODE in cols and px is not None:
            g = cols[schema.GRASP_NODE][lo:hi, 0]
            held = np.full((n_frames, 1, 2), np.nan)
            sel = g >= 0
            held[sel, 0] = px[np.flatnonzero(sel), g[sel]]
            send_points(rr, rec, "image/grasped", t, held, radius=7.0, colours=[255, 60, 200])
            entities.append("image/grasped")
        if schema.LENGTH_PX in cols:
            send_scalars(rr, rec, "rope/length_px", t, cols[schema.LENGTH_PX][lo:hi, 0].astype(np.float64))
            entities.append("rope/length_px")
        return entities

    def predictions(self, rr, rec, root: Path, episode: int, run: str, t, cols, lo, hi, units) -> list[str]:
        """Predictions of the run's GraphDLO from every frame of the episode, drawn over the image."""
        import torch

        from gripflow.loaders import GraphDLODataset
        from gripflow.models.rope.graphdlo import load_checkpoint, predict, read_run_config, run_features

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
        send_points(rr, rec, "image/prediction", t, full, radius=2.5, colours=colours, fade=fade)
        out = ["image/prediction"]
        px = _flat_nodes(cols, schema.NODES_PX, lo, hi)
        if px is not None:
            for k in (5, 10):
                if k > horizon:
                    continue
                ahead = np.full((n_frames, n, 2), np.nan)
                ahead[: n_frames - k] = px[k:]
                send_chain(rr, rec, f"image/truth_t{k}", t, ahead, radius=1.0 if k == 5 else 0.7)
                out.append(f"image/truth_t{k}")
        return out

    def series(self) -> list[tuple[str, str]]:
        return [("rope", "rope length (px)")]
