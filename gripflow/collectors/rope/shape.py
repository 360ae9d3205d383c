"""Sampling the rope's starting shape (a pure function of a random generator)."""

from __future__ import annotations

import numpy as np

from gripflow.datasets.card_specs import Card
from gripflow.errors import CollectError

__all__ = ["BEND_LIMIT_RAD", "START_BEND_RAD", "sample_rope_shape"]

BEND_LIMIT_RAD = 0.9  # sharpest bend one joint may take
START_BEND_RAD = 0.6 * BEND_LIMIT_RAD  # the sharpest bend an episode starts with


def sample_rope_shape(card: Card, rng: np.random.Generator, *, max_bend_rad: float,
                      tries: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """A random smooth rope lying inside the enclosure, no joint bent more than ``max_bend_rad``.

    Returns
    -------
    angles : (links,) ndarray
        Absolute heading of each link, rad.
    start_m : (2,) ndarray
        Position of the taped tip.
    """
    rope, ws = card.rope, card.workspace
    n, seg = rope.links, rope.length_m / rope.links
    s = (np.arange(n) + 0.5) / n
    clearance = rope.radius_m + 0.003
    lo = np.array([ws.enclosure_x_m[0], ws.enclosure_y_m[0]]) + clearance
    hi = np.array([ws.enclosure_x_m[1], ws.enclosure_y_m[1]]) - clearance
    for attempt in range(tries):
        scale = 6.0 + 30.0 * attempt / tries  # curl more if a loose shape does not fit
        amp = rng.uniform(-scale, scale, 3) / rope.length_m
        freq = rng.uniform(0.3, 2.0, 3)
        phase = rng.uniform(0, 2 * np.pi, 3)
        curvature = (amp[:, None] * np.sin(2 * np.pi * freq[:, None] * s[None, :] + phase[:, None])).sum(0)
        angles = rng.uniform(0, 2 * np.pi) + np.cumsum(curvature * seg)
        xy = np.vstack([[0.0, 0.0], np.cumsum(seg * np.column_stack([np.cos(angles), np.sin(angles)]), axis=0)])
        span = xy.max(0) - xy.min(0)
        if np.all(span < hi - lo) and np.abs(np.diff(angles)).max() <= max_bend_rad:
            offset = lo - xy.min(0) + rng.uniform(0, 1, 2) * (hi - lo - span)
            return angles, offset
    raise CollectError(f"card {card.name!r}: no rope shape fits the enclosure; the rope is too long for it "
                       "(shorten rope.length_m or widen workspace.enclosure_x_m/enclosure_y_m)")
