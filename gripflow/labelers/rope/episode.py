"""Labelling a whole rope episode: every frame's rope nodes, quality, gripper state and action, as arrays.

The result, an :class:`~gripflow.labelers.labels.EpisodeLabels`, holds flat
arrays named as the rope schema's features (:mod:`gripflow.datasets.rope.schema`).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from gripflow.datasets.card import card_from_dict
from gripflow.datasets.cloudgripper import lift_m
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.rope import schema as rope_schema
from gripflow.errors import EpisodeError
from gripflow.labelers.labeller import frames_with_images
from gripflow.labelers.labels import EpisodeLabels, Normaliser
from gripflow.labelers.rope.nodes import RopeLabel, RopeParams, anchor_of
from gripflow.labelers.rope.sequence import SequenceLabeller
from gripflow.labelers.rope.world import lift_to_height, to_world

__all__ = ["LABELLER_VERSION", "label_episode"]

#: Bump when the labels the same inputs give change: cached labels of another version are relabelled.
LABELLER_VERSION = "rope/6"  # 2: nodes lifted to the rope's axis (parallax); 3: fingers, crossings, anchor,
# mask repair; 4: the action's z; 5: streaks of flagged frames read again backwards; 6: close crossings read apart

GRASP_RADIUS_M = 0.008  # the closed gripper holds the node within this distance
CLOSED_OPENING = 0.5


def _grasp_node(state, nodes_m: np.ndarray, held: int) -> int:
    """The node the closed gripper holds (kept while it stays closed), or -1."""
    if state is None or state.opening > CLOSED_OPENING or state.z_m > 1e-3 or not np.all(np.isfinite(nodes_m)):
        return -1
    if held >= 0:
        return held
    d = np.linalg.norm(nodes_m - [state.x_m, state.y_m], axis=1)
    i = int(np.argmin(d))
    return i if d[i] <= GRASP_RADIUS_M else -1


def _next_poses(states: list, waypoints: list, heights: list) -> list:
    """``action`` at frame t: the commanded next pose (x, y, theta, z), i.e. the gripper pose of frame t+1.

    The robot moves through its intermediate poses one per frame, so the next
    frame's pose is what was commanded; where it is unknown (the last frame, a
    missing state) the current waypoint stands in, at the current height.
    """
    out = []
    for t in range(len(states)):
        nxt = [*states[t + 1][:3], heights[t + 1]] if t + 1 < len(states) else [np.nan] * 4
        out.append(list(nxt) if np.all(np.isfinite(nxt)) else [*waypoints[t], heights[t]])
    return out


def label_episode(path: str | Path, calibration, *, params: RopeParams | None = None,
                  images=None) -> EpisodeLabels:
    """Label every frame of one episode file.

    A frame whose image cannot be decoded is flagged ("unreadable image") and the
    episode goes on. ``images(image)``, when given, hears every frame's decoded BGR
    image in order (None for one that cannot be decoded). Simulator truth, when the file has it, is carried along as
    ``sim.*`` features for evaluation, never used for the labels.
    """
    with open_episode(path) as ep:
        card = card_from_dict(ep.header.card)
        params = params or RopeParams.from_card(card)
        norm = Normaliser.from_card(card)
        camera_m = ep.header.camera.position_m
        n = params.n_nodes

        def placed(label: RopeLabel, prev: RopeLabel | None):
            """The label's nodes in the world (flagged where they leave the calibrated region)."""
            extrapolated = 0
            if np.isfinite(label.nodes_px).all():
                # the rope can lie closer to a wall than the cube could go: reach two grid cells past the grid
                look = to_world(calibration, label.nodes_px)
                # the rope's axis lies one radius above the plate the calibration maps onto
                world = lift_to_height(np.asarray(look), camera_m, card.rope.radius_m)
                extrapolated = look.n_extrapolated
            else:
                world = np.full((n, 2), np.nan)
            outside = int((~np.isfinite(world).all(axis=1)).sum())
            if label.ok and outside:
                anchor, age = anchor_of(prev)
                label = replace(label, ok=False, reason=f"{outside} nodes outside the calibrated region",
                                path_px=None, width_px=0.0, anchor_nodes_px=anchor, anchor_age=age,
                                touching=(False, False))
            return label, (world, extrapolated)

        # every frame in order; a streak of flagged frames is read again from the frame that passes after it
        seq = SequenceLabeller(params, calibration, check=placed)
        labels, frames = {}, []
        for frame, image, unreadable in frames_with_images(ep, images):
            for k, label, extra in seq.push(image, unreadable):  # an image label_frame refuses is flagged unreadable
                labels[k] = (label, extra)
            frames.append((frame.gripper, frame.command, frame.sim.get("rope/nodes_m"), frame.sim.get("rope/nodes_px")))
        cols = {k: [] for k in (rope_schema.STATE, rope_schema.NODES, rope_schema.NODES_PX,
                                rope_schema.GRASP_NODE, rope_schema.ACTION, rope_schema.WAYPOINT, rope_schema.OK,
                                rope_schema.LENGTH_PX, rope_schema.EXTRAPOLATED)}
        sim_nodes, sim_px, reasons, heights = [], [], [], []
        lift = lift_m(card)
        held = -1
        for t, (g, c, truth_m, truth_px) in enumerate(frames):
            label, (world, extrapolated) = labels[t]
            held = _grasp_node(g, world, held)
            state = [np.nan] * 4 if g is None else [*norm.xy([g.x_m, g.y_m]), norm.theta(g.theta_rad), g.opening]
            # the platform's z_norm; without a state, the command's height stands in
            heights.append(g.z_m / lift if g is not None else (c.z_m / lift if c else np.nan))
            waypoint = [np.nan] * 3 if c is None else [*norm.xy([c.x_m, c.y_m]), norm.theta(c.theta_rad)]
            cols[rope_schema.STATE].append(state)
            cols[rope_schema.NODES].append(norm.xy(world).ravel())
            cols[rope_schema.NODES_PX].append(label.nodes_px.ravel())
            cols[rope_schema.GRASP_NODE].append([held])
            cols[rope_schema.WAYPOINT].append(waypoint)
            cols[rope_schema.OK].append([label.ok])
            cols[rope_schema.LENGTH_PX].append([label.length_px])
            cols[rope_schema.EXTRAPOLATED].append([extrapolated])
            reasons.append(label.reason)
            if truth_m is not None:
                sim_nodes.append(norm.xy(truth_m[:, :2]).ravel())
                sim_px.append(truth_px.ravel())
        if not reasons:
            raise EpisodeError(path, "the episode has no frames (only metadata); nothing to label")
        cols[rope_schema.ACTION] = _next_poses(cols[rope_schema.STATE], cols[rope_schema.WAYPOINT], heights)
        dtypes = {rope_schema.GRASP_NODE: np.int64, rope_schema.OK: np.bool_, rope_schema.EXTRAPOLATED: np.int64}
        arrays = {k: np.asarray(v, dtype=dtypes.get(k, np.float32)) for k, v in cols.items()}
        if sim_nodes and len(sim_nodes) == len(reasons):
            arrays[rope_schema.SIM_NODES] = np.asarray(sim_nodes, np.float32)
            arrays[rope_schema.SIM_NODES_PX] = np.asarray(sim_px, np.float32)
        return EpisodeLabels(str(path), card.name, ep.header.fps, arrays, reasons)
