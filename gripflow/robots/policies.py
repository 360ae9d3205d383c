"""What ``gripflow record`` does with a robot: policies that turn observations into commanded poses.

A policy yields :class:`Step` records, each one commanded pose and one recorded
frame. It plans from :class:`Observation` records (the robot's state, and the
simulator's truth when ``--with-truth`` asks ``gripflow serve`` for it).

Policies by name (:func:`make_policy`):

``random-waypoints``
    The GraphDLO protocol ``gripflow collect`` follows on rope cards: random grasps and pushes,
    every waypoint reached in ``poses_per_transition`` frames. It plans from the rope's nodes:
    seen through the camera with ``--calibration`` (the rope labeller in the loop,
    :class:`~gripflow.robots.sight.RopeSight`: what a real cell needs), or ``gripflow serve``'s
    truth with ``--with-truth`` alone; then, against the same seed, it records the episode
    ``collect`` records.
``calibration-grid``
    The red-cube grid of the calibration card, one frame per point, for ``gripflow calibrate``.
``replay:EPISODE.mcap``
    A recorded episode's poses and commands, frame by frame.
``push-mpc``
    The competition's first task: start the server's evaluation, push the object to its target
    with the push issue's model-predictive pusher (``model``: ``analytic`` or a ``gripflow train
    push`` run), seeing it through the push labeller's pose fit (``calibration``), until the run's
    ``max_duration_seconds`` are over (``eval/start`` says; 120 s when it does not); a frame per
    gantry move and one per camera frame while it waits.
``rope-shape-mpc``
    The competition's second task: ``moves`` grasp-and-drags chosen by GraphDLO's planner
    (``model``: a ``gripflow train graphdlo`` run) towards a target shape (``target``: an
    ``.npy`` of the nodes, (N, 2) or (N, 3) metres); it sees the nodes as ``random-waypoints`` does.

The rope policies see the rope before each plan. A frame the labeller flags is not planned
from: the gripper holds still for another frame (``look`` in the command's mode), up to
:data:`~gripflow.robots.sight.LOOK_FRAMES`. Then ``random-waypoints`` plans from points along
the rope's mask (its random grasps and pushes need no node order), and ``rope-shape-mpc`` ends
the episode ``unseen`` with the labeller's reason.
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
from gripflow.errors import CollectError, RopeUnseen

__all__ = ["POLICIES", "Observation", "Policy", "Step", "make_policy"]

POLICIES = ("random-waypoints", "calibration-grid", "replay:EPISODE.mcap", "push-mpc", "rope-shape-mpc")


@dataclass(frozen=True)
class Observation:
    """What the recorder knows after a frame: the reported state and, with ``--with-truth``, the truth."""

    state: GripperState
    truth: Mapping[str, np.ndarray] | None = None
    violation: str = ""
    jpeg: bytes | None = None  # the base image of the last frame (None before the first)
    t_s: float | None = None  # its time on the server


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
              observe: Callable[[], Observation], client=None) -> Iterator[Step]:
        """The episode's steps from ``start``; ``client`` is the robot's, for a policy that asks more of it."""
        raise NotImplementedError


class _RopePolicy(Policy):
    """A rope policy: it plans from the rope's nodes, seen through the camera or taken from the truth."""

    kinds = ("rope",)

    def __init__(self, calibration: str | None = None):
        from gripflow.labelers.calibration.lookup import load_calibration

        self.calibration = load_calibration(calibration) if calibration else None
        self.sight = None

    def check(self, card, with_truth):
        super().check(card, with_truth)
        if self.calibration is None and not with_truth:
            raise CollectError(f"policy {self.name!r} plans from the rope's nodes: pass --calibration FILE (from "
                               "`gripflow calibrate` on a red-cube run of this cell) to see them through the camera, "
                               "or --with-truth to take them from gripflow serve's truth")

    def _start(self, card):
        """A new episode: a fresh rope labeller when the policy sees through the camera."""
        if self.calibration is not None:
            from gripflow.robots.sight import RopeSight

            if self.sight is None or self.sight.card is not card:
                self.sight = RopeSight(card, self.calibration)
            self.sight.reset()

    def _follow(self, observe):
        """``observe`` that also shows each new frame, once, to the rope labeller (it follows the rope frame by
        frame); the recorder makes a new :class:`Observation` per frame."""
        if self.sight is None:
            return observe
        last = [None]

        def seen():
            obs = observe()
            if obs is not last[0]:
                last[0] = obs
                self.sight.see(obs.jpeg)
            return obs
        return seen

    #: whether points along the rope's mask will do when the labeller cannot read the rope (their order unknown)
    rough_ok = False

    def _look(self, pose: GripperState, wp: int, observe) -> Iterator:
        """The rope's nodes (N, 3) and centreline (K, 3), metres; yields still frames while the labeller cannot
        read it (the caller ``yield from``s this). When the frame after the ``LOOK_FRAMES``-th still one is
        unreadable too, a policy with :attr:`rough_ok` goes on from :meth:`RopeSight.rough`'s points on the
        rope; the others, or when there are none, raise :class:`RopeUnseen`."""
        from gripflow.robots.sight import LOOK_FRAMES

        if self.sight is None:
            truth = observe().truth
            return truth["rope/nodes_m"], truth["rope/centreline_m"]
        for looked in range(LOOK_FRAMES + 1):
            observe()
            view = self.sight.latest
            if view.ok:
                return view.nodes_m, view.centreline_m
            if looked < LOOK_FRAMES:
                yield Step(pose, GripperCommand(pose.x_m, pose.y_m, pose.z_m, pose.theta_rad, pose.opening, wp,
                                                "look"))
        rough = self.sight.rough() if self.rough_ok else None
        if rough is not None:
            return rough
        raise RopeUnseen(f"the rope labeller could not read the rope, holding still for {LOOK_FRAMES} frames "
                         f"({view.reason})")


class RandomWaypoints(_RopePolicy):
    name = "random-waypoints"
    rough_ok = True  # its grasps and pushes need points on the rope, not which node each is

    def steps(self, card, seed, index, start, observe, client=None):
        self._start(card)
        observe = self._follow(observe)
        planner = episode_planner(card, seed, index)
        pose = start
        wp = 0
        while wp < planner.n_waypoints:
            obs = observe()
            if obs.violation:
                return
            nodes, centre = yield from self._look(pose, wp, observe)
            plan = planner.next_plan(pose, nodes, centre)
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

    def steps(self, card, seed, index, start, observe, client=None):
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

    def steps(self, card, seed, index, start, observe, client=None):
        for k, (g, c) in enumerate(self.frames):
            yield Step(g, c or GripperCommand(g.x_m, g.y_m, g.z_m, g.theta_rad, g.opening, k, "replay"))


class PushMPC(Policy):
    """Push the object to the evaluation's target with the model-predictive pusher, for the run's length."""

    name = "push-mpc"
    kinds = ("push",)

    def __init__(self, calibration: str | None, model: str | None = None):
        from gripflow.labelers.calibration.lookup import load_calibration

        if not calibration:
            raise CollectError("--policy push-mpc sees the object through the push labeller's pose fit: pass "
                               "--calibration FILE (from `gripflow calibrate` on a red-cube run of this cell)")
        self.calibration = load_calibration(calibration)
        self.model = model or "analytic"
        self._net = None

    def check(self, card, with_truth):
        super().check(card, with_truth)
        if self.model != "analytic" and self._net is None:
            from gripflow.models.push.evaluate import load_push_run

            self._net = load_push_run(self.model)[2]  # a bad run is refused before the evaluation starts

    def _pusher(self, card):
        from gripflow.loaders.push.windows import PushMeta
        from gripflow.models.push.evaluate import analytic_twist_fn, load_push_run, net_twist_fn
        from gripflow.models.push.mpc import MPCPusher

        meta = PushMeta.from_card(card)
        if self.model == "analytic":
            return MPCPusher(meta, card.name, lambda w: analytic_twist_fn(w, {card.name: meta}))
        net = self._net if self._net is not None else load_push_run(self.model)[2]
        return MPCPusher(meta, card.name, lambda w: net_twist_fn(net, w, {card.name: meta}))

    def steps(self, card, seed, index, start, observe, client=None):
        import cv2

        from gripflow.datasets.push.score import HORIZON_S
        from gripflow.robots.push import detector, push_poses, target_pose_from_eval

        started = client.eval_start()
        horizon_s = _duration_s(started, HORIZON_S)  # the evaluation's own length, when it says
        target = target_pose_from_eval(client.eval_target(), card)
        pusher, detect = self._pusher(card), detector(card, self.calibration)
        pose, wp, seen, t0 = start, 0, [], None
        while True:
            obs = observe()
            if obs.jpeg is not None:
                t0 = obs.t_s if t0 is None else t0
                if obs.t_s - t0 >= horizon_s:
                    return
                found = detect(cv2.imdecode(np.frombuffer(obs.jpeg, np.uint8), cv2.IMREAD_COLOR))
                seen.append((obs.t_s, found))
                push = pusher(found, target, seen) if found is not None else None
                if push is not None:
                    for target_pose, mode in push_poses(card, push):
                        yield Step(target_pose, GripperCommand(target_pose.x_m, target_pose.y_m, target_pose.z_m,
                                                               target_pose.theta_rad, 0.0, wp, mode))
                        pose = target_pose
                    wp += 1
                    continue
            yield Step(pose, GripperCommand(pose.x_m, pose.y_m, pose.z_m, pose.theta_rad, pose.opening, wp, "hold"))


MAX_EVAL_S = 3600.0  # an evaluation that says it lasts longer than an hour is not believed


def _duration_s(started, default_s: float) -> float:
    """``eval/start``'s ``max_duration_seconds`` (a number of seconds, at most an hour), else ``default_s``."""
    value = started.get("max_duration_seconds") if isinstance(started, dict) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return default_s
    return float(value) if 0 < value <= MAX_EVAL_S else default_s


class RopeShapeMPC(_RopePolicy):
    """GraphDLO's model-predictive grasp-and-drags towards a target shape."""

    name = "rope-shape-mpc"

    def __init__(self, model: str | None, target: str | None, moves: int = 6, calibration: str | None = None,
                 search: str = "targets"):
        super().__init__(calibration)
        from gripflow.robots.rope_control import GraphDLOPlanner

        if search not in GraphDLOPlanner.SEARCHES:
            raise CollectError(f"--search {search!r}: choose one of {', '.join(GraphDLOPlanner.SEARCHES)}")
        self.search = search
        if not model or not target:
            raise CollectError("--policy rope-shape-mpc needs --model RUN (a `gripflow train graphdlo` run) and "
                               "--target NODES.npy (the target shape's nodes, (N, 2) or (N, 3) metres)")
        try:
            shape = np.load(target, allow_pickle=False)
        except Exception as exc:  # missing, empty, an .npz, a pickle: all the same to the user
            raise CollectError(f"{target}: cannot read the target shape as an .npy array ({type(exc).__name__}: "
                               f"{exc})") from None
        if (not isinstance(shape, np.ndarray) or shape.dtype.kind not in "iuf" or shape.ndim != 2
                or shape.shape[1] not in (2, 3) or not np.isfinite(shape).all()):
            raise CollectError(f"{target}: a target shape is an (N, 2) or (N, 3) array of finite metres, got "
                               f"{getattr(shape, 'shape', '?')} {getattr(shape, 'dtype', '')}")
        self.model, self.target, self.moves = model, shape.astype(np.float64), int(moves)
        self.planner = None

    def check(self, card, with_truth):
        from gripflow.robots.rope_control import GraphDLOPlanner

        super().check(card, with_truth)
        if len(self.target) != card.rope.gt_nodes:
            raise CollectError(f"the target shape has {len(self.target)} nodes, card {card.name!r}'s rope "
                               f"{card.rope.gt_nodes}")
        self.planner = GraphDLOPlanner(self.model, card, search=self.search)  # a bad run is refused here

    def steps(self, card, seed, index, start, observe, client=None):
        from gripflow.robots.rope_control import move_poses

        if self.planner is None:
            self.check(card, self.calibration is None)
        planner = self.planner
        planner.rng = np.random.default_rng([seed, index])
        self._start(card)
        observe = self._follow(observe)
        pose = start
        for wp in range(self.moves):
            nodes, _ = yield from self._look(pose, wp, observe)
            move = planner.plan(nodes, self.target, pose)
            for p, mode in move_poses(card, pose, nodes, move):
                yield Step(p, GripperCommand(p.x_m, p.y_m, p.z_m, p.theta_rad, p.opening, wp, mode))
                pose = p
                observe()  # the labeller follows the rope through every frame of the move


def make_policy(name: str, *, calibration: str | None = None, model: str | None = None, target: str | None = None,
                moves: int = 6, search: str = "targets") -> Policy:
    """The policy called ``name`` (see the module's list), with the options the MPC policies take.

    Raises
    ------
    CollectError
        For an unknown name, naming the known ones, or a policy's missing option.
    """
    if name == "push-mpc":
        return PushMPC(calibration, model)
    if name == "rope-shape-mpc":
        return RopeShapeMPC(model, target, moves, calibration, search)
    if name.startswith("replay:"):
        path = name[len("replay:"):]
        if not path:
            raise CollectError("--policy replay: needs a file, as in replay:data/episodes/episode_000000.mcap")
        return Replay(path)
    if name == "random-waypoints":
        return RandomWaypoints(calibration)
    if name != "calibration-grid":
        raise CollectError(f"unknown --policy {name!r}; choose one of {', '.join(POLICIES)}")
    return CalibrationGrid()
