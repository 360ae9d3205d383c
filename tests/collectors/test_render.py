"""Renderer fidelity: the drawn rope must end and run where the simulated one does."""

import cv2
import numpy as np
import pytest

from gripflow.collectors import render
from gripflow.collectors.rope import RopeWorkcell
from gripflow.datasets import load_card
from gripflow.labelers.centreline import sample


def _edge(image: np.ndarray, start: np.ndarray, direction: np.ndarray, level: float) -> float:
    """Distance (px) from ``start`` along ``direction`` where a float image last falls through ``level``."""
    s = np.arange(0.0, 80.0, 0.02)
    prof = sample(image, start + s[:, None] * direction)
    k = int(np.flatnonzero(prof >= level).max())
    a, b = prof[k], prof[k + 1]
    return float(s[k] + 0.02 * (a - level) / max(a - b, 1e-6))


@pytest.mark.parametrize("thickness", [2, 6, 12, 18, 26])
def test_opencv_aa_line_edges_lie_where_the_renderer_assumes(thickness):
    """The renderer corrects OpenCV's anti-aliasing overshoot with measured constants: they must hold."""
    sides, caps = [], []
    for off in np.linspace(0.0, 1.0, 5)[:-1]:
        for angle in (0.0, 0.4, 1.1):
            img = np.zeros((160, 400), np.uint8)
            d = np.array([np.cos(angle), np.sin(angle)])
            p0 = np.array([60.0 + off, 40.0 + off / 3])
            p1 = p0 + 100.0 * d
            cv2.polylines(img, [np.round(np.array([p0, p1]) * 16).astype(np.int32)], False, 255, thickness,
                          cv2.LINE_AA, 4)
            f = img.astype(np.float32) / 255
            sides.append(_edge(f, p0 + 50.0 * d, np.array([-d[1], d[0]]), 0.5) - thickness / 2)
            caps.append(_edge(f, p0, -d, 0.5) - thickness / 2)
    assert abs(np.mean(sides) - render._AA_SIDE_BIAS_PX) < 0.1
    assert abs(np.mean(caps) - render._AA_CAP_BIAS_PX) < 0.1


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
            r.draw_rope_px(img, px, np.full(len(px), width_px), 3)
            f = img.max(axis=2).astype(np.float32)
            n = np.array([-d[1], d[0]])

            def edge(at, direction, reach):  # half-contrast between the rope just inside its edge and black
                level = 0.5 * float(sample(f, (at + (reach - 1.2) * direction)[None])[0])
                return _edge(f, at, direction, level) - reach

            mid = 0.5 * (px[3] + px[4])  # between joints (OpenCV's round joins add a quarter pixel there)
            ends_err += [edge(px[3], -d, 60.0), edge(px[3], d, 60.0)]
            side_err += [edge(mid, n, 0.5 * width_px), edge(mid, -n, 0.5 * width_px)]
    assert np.abs(ends_err).max() < 0.35, ends_err  # the rope ends where the capsules do
    assert np.abs(side_err).max() < 0.65, side_err  # even thicknesses only: within half a pixel and the AA's spread
