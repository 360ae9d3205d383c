"""Shared imaging: one appearance draw order for every task, polygons marked for finishing, the JPEG behind encode."""

from __future__ import annotations

import cv2
import numpy as np

from gripflow.collectors.imaging import Renderer, encode, sample_appearance
from gripflow.datasets import CameraModel, load_card


def test_the_appearance_draws_the_same_numbers_whatever_colours_a_task_names():
    card = load_card("rope-thin")
    a_rng, b_rng = np.random.default_rng(5), np.random.default_rng(5)
    a = sample_appearance(card, a_rng, {"rope": (200, 180, 150), "tape": (200, 30, 30)}, jitter=10.0,
                          jittered=("rope",))
    b = sample_appearance(card, b_rng, {"cube": (210, 24, 28)})
    assert (a.light, a.background_bgr, a.noise_std) == (b.light, b.background_bgr, b.noise_std)
    assert a_rng.random() == b_rng.random()  # the next stream is the same too
    assert a.colours_bgr["tape"] == tuple(int(round(c * a.light)) for c in (30, 30, 200))


def test_a_filled_polygon_is_finished_and_encoded_like_the_whole_frame():
    card = load_card("rope-thin")
    rng = np.random.default_rng(1)
    look = sample_appearance(card, rng, {"cube": (210, 24, 28)})
    r = Renderer(CameraModel.from_spec(card.camera), card, look, rng)
    square = np.array([[300.0, 200.0], [340.0, 200.0], [340.0, 240.0], [300.0, 240.0]])
    r.fill_polygons_px(r.canvas(), [square], look.colours_bgr["cube"])
    assert r.marks.any() and r.marks.sum() < r.marks.size / 4
    frame = r.finish_canvas(3)
    full = r.new_frame()
    r.fill_polygons_px(full, [square], look.colours_bgr["cube"])
    r.finish(full, 3)
    np.testing.assert_array_equal(frame.to_array(), full)
    decoded = cv2.imdecode(np.frombuffer(encode(frame, 90), np.uint8), cv2.IMREAD_COLOR)
    assert np.abs(decoded.astype(int) - full).mean() < 2.0
    assert not r.marks.any() and np.array_equal(r.canvas(), r.background)  # clean for the next frame
