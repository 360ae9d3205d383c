"""`gripflow/GraspCloudGripper-v0`: Gymnasium's own checks, seeding, the seed's reward stages, bad actions,
frame stacking and the asynchronous vector env."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import gripflow.envs  # noqa: E402,F401  registers the environment
from gripflow.collectors.cell import pybullet as p  # noqa: E402
from gripflow.envs import FrameStack, GraspEnv  # noqa: E402
from gripflow.envs.grasp import REWARDS  # noqa: E402


def _env(**kw):
    return GraspEnv("grasp-primitives", **kw)


def test_gymnasium_s_checker_passes_and_the_id_is_registered():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("gripflow/GraspCloudGripper-v0", card="grasp-primitives")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert obs["depth"].shape == (48, 64, 1) and obs["rgb"].shape == (48, 64, 3) and obs["state"].shape == (7,)
    env.close()


def test_the_same_seed_gives_the_same_scene_and_steps():
    a, b = _env(), _env()
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    np.testing.assert_array_equal(oa["depth"], ob["depth"])
    action = np.array([0.5, -0.3, -0.2, 0.1, -1.0], np.float32)
    for _ in range(3):
        oa, ra, *_ = a.step(action)
        ob, rb, *_ = b.step(action)
    np.testing.assert_array_equal(oa["state"], ob["state"])
    assert ra == rb
    oc, _ = b.reset(seed=12)
    assert not np.array_equal(oc["depth"], ob["depth"])
    a.close()
    b.close()


def _scripted(env, seed):
    """Down onto the first object, close, lift: returns (rewards per step, last info)."""
    obs, _ = env.reset(seed=seed)
    body, cid = env.scene.bodies[0], env.scene.cid
    rewards, info = [], {}
    for t in range(100):
        pos = np.array(p.getBasePositionAndOrientation(body, physicsClientId=cid)[0])
        top = p.getAABB(body, physicsClientId=cid)[1][2]
        here = obs["state"][:3]
        if t < 40:
            above = np.hypot(*(here[:2] - pos[:2])) < 0.003
            goal, grip = np.array([pos[0], pos[1], max(top - 0.012, 0.003) if above else 0.08]), -1.0
        elif t < 45:
            goal, grip = here.copy(), 1.0
        else:
            goal, grip = np.array([here[0], here[1], 0.2]), 1.0
        obs, r, terminated, truncated, info = env.step(np.r_[np.clip((goal - here) / 0.01, -1, 1), 0.0, grip])
        rewards.append(r)
        if terminated or truncated:
            break
    return np.array(rewards), info


def test_the_reward_is_the_seed_s_each_stage_once():
    env = _env()
    rewards, info = _scripted(env, 1)
    assert info["success"] and all(info["stages"].values())
    # reach, touch, grasp and lift once each, minus the step cost; no collisions on this clean grasp
    expected = sum(REWARDS[k] for k in ("reach", "touch", "grasp", "lift")) + REWARDS["step"] * len(rewards)
    assert rewards.sum() == pytest.approx(expected) and info["collisions"] == 0
    assert (rewards > 300).sum() == 1  # the lift, on the last step
    assert rewards[-1] > 300
    env.close()


def test_collisions_cost_one_each_and_bad_actions_are_clipped_or_refused():
    env = _env()
    env.reset(seed=2)
    hits = 0
    for _ in range(15):  # straight down into the plate: one collision, however long it lasts
        *_, info = env.step(np.array([0, 0, -1, 0, -1], np.float32))
        hits += info["terms"]["collision"] == REWARDS["collision"]
    assert hits == 1 and info["collisions"] == 1
    _, _, _, _, info = env.step(np.array([3.0, 0, 0, 0, 0], np.float32))
    assert info["clipped_actions"] == 1
    with pytest.raises(ValueError, match="5 finite numbers"):
        env.step(np.array([np.nan, 0, 0, 0, 0]))
    env.close()


def test_frame_stacking_and_the_async_vector_env():
    stacked = FrameStack(_env(rgb=False), k=3)
    obs, _ = stacked.reset(seed=0)
    assert obs["depth"].shape == (3, 48, 64, 1) and stacked.observation_space["state"].shape == (3, 7)
    obs, *_ = stacked.step(stacked.action_space.sample())
    assert stacked.observation_space.contains(obs)
    stacked.close()
    vec = gym.vector.AsyncVectorEnv([lambda: GraspEnv("grasp-primitives", rgb=False) for _ in range(2)])
    obs, _ = vec.reset(seed=[0, 1])
    assert obs["depth"].shape == (2, 48, 64, 1)
    obs, r, term, trunc, _ = vec.step(vec.action_space.sample())
    assert r.shape == (2,)
    vec.close()


def test_the_plate_is_observed_at_its_exact_plane_without_being_drawn():
    env = GraspEnv("grasp-primitives", obs_mode="all")
    obs, _ = env.reset(seed=5)
    from gripflow.collectors.grasp.scene import render_depth_m

    depth, seg = render_depth_m(env.scene.cid, env.camera)
    assert (seg != env.scene.plate).all()  # the overhead camera does not rasterise the plate...
    empty = ~np.isfinite(depth)
    assert empty.any()
    # ... and where it sees nothing the observation is the plate's plane, exactly
    assert obs["depth"][..., 0][empty] == pytest.approx(env.camera.plane_depth_m(0.0)[empty].astype(np.float32))
    # the objects are still seen, and the plate still stops them
    assert obs["objects"][:, 0].sum() == len(env.scene.bodies)
    for b in env.scene.bodies:
        assert p.getBasePositionAndOrientation(b, physicsClientId=env.scene.cid)[0][2] > 0
    env.close()


def test_the_jaws_are_aimed_where_their_targets_say():
    from gripflow.collectors.grasp.jaws import Jaws

    env = GraspEnv("grasp-primitives")
    env.reset(seed=1)
    jaws = env.jaws
    centre, yaw, half = np.array([0.1123, 0.0771, 0.0314]), 0.7312, 0.0183
    jaws.drive(centre, yaw, half, 5.0)
    for joint, want in zip(jaws.joints, Jaws.targets(centre, yaw, half)):
        pivot = p.getConstraintInfo(joint, physicsClientId=env.scene.cid)[7]
        assert np.asarray(pivot) == pytest.approx(want, abs=1e-12)
    env.close()
