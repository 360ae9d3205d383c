"""The compiled contact search agrees with the Python reference on every kind of contact."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.datasets import load_card
from gripflow.datasets.push.card import footprint_m
from gripflow.datasets.push.contact import find_contact, pusher_polygon_m
from gripflow.datasets.push.contact_kernel import find_contacts


@pytest.mark.parametrize("name", ["push-cube", "push-t", "push-cylinder"])
def test_the_kernel_finds_the_references_contacts(name):
    card = load_card(name)
    fp = footprint_m(card.push_object)
    disc = card.push_object.radius_m if card.push_object.shape == "disc" else None
    rng = np.random.default_rng(11)
    w = 3000
    poses = np.column_stack([rng.uniform(-0.002, 0.002, (w, 2)), rng.uniform(-4, 4, w)])
    poses[::50, 2] = np.nan  # an unknown turn reads as 0
    ang, rad = rng.uniform(0, 2 * np.pi, w), rng.uniform(0.005, 0.03, w)
    blocks = np.stack([pusher_polygon_m((0.02, 0.01), r * np.cos(a), r * np.sin(a), rng.uniform(0, np.pi))
                       for r, a in zip(rad, ang)])
    found, point, normal, seg = find_contacts(fp, poses, blocks, disc_radius_m=disc)
    kinds = {"none": 0, "point": 0, "line": 0}
    for i in range(w):
        ref = find_contact(fp, poses[i], blocks[i], disc_radius_m=disc, segment=True)
        assert (ref is None) == (not found[i]), i
        if ref is None:
            assert np.isnan(point[i]).all()
            kinds["none"] += 1
            continue
        # the same arithmetic in the same order; the reference's 2-vector norms go through BLAS: 1 ulp apart
        assert np.allclose(point[i], ref[0], rtol=0, atol=1e-15) and np.allclose(normal[i], ref[1], rtol=0, atol=1e-15)
        assert (ref[2] is None) == np.isnan(seg[i]).all()
        if ref[2] is not None:
            assert np.allclose(seg[i], ref[2], rtol=0, atol=1e-15)
        kinds["line" if ref[2] is not None else "point"] += 1
    assert kinds["none"] > 100 and kinds["point"] > 100 and (disc is not None or kinds["line"] > 20), kinds
