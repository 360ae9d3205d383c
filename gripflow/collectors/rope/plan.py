"""The GraphDLO collection protocol as a planner: random grasps and pushes of the rope, waypoint by waypoint.

The simulated rope workcell follows it with the simulator's rope; ``gripflow record``'s
``random-waypoints`` policy follows it over the platform's API. Both draw from the
same generator in the same order, so the same ``(card, seed, index)`` and the same
rope give the same waypoints.

Each waypoint is ``(target, mode, collide, action, node)``: the gripper's target pose,
what the motion is for, whether the fingers push the rope on the way, ``"grasp"``
(close on node ``node`` at the target), ``"release"`` (let go first) or ``None``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np

from gripflow.collectors import motion
from gripflow.collectors.rope.shape import START_BEND_RAD, sample_rope_shape
from gripflow.collectors.workcell import episode_rng
from gripflow.datasets.card_specs import Card
from gripflow.datasets.frames import GripperState

__all__ = ["RopePlanner", "episode_planner"]

_PUSH_TRIES = 20


class RopePlanner:
    """Plans an episode's waypoints from the rope's nodes.

    Parameters
    ----------
    card : Card
    rng : numpy.random.Generator
        The episode's generator; drawing :attr:`n_waypoints` is the planner's first draw.
    """

    def __init__(self, card: Card, rng: np.random.Generator):
        self.card, self.rng = card, rng
        #: waypoints in the episode
        self.n_waypoints = int(rng.integers(card.episode.waypoints_min, card.episode.waypoints_max + 1))

    def next_plan(self, pose: GripperState, nodes_m: np.ndarray, centre_m: np.ndarray) -> Iterator[tuple]:
        """The next grasp or push: waypoints from ``pose``, for the rope with nodes (N, 3) and centreline (L, 3)."""
        if self.rng.random() < self.card.episode.push_share:
            return self._push_plan(pose, nodes_m, centre_m)
        return self._grasp_plan(pose, nodes_m)

    def _grasp_plan(self, pose: GripperState, nodes: np.ndarray):
        """Rotate, move to node i_g, close on it, follow random waypoints, release."""
        ep, g = self.card.episode, self.card.gripper
        i_g = int(self.rng.integers(0, self.card.rope.gt_nodes))
        theta_g = motion.grasp_angle(motion.local_heading(nodes[:, :2], i_g))
        x, y = float(nodes[i_g, 0]), float(nodes[i_g, 1])
        closed = min(1.0, 2 * self.card.rope.radius_m / g.max_opening_m)
        rotated = replace(pose, z_m=g.lift_m, theta_rad=theta_g, opening=1.0)
        yield rotated, "rotate", False, None, -1
        above = replace(rotated, x_m=x, y_m=y)
        yield above, "approach", False, None, -1
        pose = replace(above, z_m=0.0, opening=closed)
        yield pose, "close", False, "grasp", i_g
        for _ in range(int(self.rng.integers(ep.grasp_waypoints_min, ep.grasp_waypoints_max + 1))):
            pose = motion.random_step(self.rng, pose, self.card)
            yield pose, "grasp", False, None, i_g
        yield replace(pose, z_m=g.lift_m, opening=1.0), "release", False, "release", -1

    def _push_start(self, nodes: np.ndarray, centre_m: np.ndarray, bounds: np.ndarray):
        """A node, push direction and clear start point beside the rope, or None when none is clear."""
        g, r = self.card.gripper, self.card.rope.radius_m
        clearance = r + 0.5 * np.hypot(g.finger_length_m, 2 * g.finger_width_m) + 0.003
        centre = centre_m[:, :2]
        for _ in range(_PUSH_TRIES):
            i = int(self.rng.integers(0, self.card.rope.gt_nodes))
            normal = motion.local_heading(nodes[:, :2], i) + math.pi / 2 * (1 if self.rng.random() < 0.5 else -1)
            direction = np.array([math.cos(normal), math.sin(normal)])
            start = np.clip(nodes[i, :2] - direction * (clearance + 0.004), bounds[:, 0], bounds[:, 1])
            if np.linalg.norm(centre - start, axis=1).min() > clearance:
                return normal, start
        return None

    def _push_plan(self, pose: GripperState, nodes: np.ndarray, centre_m: np.ndarray):
        """Lower the closed gripper beside the rope and push through it (a grasp if no start is clear)."""
        ep, g, r = self.card.episode, self.card.gripper, self.card.rope.radius_m
        # pushes stay far enough from the walls that the rope in front is never crushed into one
        b = motion.workspace_bounds(self.card) + np.array([1.0, -1.0]) * (2 * r + g.finger_width_m)
        found = self._push_start(nodes, centre_m, b)
        if found is None:
            yield from self._grasp_plan(pose, nodes)
            return
        normal, start = found
        theta = motion.grasp_angle(normal + math.pi / 2)
        above = replace(pose, x_m=float(start[0]), y_m=float(start[1]), z_m=g.lift_m, theta_rad=theta, opening=0.0)
        yield above, "approach", False, None, -1
        pose = replace(above, z_m=0.0)
        yield pose, "lower", True, None, -1
        for _ in range(int(self.rng.integers(1, 4))):
            dist = self.rng.uniform(0.4, 1.0) * ep.step_max_m
            heading = normal + self.rng.normal(0.0, 0.25)
            x = float(np.clip(pose.x_m + dist * math.cos(heading), *b[0]))
            y = float(np.clip(pose.y_m + dist * math.sin(heading), *b[1]))
            pose = replace(pose, x_m=x, y_m=y)
            yield pose, "push", True, None, -1
        yield replace(pose, z_m=g.lift_m, opening=1.0), "lift", False, None, -1


def episode_planner(card: Card, seed: int, index: int) -> RopePlanner:
    """The planner of episode ``index``, its generator where the workcell's is after drawing the start shape."""
    rng = episode_rng(seed, index, 0)
    sample_rope_shape(card, rng, max_bend_rad=START_BEND_RAD)
    return RopePlanner(card, rng)
