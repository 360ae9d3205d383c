"""Pushers that take an object to a target pose: a model-predictive one, and the straight-line heuristic.

Both are called between pushes with the latest detected pose and return the next push
(:class:`~gripflow.collectors.push.target.PushCommand`-like: ``start``, ``end``,
``speed_m_s``) or None when the object is at the target.

* :class:`MPCPusher` samples candidate pushes on the MIT grid (every face, three places
  along it, three angles, three lengths), rolls each out with a push model (the learned or
  hybrid twist, or the analytic one) against the object's footprint, and takes the one
  whose predicted pose is nearest the target: receding horizon, one push at a time. When
  no candidate brings the object nearer and it is still far, it pushes straight at the target.
* :class:`StraightLinePusher` pushes the object's centre straight at the target's,
  ignoring its turn: the heuristic a competitor writes first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripflow.datasets.push.contact import pusher_polygon_m
from gripflow.datasets.push.mechanics import rotate, wrap_angle
from gripflow.loaders.push.windows import CONTEXT, STEP_FEATURES, PushWindows
from gripflow.models.push.rollout import rollout

__all__ = ["MPCPusher", "Push", "StraightLinePusher", "pose_cost_mm"]

APPROACH_M = 0.004
_TRUST_RATE = 0.3
SPEED_M_S = 0.03


@dataclass(frozen=True)
class Push:
    """The fingers from ``start`` to ``end`` (2,) on the plate, lowered, at ``speed_m_s``."""

    start: np.ndarray
    end: np.ndarray
    speed_m_s: float = SPEED_M_S


def pose_cost_mm(pose: np.ndarray, target: np.ndarray, meta) -> float | np.ndarray:
    """How far a pose (..., 3) is from the target (3,): position (mm) plus the turn's arc at the object's rim
    (mm; modulo the footprint's symmetry, none for a disc), the turn counting a third as much while the
    position is more than 3 mm off (get there first, then turn)."""
    pose = np.asarray(pose, np.float64)
    pos = np.linalg.norm(pose[..., :2] - target[:2], axis=-1) * 1000.0
    if meta.order == 0 or not np.isfinite(target[2]):
        return pos
    radius = float(np.linalg.norm(meta.footprint_m, axis=1).max()) * 1000.0
    turn = np.abs(wrap_angle(np.nan_to_num(pose[..., 2]) - target[2], 2 * math.pi / max(meta.order, 1)))
    return pos + radius * turn * np.where(pos > 3.0, 1.0 / 3.0, 1.0)


class StraightLinePusher:
    """Push the object's centre (its footprint's) straight at the target's; stop within ``tolerance_m``."""

    def __init__(self, meta, *, tolerance_m: float = 0.001, max_push_m: float = 0.02):
        self.meta, self.tolerance_m, self.max_push_m = meta, tolerance_m, max_push_m
        self.centre = meta.footprint_m.mean(axis=0)

    def __call__(self, pose, target, observations=()):
        theta = np.nan_to_num(pose[2])
        here = pose[:2] + rotate(self.centre, theta)[0]
        there = target[:2] + rotate(self.centre, np.nan_to_num(target[2]))[0]
        gap = there - here
        dist = float(np.linalg.norm(gap))
        if dist < self.tolerance_m:
            return None
        d = gap / dist
        reach = float(np.max(rotate(self.meta.footprint_m - self.centre, theta) @ -d))  # the far side's distance
        half = self.meta.pusher_m[0] / 2
        start = here - d * (reach + half + APPROACH_M)
        return Push(start, start + d * (APPROACH_M + min(dist, self.max_push_m)))


class MPCPusher:
    """Model-predictive pushing: the candidate push whose predicted outcome is nearest the target.

    ``twist_fn_for(windows) -> twist_fn`` makes the model's twist function for a batch of candidate
    windows (see :mod:`gripflow.models.push.evaluate`: ``analytic_twist_fn``, ``net_twist_fn``).
    """

    def __init__(self, meta, card_name: str, twist_fn_for, *, lengths_m=(0.004, 0.012, 0.03),
                 angles_rad=(-0.5, 0.0, 0.5), places=(0.25, 0.5, 0.75), tolerance_mm: float = 0.8,
                 min_gain_mm: float = 0.3):
        self.meta, self.card, self.twist_fn_for = meta, card_name, twist_fn_for
        self.lengths, self.angles, self.places = lengths_m, angles_rad, places
        self.tolerance_mm = tolerance_mm
        self.min_gain_mm = min_gain_mm
        #: the share of its predicted gains the model's pushes have made here (running): a model whose pushes
        #: keep missing (an object whose friction or mass differs from the nominal) is trusted less, so that the
        #: pusher holds rather than pushing the object back and forth
        self.trust = 1.0
        self._last = None
        self._candidates = self._grid()
        self._fallback = StraightLinePusher(meta)

    def _grid(self):
        """(contact, direction, length) candidates in the object's frame."""
        m = self.meta
        out = []
        if m.disc_radius_m is not None:
            faces = [(m.disc_radius_m * np.array([math.cos(a), math.sin(a)]), -np.array([math.cos(a), math.sin(a)]))
                     for a in np.linspace(0, 2 * math.pi, 16, endpoint=False)]
            places = [(c, n) for c, n in faces]
        else:
            poly = m.footprint_m
            places = []
            for i in range(len(poly)):
                a, b = poly[i], poly[(i + 1) % len(poly)]
                e = (b - a) / np.linalg.norm(b - a)
                if np.linalg.norm(b - a) < m.pusher_m[1] * 0.5:
                    continue  # a face narrower than half the fingers cannot be pushed on its own
                for s in self.places:
                    places.append((a + s * (b - a), np.array([-e[1], e[0]])))
        for c, n in places:
            for ang in self.angles:
                d = rotate(n, ang)[0]
                if not self._clear_start(c, d):
                    continue
                for length in self.lengths:
                    out.append((c, d, length))
        return out

    def _clear_start(self, contact: np.ndarray, direction: np.ndarray) -> bool:
        """Whether the fingers, lowered where a push from ``contact`` along ``direction`` starts, stay clear of the
        object: on a non-convex footprint (the T) a face's start can lie over another part of it, and
        fingers lowered there would start the push from inside the object."""
        from shapely.geometry import Point, Polygon

        m = self.meta
        half = m.pusher_m[0] / 2
        start = contact - direction * (half + APPROACH_M)
        block = Polygon(pusher_polygon_m(m.pusher_m, float(start[0]), float(start[1]),
                                         math.atan2(direction[1], direction[0])))
        body = Point(0.0, 0.0).buffer(m.disc_radius_m) if m.disc_radius_m is not None else Polygon(m.footprint_m)
        return block.distance(body) > 0.0

    def _windows(self, context: np.ndarray, extra=()) -> tuple[PushWindows, list]:
        fps, half = self.meta.fps, self.meta.pusher_m[0] / 2
        paths = []
        for c, d, length in [*self._candidates, *extra]:
            start = c - d * (half + APPROACH_M)
            n = max(1, math.ceil((APPROACH_M + length) * fps / SPEED_M_S))
            steps = np.minimum(np.arange(n + 1) * SPEED_M_S / fps, APPROACH_M + length)
            xy = start + steps[:, None] * d
            paths.append(np.column_stack([xy, np.full(n + 1, math.atan2(d[1], d[0]))]))
        h = max(len(p) for p in paths) - 1
        pusher = np.stack([np.vstack([p, np.repeat(p[-1:], h + 1 - len(p), axis=0)]) for p in paths])
        k = len(paths)
        ctx = np.broadcast_to(context, (k, CONTEXT, STEP_FEATURES)).copy()
        w = PushWindows(h, np.zeros(k, np.int64), np.zeros((k, 3)), pusher, np.zeros((k, h, 3)), ctx,
                        np.array([self.card] * k, object))
        return w, paths

    def _straight_candidate(self, pose, target, theta: float) -> list:
        """The straight-line heuristic's push as one more candidate, in the object's frame (none when it holds)."""
        push = self._fallback(pose, target)
        if push is None:
            return []
        start = rotate(np.asarray(push.start) - pose[:2], -theta)[0]
        span = rotate(np.asarray(push.end) - np.asarray(push.start), -theta)[0]
        total = float(np.linalg.norm(span))
        if total <= APPROACH_M:
            return []
        d = span / total
        return [(start + d * (self.meta.pusher_m[0] / 2 + APPROACH_M), d, total - APPROACH_M)]

    def _learn(self, now_mm: float) -> None:
        """How much of its last push's predicted gain the object really made: the trust in the model here."""
        if self._last is not None:
            before, predicted = self._last
            if predicted > 1e-9:
                realised = (before - now_mm) / predicted
                self.trust = (1 - _TRUST_RATE) * self.trust + _TRUST_RATE * float(np.clip(realised, 0.0, 1.0))
        self._last = None

    def __call__(self, pose, target, observations=(), context=None):
        meta = self.meta
        now = float(pose_cost_mm(pose, target, meta))
        self._learn(now)
        if now < self.tolerance_mm:
            return None
        ctx = np.zeros((CONTEXT, STEP_FEATURES)) if context is None else context
        theta = np.nan_to_num(pose[2])
        windows, paths = self._windows(ctx, self._straight_candidate(pose, target, theta))
        pred = rollout(windows, {self.card: meta}, self.twist_fn_for(windows))[:, -1]  # object frame at pose
        final = np.column_stack([rotate(pred[:, :2], theta) + pose[:2], theta + pred[:, 2]])
        cost = pose_cost_mm(final, target, meta)
        best = int(np.argmin(cost))
        gain = now - float(cost[best])
        if gain * self.trust < self.min_gain_mm:
            # no push the model trusts brings it nearer: far off, push straight at the target; near, hold
            far = np.linalg.norm(pose[:2] - target[:2]) > 0.0015
            return self._fallback(pose, target) if far else None
        self._last = (now, gain)
        path = paths[best]
        start = rotate(path[0, :2], theta)[0] + pose[:2]
        end = rotate(path[-1, :2], theta)[0] + pose[:2]
        return Push(start, end)
