"""Push cards: the three shipped objects, and the footprints and centres of mass a card may not give."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.datasets import load_card
from gripflow.datasets.geometry import polygon_area, polygon_centroid_m
from gripflow.datasets.push.card import footprint_m
from gripflow.errors import CardError


def test_the_shipped_objects_are_the_competitions():
    cube, cyl, t = (load_card(n).push_object for n in ("push-cube", "push-cylinder", "push-t"))
    assert polygon_area(footprint_m(cube)) == pytest.approx(0.03 * 0.03)
    assert cyl.radius_m == 0.015 and polygon_area(footprint_m(cyl)) == pytest.approx(np.pi * 0.015 ** 2, rel=0.01)
    assert polygon_area(footprint_m(t)) == pytest.approx(0.03 * 0.01 + 0.01 * 0.02)
    np.testing.assert_allclose(polygon_centroid_m(footprint_m(t)), t.com_m, atol=1e-12)


def test_a_footprint_listed_clockwise_is_turned_round():
    t = load_card("push-t").push_object
    assert polygon_area(footprint_m(t)) > 0 and polygon_area(np.asarray(t.polygon_m)) > 0
    flipped = load_card("push-cube", overrides={"push_object.polygon_m": [[-0.015, -0.015], [-0.015, 0.015],
                                                                          [0.015, 0.015], [0.015, -0.015]]})
    assert polygon_area(footprint_m(flipped.push_object)) > 0


@pytest.mark.parametrize("overrides, message", [
    ({"push_object.polygon_m": [[0, 0], [0.02, 0.02], [0.02, 0], [0, 0.02]]}, "not a simple polygon"),
    ({"push_object.com_m": [0.02, 0.0]}, "com_m: the centre of mass [0.02, 0.0] lies outside the footprint"),
    ({"push_object.radius_m": 0.01}, "a polygon object gives polygon_m (its corners) and no radius_m"),
    ({"push_object.polygon_m": [[0, 0], [0.01, 0]]}, "push_object.polygon_m: expected a list of 3 to 64 items"),
    ({"push_object.polygon_m": [[0, 0], [0.5, 0], [0, 0.5]]}, "push_object.polygon_m[1][0]: 0.5 is above the maximum"),
    ({"pushes.pushes_min": 9, "pushes.pushes_max": 3}, "pushes.pushes_min: must not exceed"),
])
def test_a_bad_push_card_is_refused_naming_the_field(overrides, message):
    with pytest.raises(CardError) as exc:
        load_card("push-cube", overrides=overrides)
    assert message in str(exc.value)
