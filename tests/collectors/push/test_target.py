"""Push-to-target: the cell's clock, a push that moves the object, the loop's IoU score, the pushers."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.collectors.push.target import OBSERVE_S, PushCommand, TargetCell, run_to_target, sample_start_target
from gripflow.datasets import load_card
from gripflow.datasets.push.mechanics import rotate
from gripflow.loaders.push.windows import PushMeta
from gripflow.models.push.evaluate import analytic_twist_fn
from gripflow.models.push.mpc import MPCPusher, StraightLinePusher, pose_cost_mm

CARD = load_card("push-cube")


def test_a_push_moves_the_object_along_and_the_clock_runs():
    start = np.array([0.08, 0.08, 0.0])
    with TargetCell(CARD, 1, 0, start) as cell:
        cell.execute(PushCommand(np.array([0.05, 0.08]), np.array([0.075, 0.08]), 0.03))
        moved = cell.pose()
        assert cell.violation == ""
        # travel 30 mm at 0.1 m/s, lower 0.3 s, push 25 mm at 30 mm/s, lift 0.3 s
        assert cell.t_s == pytest.approx(0.3 + 0.3 + 0.025 / 0.03 + 0.3, abs=0.15)
    # the fingers' front face (6 mm ahead of their centre) ends 16 mm past the cube's face
    assert 0.013 < moved[0] - start[0] < 0.0165 and abs(moved[1] - start[1]) < 0.002


def test_a_push_that_drives_the_object_into_a_wall_is_recorded_as_a_violation_and_the_run_goes_on():
    start = np.array([0.19, 0.08, 0.0])  # the cube's face 15 mm from the wall at x = 0.22
    with TargetCell(CARD, 1, 0, start) as cell:
        cell.execute(PushCommand(np.array([0.165, 0.08]), np.array([0.21, 0.08]), 0.03))
        first = cell.violation
        assert "jammed" in first or "enclosure wall" in first
        run = run_to_target(cell, start, lambda pose, tgt, obs: None, lambda img: cell.pose(), horizon_s=2.0)
    assert run.violation == first and run.score > 0  # kept, and the run still scored


def test_the_run_scores_the_truth_when_the_detector_is_perfect_and_the_pusher_waits():
    start, target = sample_start_target(CARD, np.random.default_rng(0))
    with TargetCell(CARD, 1, 1, start) as cell:
        run = run_to_target(cell, start.copy(), lambda pose, tgt, obs: None, lambda img: cell.pose(), horizon_s=5.0)
    assert len(run.t_s) == int(5.0 / OBSERVE_S) and run.iou.min() == pytest.approx(1.0)
    assert run.score == pytest.approx(5.0) and run.pushes == 0 and run.violation == ""


def test_the_straight_line_pusher_brings_the_object_near_the_target():
    start = np.array([0.08, 0.07, 0.0])
    target = np.array([0.12, 0.08, 0.0])
    meta = PushMeta.from_card(CARD)
    with TargetCell(CARD, 2, 0, start) as cell:
        run = run_to_target(cell, target, StraightLinePusher(meta), lambda img: cell.pose(), horizon_s=30.0)
    assert run.final_error_mm < 4.0 and run.iou[-1] > run.iou[0]


def test_the_mpc_pusher_pushes_from_the_right_side_and_its_push_brings_the_object_nearer():
    meta = PushMeta.from_card(CARD)
    mpc = MPCPusher(meta, CARD.name, lambda w: analytic_twist_fn(w, {CARD.name: meta}))
    pose = np.array([0.1, 0.08, 0.0])
    target = np.array([0.11, 0.08, 0.0])  # 10 mm along +x: a push on the face at -x
    push = mpc(pose, target)
    d = (push.end - push.start) / np.linalg.norm(push.end - push.start)
    assert d[0] > 0.8 and push.start[0] < 0.085
    assert mpc(target, target) is None  # there already
    with TargetCell(CARD, 3, 0, pose) as cell:
        cell.execute(push)
        after = cell.pose()
    assert pose_cost_mm(after, target, meta) < 0.4 * pose_cost_mm(pose, target, meta)  # the push it chose helps
    assert pose_cost_mm(np.array([0.1, 0.08, np.pi / 2]), np.array([0.1, 0.08, 0.0]), meta) == pytest.approx(0.0)
    assert rotate(np.array([1.0, 0.0]), np.pi / 2)[0, 1] == pytest.approx(1.0)
