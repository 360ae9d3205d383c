"""How much of a rope lies against itself: straight, crossed once, folded side by side."""

import numpy as np
import pytest

from gripflow.labelers.rope.contact import contact_class, contact_widths


def test_a_straight_rope_touches_itself_nowhere():
    nodes = np.column_stack([np.linspace(0, 400, 17), np.full(17, 50.0)])
    assert contact_widths(nodes, 20.0) == 0.0
    assert contact_class(0.0) == "none"


def test_a_crossing_at_right_angles_puts_about_four_widths_in_contact():
    # a rope along x, turning round a wide loop and coming back down across itself along y
    t = np.linspace(0, 1, 400)
    leg1 = np.column_stack([400 * t, np.full_like(t, 200.0)])  # (0, 200) -> (400, 200)
    # a square loop: right 400 -> up -> left -> down across the first leg at x = 200
    up = np.column_stack([np.full_like(t, 400.0), 200 - 150 * t])
    left = np.column_stack([400 - 200 * t, np.full_like(t, 50.0)])
    down = np.column_stack([np.full_like(t, 200.0), 50 + 300 * t])
    nodes = np.vstack([leg1, up[1:], left[1:], down[1:]])
    w = 10.0
    got = contact_widths(nodes, w)
    assert 3.5 < got < 5.0  # 2 x 1.05 widths either side of the crossing, on both strands
    assert contact_class(got) == "one crossing"


def test_a_rope_folded_back_on_itself_is_in_contact_along_the_fold():
    w = 10.0
    t = np.linspace(0, 1, 200)
    out = np.column_stack([300 * t, np.full_like(t, 100.0)])
    turn = np.column_stack([300 + 5 * np.sin(np.pi * t), 100 + 10 * t])  # a hairpin one width across
    back = np.column_stack([300 - 300 * t, np.full_like(t, 110.0)])
    nodes = np.vstack([out, turn[1:], back[1:]])
    got = contact_widths(nodes, w)
    # both strands lie one width apart along most of their 30 widths
    assert 50 < got < 62
    assert contact_class(got) == "tangled"
    # a wider fold, the strands two widths apart, does not touch
    back2 = np.column_stack([300 - 300 * t, np.full_like(t, 125.0)])
    turn2 = np.column_stack([300 + 12 * np.sin(np.pi * t), 100 + 25 * t])
    assert contact_widths(np.vstack([out, turn2[1:], back2[1:]]), w) == 0.0


@pytest.mark.parametrize("nodes, width, match", [
    (np.zeros((1, 2)), 10.0, "N >= 2"),
    (np.zeros((5, 3)), 10.0, r"\(N, 2\)"),
    (np.array([[0.0, 0.0], [np.nan, 1.0]]), 10.0, "NaN"),
    (np.array([[0.0, 0.0], [5.0, 1.0]]), 0.0, "width_px must be positive"),
])
def test_bad_input_is_refused_with_the_reason(nodes, width, match):
    with pytest.raises(ValueError, match=match):
        contact_widths(nodes, width)


@pytest.mark.parametrize("widths, name", [(0.0, "none"), (0.49, "none"), (0.5, "one crossing"), (5.99, "one crossing"),
                                          (6.0, "two crossings"), (9.99, "two crossings"), (10.0, "tangled"),
                                          (1e6, "tangled")])
def test_contact_classes_split_at_their_bounds(widths, name):
    assert contact_class(widths) == name


@pytest.mark.parametrize("widths", [float("nan"), -1.0])
def test_contact_class_refuses_what_is_no_amount_of_contact(widths):
    with pytest.raises(ValueError, match="widths must be"):
        contact_class(widths)
