"""Renderer fidelity: the drawn rope must end and run where the simulated one does."""

import numpy as np
import pytest

from gripflow.collectors import raster_kernels
from gripflow.collectors.rope.draw import RopePainter
from gripflow.collectors.rope.workcell import RopeWorkcell
from gripflow.datasets import load_card
from gripflow.labelers.rope.centreline import sample


def _edge(image: np.ndarray, start: np.ndarray, direction: np.ndarray, level: float) -> float:
    """Distance (px) from ``start`` along ``direction`` where a float image last falls through ``level``."""
    s = np.arange(0.0, 80.0, 0.02)
    prof = sample(image, start + s[:, None] * direction)
    k = int(np.flatnonzero(prof >= level).max())
    a, b = prof[k], prof[k + 1]
    return float(s[k] + 0.02 * (a - level) / max(a - b, 1e-6))


def _pulled(px, reach, at_end):
    """NumPy definition: move a polyline's first (last) point along it by ``reach`` (at most half its length)."""
    px = px[::-1].copy() if at_end else px.copy()
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(px, axis=0).T))])
    reach = min(reach, 0.5 * arc[-1])
    k = min(int(np.searchsorted(arc, reach, side="right")), len(px) - 1)
    seg = arc[k] - arc[k - 1]
    px[:k] = px[k - 1] + (px[k] - px[k - 1]) * ((reach - arc[k - 1]) / seg if seg > 0 else 0.0)
    return px[::-1] if at_end else px


def _chain(shape, pts, radius, core_share):
    """Dense coverage and core of a capsule chain over a whole (H, W) image."""
    yy, xx = np.mgrid[:shape[0], :shape[1]].astype(np.float64)
    cover, core = np.zeros(shape), np.zeros(shape, bool)
    for (ax, ay), (bx, by), r in zip(pts[:-1], pts[1:], radius):
        dx, dy = bx - ax, by - ay
        t = np.clip(((xx - ax) * dx + (yy - ay) * dy) / max(dx * dx + dy * dy, 1e-300), 0, 1)
        d = np.hypot(xx - ax - t * dx, yy - ay - t * dy)
        cover = np.maximum(cover, np.clip(r + 0.5 - d, 0, 1))
        core |= d <= core_share * r
    return cover, core


def test_rope_kernel_matches_its_dense_definition():
    rng = np.random.default_rng(4)
    bg = rng.integers(0, 256, (120, 200, 3), dtype=np.uint8)
    t = np.linspace(0, 1, 9)
    px = np.column_stack([20 + 170 * t, 60 + 40 * np.sin(5 * t)])
    px[4] = px[5]  # a collapsed segment
    width = np.linspace(6.0, 15.0, len(px))
    colours = [np.array(c, float) for c in ((40, 60, 90), (150, 170, 200), (20, 20, 120), (30, 30, 200))]
    img = bg.copy()
    marks = np.zeros((8, 4), bool)
    raster_kernels.draw_rope(img, px, width, 3, *colours, 0.55, marks, 16, 64)
    radius = width[:-1] / 2
    rope = _pulled(_pulled(px, radius[0], False), radius[-1], True)
    tape = _pulled(rope[:3], radius[1], True)
    cover, core = _chain(bg.shape[:2], rope, radius, 0.55)
    tape_cover, tape_core = _chain(bg.shape[:2], tape, radius[:2], 0.55)
    v = bg.astype(np.float64)
    v += (colours[0] - v) * cover[..., None]
    v = np.where(core[..., None], colours[1], v)
    v += (colours[2] - v) * tape_cover[..., None]
    v = np.where(tape_core[..., None], colours[3], v)
    expect = np.clip(np.floor(v + 0.5), 0, 255).astype(np.uint8)
    diff = np.abs(img.astype(int) - expect)
    assert diff.max() <= 1 and (diff > 0).mean() < 1e-3
    assert (img != bg).any(axis=2).sum() > 0.9 * (cover > 0).sum()
    drawn = np.zeros((8 * 16, 4 * 64), bool)
    drawn[:120, :200] = (img != bg).any(axis=2)
    touched = drawn.reshape(8, 16, 4, 64).any(axis=(1, 3))
    assert (marks | ~touched).all()  # every tile drawn on is marked


@pytest.mark.parametrize("width_px", [9.3, 14.0, 18.6, 25.5])
def test_drawn_rope_ends_and_sides_match_the_simulated_rope(width_px):
    card = load_card("rope-standard")
    with RopeWorkcell(card, 3, 0) as wc:
        r = wc.renderer
        ends_err, side_err = [], []
        for angle in (0.0, 0.5, 2.0):
            d = np.array([np.cos(angle), np.sin(angle)])
            start = np.array([320.3, 240.7]) - 60.0 * d
            px = start + np.linspace(0.0, 120.0, 7)[:, None] * d
            img = np.zeros((480, 640, 3), np.uint8)
            RopePainter(r).draw_px(img, px, np.full(len(px), width_px), 3)
            f = img.max(axis=2).astype(np.float32)
            n = np.array([-d[1], d[0]])

            def edge(at, direction, reach):  # half-contrast between the rope just inside its edge and black
                level = 0.5 * float(sample(f, (at + (reach - 1.2) * direction)[None])[0])
                return _edge(f, at, direction, level) - reach

            mid = 0.5 * (px[3] + px[4])
            ends_err += [edge(px[3], -d, 60.0), edge(px[3], d, 60.0)]
            side_err += [edge(mid, n, 0.5 * width_px), edge(mid, -n, 0.5 * width_px)]
    assert np.abs(ends_err).max() < 0.25, ends_err  # the rope ends where the capsules do (0.2 px: a round end, sampled)
    assert np.abs(side_err).max() < 0.15, side_err  # any width, not only whole pixels
