"""The environment's observation of the objects, its zoomed camera, and the policies that drive it: the scripted
planner lifts objects, and every policy repeats exactly under its seed."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from gripflow.collectors.cell import pybullet as p  # noqa: E402
from gripflow.envs.grasp import OBJECT_FEATURES, GraspEnv, object_features  # noqa: E402
from gripflow.envs.policies import RandomPolicy, ScriptedGrasp, make_policy  # noqa: E402


def test_the_observation_sees_the_enclosure_and_each_object_where_it_is():
    env = GraspEnv("grasp-primitives", obs_mode="all")
    obs, _ = env.reset(seed=3)
    cam = env.camera
    # the view spans the enclosure and 1 cm either side: 3.75 mm a pixel at 64 px
    span = cam.width_px * cam.position_m[2] / cam.fx_px
    assert span == pytest.approx(0.24) and cam.height_px == 48
    assert obs["objects"].shape == (3, len(OBJECT_FEATURES)) and set(obs) == {"depth", "rgb", "state", "objects"}
    cid = env.scene.cid
    seen = obs["objects"][obs["objects"][:, 0] > 0]
    # nearest the plate's middle first
    d = np.hypot(seen[:, 1] - 0.11, seen[:, 2] - 0.08)
    assert (np.diff(d) >= 0).all() and len(seen) == len(env.scene.bodies)
    for b, o in zip(env.scene.bodies, env.scene.objects):
        pos = p.getBasePositionAndOrientation(b, physicsClientId=cid)[0]
        f = seen[np.argmin(np.hypot(seen[:, 1] - pos[0], seen[:, 2] - pos[1]))]
        top = p.getAABB(b, physicsClientId=cid)[1][2]
        assert f[0] == 1.0
        assert np.hypot(f[1] - pos[0], f[2] - pos[1]) < 0.004, o  # within about a pixel
        assert abs(f[3] - top) < 0.004
        assert 0.5 * min(o.dims_m[:2]) < f[6] <= f[7] < 2.5 * max(o.dims_m)  # width <= length, the object's size
    assert (obs["objects"][len(env.scene.bodies):] == 0).all()
    env.close()


def test_object_features_of_a_drawn_rectangle():
    from gripflow.datasets.camera import CameraModel

    cam = CameraModel(200, 200, 1000.0, 1000.0, 99.5, 99.5, (0.0,) * 5, (0.0, 0.0, 1.0), (math.pi, 0.0, 0.0))
    depth = np.full((200, 200), np.nan)
    seg = np.full((200, 200), -1)
    depth[80:120, 50:150] = 0.98  # 2 cm above the plate, 40 by 100 pixels of 0.98 mm there
    seg[80:120, 50:150] = 7
    f = object_features(depth, seg, [7, 9], cam)
    assert f[1].tolist() == [0.0] * 8  # body 9 is not seen
    assert f[0, 0] == 1 and f[0, 3] == pytest.approx(0.02)
    assert f[0, 6] == pytest.approx(0.0392, abs=2e-4) and f[0, 7] == pytest.approx(0.098, abs=2e-4)
    assert f[0, 4] == pytest.approx(0.0, abs=1e-6) and f[0, 5] == pytest.approx(1.0)  # long axis along x: ψ = 0


def _run(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    policy.reset(env, obs)
    actions = []
    for _ in range(env.max_steps):
        a = policy.act(obs)
        actions.append(a)
        obs, r, term, trunc, info = env.step(a)
        if term or trunc:
            break
    return np.array(actions), info


def test_the_scripted_planner_lifts_the_objects_it_plans_on():
    env = GraspEnv("grasp-primitives", obs_mode="all")
    wins = []
    for seed in range(6):
        actions, info = _run(env, ScriptedGrasp(np.random.default_rng(seed)), seed)
        wins.append(info["success"])
        if info["success"]:
            assert len(actions) < 60 and info["collisions"] == 0
            assert np.abs(actions).max() <= 1.0
    assert sum(wins) >= 5, wins
    env.close()


def test_policies_repeat_under_their_seed_and_bad_names_are_refused():
    env = GraspEnv("grasp-primitives", obs_mode="all", max_steps=15)
    a1, _ = _run(env, ScriptedGrasp(np.random.default_rng(4)), 4)
    a2, _ = _run(env, ScriptedGrasp(np.random.default_rng(4)), 4)
    np.testing.assert_array_equal(a1, a2)
    r1, _ = _run(env, RandomPolicy(np.random.default_rng(1)), 2)
    r2, _ = _run(env, make_policy("random", np.random.default_rng(1)), 2)
    np.testing.assert_array_equal(r1, r2)
    with pytest.raises(ValueError, match="unknown policy 'greedy'"):
        make_policy("greedy", np.random.default_rng(0))
    with pytest.raises(ValueError, match="needs a checkpoint"):
        make_policy("checkpoint", np.random.default_rng(0))
    env.close()


def test_the_state_observation_is_low_dimensional():
    env = GraspEnv("grasp-primitives", obs_mode="state")
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"state", "objects"} and env.observation_space.contains(obs)
    with pytest.raises(ValueError, match="obs_mode"):
        GraspEnv("grasp-primitives", obs_mode="pixels")
    env.close()
