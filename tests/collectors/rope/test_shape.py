"""The rope's starting shape: inside the enclosure, no joint bent too far, and a clear refusal when none fits."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.collectors.rope.shape import sample_rope_shape
from gripflow.datasets import load_card
from gripflow.errors import CollectError


@pytest.mark.parametrize("name", ["rope-thin", "rope-standard", "rope-thick"])
def test_shapes_fit_the_enclosure_with_bounded_bends(name):
    card = load_card(name)
    rope, ws = card.rope, card.workspace
    seg = rope.length_m / rope.links
    for seed in range(20):
        angles, start = sample_rope_shape(card, np.random.default_rng(seed), max_bend_rad=0.5)
        xy = start + np.vstack([[0, 0], np.cumsum(seg * np.column_stack([np.cos(angles), np.sin(angles)]), 0)])
        assert np.abs(np.diff(angles)).max() <= 0.5
        assert xy[:, 0].min() >= ws.enclosure_x_m[0] + rope.radius_m and xy[:, 0].max() <= ws.enclosure_x_m[1]
        assert xy[:, 1].min() >= ws.enclosure_y_m[0] + rope.radius_m and xy[:, 1].max() <= ws.enclosure_y_m[1]


def test_a_rope_too_long_for_the_enclosure_is_refused_with_the_fix():
    card = load_card("rope-standard", overrides={"rope.length_m": 0.9, "rope.links": 64})
    with pytest.raises(CollectError, match="no rope shape fits the enclosure.*rope.length_m"):
        sample_rope_shape(card, np.random.default_rng(0), max_bend_rad=0.05, tries=20)
