"""What ``gripflow record`` does with a robot: policies that turn observations into commanded poses.

A policy yields :class:`Step` records, each one commanded pose and one recorded
frame. It plans from :class:`Observation` records (the robot's state, and the
simulator's truth when ``--with-truth`` asks ``gripflow serve`` for it).

Policies by name (:func:`make_policy`):

``random-waypoints``
    The GraphDLO protocol ``gripflow collect`` follows on rope cards: random grasps and pushes,
    every waypoint reached in ``poses_per_transition`` frames. It plans from the rope's nodes, so
    it needs ``--with-truth``; against ``gripflow serve`` with the same seed it records the
    episode ``collect`` records.
``calibration-grid``
    The red-cube grid of the calibration card, one frame per point, for ``gripflow calibrate``.
``replay:EPISODE.mcap``
    A recorded episode's poses and commands, frame by frame.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.collectors import motion
from gripflow.collectors.calibration.workcell import grid_points
from gripflow.collectors.rope.plan import episode_planner
from gripflow.datasets.frames import GripperCommand, GripperState
from gripflow.errors import CollectError

__all__ = ["POLICIES", "Observation", "Policy", "Step", "make_policy"]

POLICIES = ("random-waypoints", "calibration-grid", "replay:EPISODE.mcap")


@dataclass(frozen=True)
class Observation:
    """What the recorder knows after a frame: the reported state and, with ``--with-truth``, the truth."""

    state: GripperState
    truth: Mapping[str, np.ndarray] | None = None
    violation: str = ""


@dataclass(frozen=True)
class Step:
    """One commanded pose (recorded as one frame) and the waypoint it belongs to."""

    target: GripperState
    command: GripperCommand


class Policy:
    """A policy: :meth:`steps` yields the episode's steps, calling ``observe()`` for the latest observation."""

    name = ""
    needs_truth = False
    kinds: tuple[str, ...] = ()

    def check(self, card, with_truth: bool) -> None:
        """Refuse a card or a set-up this policy cannot drive, before any episode starts."""
        if self.kinds and card.kind not in self.kinds:
            raise CollectError(f"policy {self.name!r} drives {' and '.join(self.kinds)} cards; the card is "
                               f"{card.name!r} ({card.kind})")
        if self.needs_truth and not with_truth:
            raise CollectError(f"policy {self.name!r} plans from the simulator's truth: pass --with-truth "
                               "(gripflow serve only)")

    def steps(self, card, seed: int, index: int, start: GripperState,
              observe: Callable[[], Observation]) -> Iterator[Step]:
        raise NotImplementedError


class RandomWaypoints(Policy):
    name = "random-waypoints"
    needs_truth = True
    kinds = ("rope",)

    def steps(self, card, seed, index, start, observe):
        planner = episode_planner(card, seed, index)
        pose = start
        wp = 0
        while wp < planner.n_waypoints:
            obs = observe()
            if obs.violation:
                return
            plan = planner.next_plan(pose, obs.truth["rope/nodes_m"], obs.truth["rope/centreline_m"])
            for target, mode, _collide, _action, _node in plan:
                if wp >= planner.n_waypoints or observe().violation:
                    return
                command = GripperCommand(target.x_m, target.y_m, target.z_m, target.theta_rad, target.opening, wp, mode)
                for p in motion.interpolate(pose, target, card.episode.poses_per_transition):
                    yield Step(p, command)
                    if observe().violation:
                        return
                pose = target
                wp += 1


class CalibrationGrid(Policy):
    name = "calibration-grid"
    kinds = ("calibration",)

    def steps(self, card, seed, index, start, observe):
        opening = min(1.0, card.calibration.cube_size_m / card.gripper.max_opening_m)
        xy, _ = grid_points(card)
        for k, (x, y) in enumerate(xy):
            target = GripperState(float(x), float(y), 0.0, 0.0, opening)
            yield Step(target, GripperCommand(target.x_m, target.y_m, 0.0, 0.0, opening, k, "calibrate"))


class Replay(Policy):
    """The poses and commands of a recorded episode, one step per frame."""

    def __init__(self, path: str):
        from gripflow.datasets.episode_reader import open_episode

        self.path = Path(path)
        self.name = f"replay:{path}"
        with open_episode(self.path) as ep:
            self.kind = ep.header.kind
            self.frames = [(f.gripper, f.command) for f in ep.frames()]
        if not self.frames or any(g is None for g, _ in self.frames):
            raise CollectError(f"{self.path}: replay needs an episode whose every frame has /gripper/state")
        self.kinds = (self.kind,)

    def steps(self, card, seed, index, start, observe):
        for k, (g, c) in enumerate(self.frames):
            yield Step(g, c or GripperCommand(g.x_m, g.y_m, g.z_m, g.theta_rad, g.opening, k, "replay"))


def make_policy(name: str) -> Policy:
    """The policy called ``name`` (see the module's list).

    Raises
    ------
    CollectError
        For an unknown name, naming the known ones.
    """
    if name.startswith("replay:"):
        path = name[len("replay:"):]
        if not path:
            raise CollectError("--policy replay: needs a file, as in replay:data/episodes/episode_000000.mcap")
        return Replay(path)
    known = {"random-waypoints": RandomWaypoints, "calibration-grid": CalibrationGrid}
    if name not in known:
        raise CollectError(f"unknown --policy {name!r}; choose one of {', '.join(POLICIES)} (rope-shape-mpc and "
                           "push-mpc are not built yet)")
    return known[name]()
