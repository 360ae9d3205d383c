"""The dynamic grasping controller: its grasp database holds the object's best top-down grasps in its own frame, it
keeps the open jaws off the obstacles, and it grasps moving objects, better with prediction than without."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from gripflow.datasets import load_card  # noqa: E402
from gripflow.envs.dynamic import DynamicGrasp, GraspDatabase, dynamic_trials, gripper_of, object_mesh  # noqa: E402
from gripflow.envs.moving import MovingGraspEnv  # noqa: E402
from gripflow.models.moving.kalman import KalmanPredictor, StaticPredictor  # noqa: E402


@pytest.fixture(scope="module")
def scene():
    env = MovingGraspEnv("moving-primitives")
    obs, info = env.reset(seed=2, options={"path": "obstacles"})
    yield env, obs, info
    env.close()


def test_the_database_keeps_the_best_hundred_force_closure_grasps(scene):
    env, _, _ = scene
    pose = env.scene.poses()[0]
    db = GraspDatabase.build(object_mesh(env), pose[:3], gripper_of(env.card), np.random.default_rng(0))
    assert db.sampled == 5000 and 0 < len(db) <= 100 <= db.force_closure
    assert (np.diff(db.quality) <= 0).all() and (db.quality > 0).all()
    assert (db.width_m <= env.card.grasps.max_width_m).all()
    assert (np.abs(db.yaw_rad) <= math.pi / 2).all()
    # in the object's frame: at its rest pose the grasps sit on it, and they turn and move with it
    centres, yaws = db.at((pose[0], pose[1], 0.0))
    assert np.hypot(*(centres[:, :2] - pose[:2]).T).max() < 0.04
    moved, turned = db.at((pose[0] + 0.01, pose[1], math.pi / 2))
    rel = centres[:, :2] - pose[:2]
    assert moved[:, :2] - [pose[0] + 0.01, pose[1]] == pytest.approx(np.stack([-rel[:, 1], rel[:, 0]], 1), abs=1e-9)
    assert np.abs(np.sin(turned - yaws)) == pytest.approx(1.0)


def test_the_open_jaws_are_kept_off_the_obstacles(scene):
    env, obs, info = scene
    ctl = DynamicGrasp(KalmanPredictor(), np.random.default_rng(0), samples=500)
    ctl.reset(env, obs, info)
    ob = env.obstacles_m[0]
    d = np.asarray(env.plate_centre_m) - ob
    d /= np.linalg.norm(d)
    along = math.atan2(d[1], d[0])
    reach = ctl._jaw_reach_m
    # a grasp whose jaw would stand on the obstacle, and one beside it turned a quarter so its jaws clear it
    on = np.array([[*(ob + d * reach), 0.01]])
    assert not ctl._jaws_clear(on, np.array([along]))[0]
    beside = np.array([[*(ob + d * 0.05), 0.01]])
    assert ctl._jaws_clear(beside, np.array([along + math.pi / 2]))[0]
    # and none of the walls
    assert not ctl._jaws_clear(np.array([[0.005, 0.08, 0.01]]), np.array([0.0]))[0]


def test_it_grasps_moving_objects_and_prediction_helps():
    card = load_card("moving-primitives")
    cache: dict = {}
    kalman = dynamic_trials(card, KalmanPredictor(), "circular", trials=8, seed=1, cache=cache)
    static = dynamic_trials(card, StaticPredictor(), "circular", trials=8, seed=1, cache=cache)
    assert kalman.successes >= 6 and kalman.mean_time_s < card.motion.duration_s
    assert kalman.successes > static.successes  # half a second late, the object is not where it was seen
