"""The competition's second task through the API: bring a rope to a target shape, one grasp-and-drag at a time.

A *move* is one primitive of the GraphDLO protocol: turn the claw across the rope at
node ``j``, travel above it, close on it at the plate, drag it in a straight line to
``goal`` over one transition (``poses_per_transition`` frames, at most
``episode.step_max_m``), let go and lift. Two planners choose the moves:

- :class:`GraphDLOPlanner`, model-predictive: every node's drag to its own target is a
  candidate, each scored by GraphDLO's prediction of the rope at the drag's end (mean node
  distance to the target); the best is the move (``search="cem"``: a cross-entropy search
  over each node's drag end instead; see the class for how the two compare).
- :class:`FarthestNodePlanner`, the heuristic: grasp the node farthest from its target and
  drag it there.

:func:`control_rope` runs a planner through a :class:`~gripflow.robots.client.RobotClient`
for a fixed number of moves, observing the rope's nodes after each (from ``gripflow serve``'s
truth: the labeller in the loop is for a real cell).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from gripflow.collectors import motion
from gripflow.datasets.cloudgripper import Normaliser
from gripflow.datasets.frames import GripperState
from gripflow.errors import CheckpointError

__all__ = ["SYMMETRIES", "FarthestNodePlanner", "GraphDLOPlanner", "RopeMove", "RopeRun", "control_rope", "move_poses",
           "node_error_mm"]


@dataclass(frozen=True)
class RopeMove:
    """Grasp node ``node`` and drag it to ``goal_m`` (2,) on the plate."""

    node: int
    goal_m: np.ndarray


@dataclass(frozen=True)
class RopeRun:
    """A controlled run: the node error (mm) to the target before and after each move, and the moves."""

    errors_mm: list
    moves: list

    @property
    def final_error_mm(self) -> float:
        return float(self.errors_mm[-1])


def node_error_mm(nodes_m: np.ndarray, target_m: np.ndarray) -> float:
    """Mean distance (mm) of the nodes (N, 2+) from the target's (N, 2+), on the plate."""
    d = np.asarray(nodes_m, np.float64)[:, :2] - np.asarray(target_m, np.float64)[:, :2]
    return float(np.linalg.norm(d, axis=1).mean() * 1000.0)


def _mean_distances(ropes_m: np.ndarray, target_m: np.ndarray) -> np.ndarray:
    """(B,) each predicted rope's (B, N, 2) mean node distance (m) from the target's (N, 2): a candidate's cost."""
    return np.linalg.norm(ropes_m - target_m[None], axis=2).mean(axis=1)


def _clip_goal(card, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The drag's end: at most ``step_max_m`` from its start, inside the commandable workspace."""
    d = np.asarray(goal, np.float64) - start
    length = float(np.linalg.norm(d))
    limit = card.episode.step_max_m
    if length > limit:
        d = d * (limit / length)
    b = motion.workspace_bounds(card)
    return np.clip(start + d, b[:, 0], b[:, 1])


def move_poses(card, pose: GripperState, nodes_m: np.ndarray, move: RopeMove) -> list[tuple[GripperState, str]]:
    """The move's poses, one per frame, from ``pose``: rotate, approach, close, drag, release (each a transition)."""
    g, ppt = card.gripper, card.episode.poses_per_transition
    theta = motion.grasp_angle(motion.local_heading(nodes_m[:, :2], move.node))
    ws = card.workspace  # a node seen through the camera can lie a hair past the walls: the command stays inside
    x = float(np.clip(nodes_m[move.node, 0], *ws.enclosure_x_m))
    y = float(np.clip(nodes_m[move.node, 1], *ws.enclosure_y_m))
    closed = min(1.0, 2 * card.rope.radius_m / g.max_opening_m)
    goal = _clip_goal(card, np.array([x, y]), move.goal_m)
    targets = [(replace(pose, z_m=g.lift_m, theta_rad=theta, opening=1.0), "rotate")]
    targets.append((replace(targets[-1][0], x_m=x, y_m=y), "approach"))
    targets.append((replace(targets[-1][0], z_m=0.0, opening=closed), "close"))
    targets.append((replace(targets[-1][0], x_m=float(goal[0]), y_m=float(goal[1])), "grasp"))
    targets.append((replace(targets[-1][0], z_m=g.lift_m, opening=1.0), "release"))
    out, here = [], pose
    for target, mode in targets:
        out += [(p, mode) for p in motion.interpolate(here, target, ppt)]
        here = target
    return out


#: The rope cell's mirror images, as (mirror x, mirror y, reverse the nodes): the enclosure is symmetric about
#: its centre lines and the rope is the same from either end (the tip's tape is only paint).
SYMMETRIES = tuple((fx, fy, rev) for fx in (False, True) for fy in (False, True) for rev in (False, True))


def _mirror_scene(rope: np.ndarray, grasp: np.ndarray, path: np.ndarray, theta: np.ndarray, view: tuple):
    """A scene's mirror image ``view``: rope (B, N, 2) and path (B, T, 2) normalised to the enclosure, grasp
    (B, N) one-hot, theta (B,) the claw's angle in [0, pi) (rad)."""
    fx, fy, rev = view
    rope, path = rope.copy(), path.copy()
    for axis, flip in ((0, fx), (1, fy)):
        if flip:
            rope[..., axis] = 1.0 - rope[..., axis]
            path[..., axis] = 1.0 - path[..., axis]
    if fx != fy:  # one mirror turns the claw's axis from theta to pi - theta
        theta = (math.pi - theta) % math.pi
    if rev:
        rope, grasp = rope[:, ::-1], grasp[:, ::-1]
    return rope, grasp, path, theta


def _unmirror_rope(rope: np.ndarray, view: tuple) -> np.ndarray:
    """A predicted rope (B, N, 2), normalised, in the mirror image ``view``, mapped back to the scene."""
    fx, fy, rev = view
    rope = rope[:, ::-1].copy() if rev else rope.copy()
    for axis, flip in ((0, fx), (1, fy)):
        if flip:
            rope[..., axis] = 1.0 - rope[..., axis]
    return rope


class FarthestNodePlanner:
    """The heuristic: grasp the node farthest from its target and drag it there (at most one step's length)."""

    name = "farthest-node"

    def __init__(self, card):
        self.card = card

    def plan(self, nodes_m: np.ndarray, target_m: np.ndarray, pose: GripperState) -> RopeMove:
        d = np.linalg.norm(nodes_m[:, :2] - target_m[:, :2], axis=1)
        j = int(np.argmax(d))
        return RopeMove(j, np.asarray(target_m[j, :2], np.float64))


class GraphDLOPlanner:
    """Model-predictive moves scored by GraphDLO's predicted rope.

    ``search="targets"`` (the default) scores one candidate per node, the drag that takes that node to
    its own target (at most a step's length), and moves the node whose drag GraphDLO predicts leaves
    the rope nearest the target: one batch through the model per move. ``search="cem"`` refines each
    node's drag end by a cross-entropy search under the same score (4 rounds of 32 samples a node).
    With ``symmetrise`` (the default) each prediction is the mean over the cell's 8 mirror images
    (:data:`SYMMETRIES`).

    On the API benchmark's 20 rope targets, 6 moves each (the heuristic: 2.97 mm), ``"targets"`` ends
    at 1.45 mm symmetrised and 1.47 mm with GraphDLO alone; over 60 targets (the heuristic: 2.40 mm),
    1.33 against 1.41 mm. A greedy oracle that simulates each candidate in the cell itself ends at 1.19
    and 1.08 mm. The symmetrised CEM search nearly ties on the 20 (1.47 mm) and does worse over the 60
    (1.42 mm); scoring two moves ahead did worse too. A wider search finds the drags whose predicted end
    the model gets most wrong, and the model's errors compound (``docs/api.md``).

    Parameters
    ----------
    run_dir : str or Path
        A ``gripflow train graphdlo`` run (its horizon is the drag's frames).
    card : Card
        The rope card (its enclosure normalises the model's inputs).
    search : {"targets", "cem"}
    symmetrise : bool
        Average GraphDLO's prediction over the cell's mirror images (8 model passes a candidate, one batch).
    population, iterations, elites : int
        The cross-entropy search's samples per node per round, rounds and elite count (``"cem"`` only).
    seed : int
    """

    name = "graphdlo-mpc"
    SEARCHES = ("targets", "cem")

    def __init__(self, run_dir, card, *, search: str = "targets", population: int = 32, iterations: int = 4,
                 elites: int = 6, seed: int = 0, symmetrise: bool = True):
        if search not in self.SEARCHES:
            raise ValueError(f"search must be one of {self.SEARCHES}, got {search!r}")
        self.search = search
        self.symmetrise = bool(symmetrise)
        import torch

        from gripflow.models.rope.graphdlo import load_checkpoint

        self.torch = torch
        self.model = load_checkpoint(run_dir).eval()
        self.card = card
        self.horizon = self.model.config.horizon
        if self.horizon != card.episode.poses_per_transition:
            raise CheckpointError(f"{run_dir}: GraphDLO predicts {self.horizon} frames, a drag is "
                                  f"{card.episode.poses_per_transition}; train it with --horizon "
                                  f"{card.episode.poses_per_transition}")
        ws = card.workspace
        self.lo = np.array([ws.enclosure_x_m[0], ws.enclosure_y_m[0]])
        self.span = np.array([ws.enclosure_x_m[1] - ws.enclosure_x_m[0], ws.enclosure_y_m[1] - ws.enclosure_y_m[0]])
        self.population, self.iterations, self.elites = population, iterations, elites
        self.rng = np.random.default_rng(seed)

    def _norm(self, xy: np.ndarray) -> np.ndarray:
        return (xy - self.lo) / self.span

    def predict_end(self, nodes_m: np.ndarray, node: np.ndarray, goal_m: np.ndarray) -> np.ndarray:
        """(B, N, 2) the rope (m) at the end of dragging node ``node[b]`` to ``goal_m[b]``, by GraphDLO.

        With ``symmetrise``, the mean of GraphDLO's predictions over the scene's 8 mirror images
        (:data:`SYMMETRIES`), each mapped back: the prediction then mirrors with the scene.
        """
        torch, card, t = self.torch, self.card, self.horizon
        b, n = len(node), len(nodes_m)
        g = card.gripper
        closed = min(1.0, 2 * card.rope.radius_m / g.max_opening_m)
        start = nodes_m[node, :2]  # (B, 2)
        goal = np.stack([_clip_goal(card, s, e) for s, e in zip(start, goal_m)])
        theta = np.array([motion.grasp_angle(motion.local_heading(nodes_m[:, :2], int(j))) for j in node])
        f = (np.arange(1, t + 1) / t)[None, :, None]
        path = start[:, None, :] + (goal - start)[:, None, :] * f  # (B, T, 2): the drag's poses
        path = np.concatenate([path, goal[:, None, :]], axis=1)  # a^{t+T}: the release's first pose
        opening = np.full((b, t + 1), closed)
        opening[:, -1] = closed + (1.0 - closed) / t
        z = np.zeros((b, t + 1))  # dragging on the plate; the release lifts as it opens
        z[:, -1] = 1.0 / t
        grasp = np.zeros((b, n))
        grasp[np.arange(b), node] = 1.0
        rope = np.repeat(self._norm(nodes_m[None, :, :2]), b, axis=0)
        views = SYMMETRIES if self.symmetrise else SYMMETRIES[:1]
        scenes = [_mirror_scene(rope, grasp, self._norm(path), theta, v) for v in views]
        x, held, xy, th = (np.concatenate(a) for a in zip(*scenes))
        actions = np.concatenate([xy, np.repeat((th / math.pi)[:, None, None], t + 1, axis=1)], axis=2)
        k = len(views)
        with torch.no_grad():
            x = torch.as_tensor(x, dtype=torch.float32)
            pred = self.model(x, torch.as_tensor(held, dtype=torch.float32),
                              torch.as_tensor(actions, dtype=torch.float32),
                              torch.as_tensor(np.tile(opening, (k, 1)), dtype=torch.float32),
                              torch.as_tensor(np.tile(z, (k, 1)), dtype=torch.float32) if self.model.config.z
                              else None,
                              x).numpy()  # planned between moves, the rope at rest: no motion over a frame
        ends = pred[:, -1].astype(np.float64).reshape(k, b, n, 2)
        end = np.mean([_unmirror_rope(e, v) for e, v in zip(ends, views)], axis=0)
        return end * self.span + self.lo

    def plan(self, nodes_m: np.ndarray, target_m: np.ndarray, pose: GripperState) -> RopeMove:
        n, k = len(nodes_m), self.population
        step = self.card.episode.step_max_m
        mu = np.asarray(target_m[:, :2], np.float64) - nodes_m[:, :2]  # each node's drag: start at its own error
        length = np.linalg.norm(mu, axis=1, keepdims=True)
        mu = np.where(length > step, mu * step / np.maximum(length, 1e-12), mu)
        target = np.asarray(target_m[:, :2], np.float64)
        if self.search == "targets":
            cost = _mean_distances(self.predict_end(nodes_m, np.arange(n), nodes_m[:, :2] + mu), target)
            j = int(np.argmin(cost))
            return RopeMove(j, nodes_m[j, :2] + mu[j])
        sigma = np.full((n, 2), step / 2)
        best = (math.inf, 0, nodes_m[0, :2])
        for _ in range(self.iterations):
            d = mu[:, None, :] + sigma[:, None, :] * self.rng.standard_normal((n, k, 2))
            d[:, 0] = mu  # the mean itself is always a candidate
            node = np.repeat(np.arange(n), k)
            goal = nodes_m[node, :2] + d.reshape(-1, 2)
            end = self.predict_end(nodes_m, node, goal)
            cost = _mean_distances(end, target).reshape(n, k)
            order = np.argsort(cost, axis=1)[:, :self.elites]
            elite = np.take_along_axis(d, order[:, :, None], axis=1)
            mu, sigma = elite.mean(axis=1), elite.std(axis=1) + 1e-4
            j, i = np.unravel_index(int(np.argmin(cost)), cost.shape)
            if cost[j, i] < best[0]:
                best = (float(cost[j, i]), int(j), nodes_m[j, :2] + d[j, i])
        return RopeMove(best[1], np.asarray(best[2], np.float64))


def control_rope(client, card, planner, target_m: np.ndarray, *, moves: int = 6, observe=None) -> RopeRun:
    """Bring the served rope towards ``target_m`` (N, 2+) with ``moves`` of ``planner``'s moves.

    ``observe()`` returns the rope's nodes (N, 2+) in metres; by default ``gripflow serve``'s truth.
    """
    norm = Normaliser.from_card(card)
    observe = observe or (lambda: client.truth()["arrays"]["rope/nodes_m"])
    state, _ = client.state()
    pose = norm.state_from_json(state)
    nodes = np.asarray(observe(), np.float64)
    errors, done = [node_error_mm(nodes, target_m)], []
    for _ in range(moves):
        move = planner.plan(nodes, np.asarray(target_m, np.float64), pose)
        for p, _mode in move_poses(card, pose, nodes, move):
            x, y = norm.to_norm(p.x_m, p.y_m)
            client.move(x, y, p.z_m / norm.lift_m, math.degrees(p.theta_rad), p.opening)
            pose = p
        nodes = np.asarray(observe(), np.float64)
        errors.append(node_error_mm(nodes, target_m))
        done.append(move)
    return RopeRun(errors, done)
