"""Pushing to the evaluation's target through the API, against gripflow serve's evaluation routes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gripflow.collectors.api.host import CellHost
from gripflow.collectors.api.server import ServerThread
from gripflow.datasets import load_card
from gripflow.datasets.push.card import footprint_m
from gripflow.datasets.push.score import iou_integral
from gripflow.errors import ApiFormatError
from gripflow.labelers.calibration.lookup import load_calibration
from gripflow.labelers.push.pose import symmetry_order
from gripflow.loaders.push.windows import PushMeta
from gripflow.models.push.mpc import StraightLinePusher
from gripflow.robots.client import RobotClient
from gripflow.robots.push import detector, push_to_target, target_pose_from_eval

KEY = "push-key-0a1b"


@pytest.mark.parametrize("name", ["push-cube", "push-t", "push-cylinder"])
def test_the_target_comes_back_from_its_polygon_in_the_undistorted_image(name):
    card = load_card(name)
    host = CellHost(card, 2)
    try:
        for episode in range(3):
            host.reset(episode)
            pose = target_pose_from_eval(host.eval_target(), card)
            want = host.cell.target_pose
            assert np.allclose(pose[:2], want[:2], atol=1e-9)
            if card.push_object.shape != "disc":
                assert abs((pose[2] - want[2] + math.pi) % (2 * math.pi) - math.pi) < 1e-9
            # the same polygon starting at another corner, the other way round, is the same target
            geometry = host.eval_target()
            geometry["geometry"]["points"] = geometry["geometry"]["points"][2:] + geometry["geometry"]["points"][:2]
            geometry["geometry"]["points"].reverse()
            again = target_pose_from_eval(geometry, card)
            assert np.allclose(again[:2], want[:2], atol=1e-9)
            if card.push_object.shape != "disc":
                period = 2 * math.pi / symmetry_order(footprint_m(card.push_object))
                assert abs((again[2] - want[2] + period / 2) % period - period / 2) < 1e-9
    finally:
        host.close()
    with pytest.raises(ApiFormatError, match="geometry.points"):
        target_pose_from_eval({"geometry": {}}, card)
    if card.push_object.shape != "disc":
        with pytest.raises(ApiFormatError, match="not card"):
            target_pose_from_eval({"geometry": {"points": [{"x": 10.0 * i, "y": (i % 2) * 50.0} for i in
                                                           range(len(footprint_m(card.push_object)))]}}, card)


def test_the_straight_line_pusher_scores_through_the_evaluation_routes(label_raw):
    card = load_card("push-cube")
    host = CellHost(card, 40)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        client.reset(episode=0)
        still = host.cell.iou()  # the IoU an untouched object would hold for the whole run
        run = push_to_target(client, card, StraightLinePusher(PushMeta.from_card(card)),
                             detector(card, load_calibration(label_raw / "calib.json")))
    host.close()
    t = np.array([h["t"] for h in run.iou_history])
    iou = np.array([h["iou"] for h in run.iou_history])
    assert run.final_score == pytest.approx(iou_integral(t, iou)) and len(t) == 240
    assert run.pushes >= 1 and run.missed == 0
    assert run.final_score > 120 * still + 30 and iou[-1] > 0.8
