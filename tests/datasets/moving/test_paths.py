"""The moving-object card's paths: each kind moves as it says, every drawn path stays inside the workspace, and a
card whose widest path cannot is refused with the field to change."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gripflow.datasets import load_card
from gripflow.datasets.moving.paths import KINDS, MovingPath, draw_path, fits, obstacle_boxes, path_pose, region_m
from gripflow.errors import GripflowError


def test_each_kind_moves_at_its_speed_and_shape():
    t = np.linspace(0.0, 4.0, 401)
    line = path_pose(MovingPath("linear", (0.05, 0.05), 0.3, 0.02, 4.0), t)
    step = np.hypot(*np.diff(line[:, :2], axis=0).T) / 0.01
    assert step == pytest.approx(0.02) and (line[:, 2] == 0).all()
    circle = MovingPath("circular", (0.15, 0.08), 0.0, 0.02, 4.0, radius_m=0.04, turn=-1)
    c = path_pose(circle, t)
    centre = np.array([0.11, 0.08])
    assert np.hypot(*(c[:, :2] - centre).T) == pytest.approx(0.04)
    assert np.hypot(*np.diff(c[:, :2], axis=0).T) / 0.01 == pytest.approx(0.02, rel=1e-3)
    assert c[-1, 2] == pytest.approx(-0.02 * 4.0 / 0.04)  # the object turns with the turntable, clockwise
    sine = path_pose(MovingPath("sinusoidal", (0.02, 0.08), 0.0, 0.01, 4.0, amplitude_m=0.015,
                                wavelength_m=0.02), t)
    assert sine[:, 0] == pytest.approx(0.02 + 0.01 * t)  # forward at the speed along the line
    assert sine[:, 1].max() == pytest.approx(0.08 + 0.015, abs=1e-4) and sine[:, 1].min() == pytest.approx(0.065, abs=1e-4)
    # after its duration a path holds its end
    assert path_pose(circle, 10.0).tolist() == path_pose(circle, 4.0).tolist()


def test_a_path_round_trips_through_its_record():
    p = MovingPath("sinusoidal", (0.1, 0.05), -1.2, 0.015, 5.0, amplitude_m=0.01, wavelength_m=0.06)
    assert MovingPath.from_array(p.to_array()) == p


def test_every_drawn_path_stays_inside_the_workspace():
    card = load_card("moving-primitives")
    region = region_m(card.workspace, card.motion.clearance_m)
    rng = np.random.default_rng(0)
    for kind in KINDS:
        for _ in range(30):
            path = draw_path(kind, card.motion, region, rng)
            assert path.kind == kind and fits(path, region)
            assert card.motion.speed_m_s[0] <= path.speed_m_s <= card.motion.speed_m_s[1]


def test_obstacles_stand_beside_the_line_inside_the_walls():
    card = load_card("moving-primitives")
    m = card.motion
    region = region_m(card.workspace, m.clearance_m)
    rng = np.random.default_rng(1)
    for _ in range(20):
        path = draw_path("obstacles", m, region, rng)
        boxes = obstacle_boxes(path, m.obstacles, m.obstacle_offset_m, m.obstacle_size_m,
                               (region[0] - m.clearance_m, region[1] + m.clearance_m))
        u = np.array([math.cos(path.heading_rad), math.sin(path.heading_rad)])
        rel = boxes - np.asarray(path.start_m)
        assert np.abs(rel @ np.array([-u[1], u[0]])) == pytest.approx(m.obstacle_offset_m)
        assert (boxes - m.obstacle_size_m / 2 >= [0.0, 0.0]).all() and (boxes + m.obstacle_size_m / 2 <= [0.22, 0.16]).all()


def test_a_card_whose_path_leaves_the_workspace_is_refused_naming_it():
    with pytest.raises(GripflowError, match=r"motion.paths: a linear path .*leaves the workspace.*lower"):
        load_card("moving-primitives", overrides={"motion.speed_m_s": [0.05, 0.08]})
    # most of a circle 18 cm across does not fit the 11 cm between the walls
    with pytest.raises(GripflowError, match=r"a circular path .*radius 0.09 m.*motion.radius_m"):
        load_card("moving-primitives", overrides={"motion.radius_m": [0.03, 0.09], "motion.paths": ["circular"],
                                                  "motion.duration_s": 12.0})
    # a kind the card does not use is not checked
    assert load_card("moving-primitives", overrides={"motion.radius_m": [0.03, 0.09], "motion.paths": ["linear"],
                                                     "motion.duration_s": 5.0})
    with pytest.raises(GripflowError, match="grasp_objects.per_scene"):
        load_card("moving-primitives", overrides={"grasp_objects.per_scene": [1, 2]})
    with pytest.raises(GripflowError, match="motion.checkpoint"):
        load_card("moving-primitives", overrides={"motion.controller": "dynamic", "motion.predictor": "lstm"})
