"""The physics model: its replay against the simulator, and the filter that learns an episode's parameters."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from gripflow.collectors.push.sim import PushSim
from gripflow.datasets import load_card
from gripflow.loaders.push.windows import PushData, PushMeta
from gripflow.models.push.physics import PhysicsConfig, PhysicsModel, identify_episodes

CARD = "push-cube"
FPS = 10


def _pushes(card, com, mu, n_pushes=8, frames=12, seed=0):
    """A simulated episode of pushes on the card's object with this centre of mass and pusher friction: the
    object's poses (T, 3), the block's path (T, 3) and the lowered flags (T,), one frame at a time."""
    rng = np.random.default_rng(seed)
    meta = PushMeta.from_card(card)
    ws = card.workspace
    centre = [sum(ws.enclosure_x_m) / 2, sum(ws.enclosure_y_m) / 2, 0.3]
    sim = PushSim(card, np.array(centre), com, card.push_object.mu_ground, mu)
    steps = round(1.0 / (card.fps * card.sim.dt_s))
    half_along = meta.pusher_m[0] / 2
    poses, pusher, lowered = [], [], []
    for _ in range(n_pushes):
        pose = sim.pose()
        face = rng.uniform(0, 2 * math.pi)  # push towards the centre from a random side, off centre
        offset, angle = rng.uniform(-0.008, 0.008), rng.uniform(-0.5, 0.5)
        d = np.array([math.cos(face + angle), math.sin(face + angle)])
        side = np.array([-math.sin(face), math.cos(face)])
        start = pose[:2] - 0.024 * np.array([math.cos(face), math.sin(face)]) + offset * side - half_along * d
        theta = math.atan2(d[1], d[0])
        block = np.array([start[0], start[1], theta])
        sim.set_gripper(*block[:2], 0.001, theta, collide=False)
        poses.append(sim.pose()), pusher.append(block.copy()), lowered.append(True)
        for _ in range(frames):
            nxt = block + np.array([*(d * 0.002), 0.0])  # 2 mm a frame: 20 mm/s
            for s in range(1, steps + 1):
                q = block + (nxt - block) * s / steps
                sim.set_gripper(q[0], q[1], 0.001, q[2], collide=True)
                sim.step(1)
            block = nxt
            poses.append(sim.pose()), pusher.append(block.copy()), lowered.append(True)
        poses.append(sim.pose()), pusher.append(block.copy()), lowered.append(False)  # lifted
    return np.array(poses), np.array(pusher), np.array(lowered)


def _data(card, poses, pusher, lowered, noise_m=0.0, seed=1):
    rng = np.random.default_rng(seed)
    t_n = len(poses)
    labelled = poses + rng.normal(0, 1, poses.shape) * [noise_m, noise_m, noise_m / 0.015]
    moved = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1) > 1e-6
    frames = np.flatnonzero(lowered[:-1] & lowered[1:] & moved)
    meta = PushMeta.from_card(card)
    nan = np.full((t_n, 4), np.nan)
    return PushData("synthetic", np.zeros(t_n, np.int64), np.full(t_n, CARD, object), labelled, pusher,
                    np.zeros((t_n, 2)), lowered, nan, np.zeros(t_n, np.int64), np.ones(t_n, bool), {CARD: meta},
                    {"frame": frames})


def test_the_replay_is_the_simulators_motion_given_its_support_and_parameters():
    card = load_card(CARD)
    com, mu = np.array([0.002, -0.0015]), 0.32
    poses, pusher, lowered = _pushes(card, com, mu, n_pushes=3)
    model = PhysicsModel(PushMeta.from_card(card), PhysicsConfig(support_points=card.push_object.support_points))
    pushing = (lowered[:-1] & lowered[1:])[None]
    out = model.replay(poses[None, 0], pusher[None], pushing, com[None], np.array([mu]))[0]
    # the same motion to the solvers' tolerance (the plate's friction is scaled otherwise): 1 µm, 0.006°
    assert np.abs(poses[1:, :2] - out[:, :2]).max() < 1e-6 and np.abs(poses[1:, 2] - out[:, 2]).max() < 1e-4
    # the nominal parameters move it elsewhere: the parameters matter
    nominal = model.replay(poses[None, 0], pusher[None], pushing, model.meta.com_m[None],
                           np.array([model.meta.mu_pusher]))[0]
    assert np.linalg.norm(poses[1:, :2] - nominal[:, :2], axis=1).max() > 1e-3


def test_the_filter_learns_an_episodes_centre_of_mass_and_friction_from_noisy_poses():
    card = load_card(CARD)
    com, mu = np.array([0.0022, -0.0018]), 0.33  # nominal: (0, 0) and 0.25
    poses, pusher, lowered = _pushes(card, com, mu)
    data = _data(card, poses, pusher, lowered, noise_m=0.00005)
    est = identify_episodes(data, [0])[0]
    c0, mu0, _ = est.at(0)  # nothing known before the first step: the card's nominal values
    assert np.allclose(c0, data.meta[CARD].com_m) and mu0 == data.meta[CARD].mu_pusher
    learned_com, learned_mu, _ = est.at(len(poses))
    # the cube's pose is known modulo a quarter turn; its frame here is the simulator's (the labels'
    # unwrapped turn keeps one frame over an episode), so the centre of mass is comparable
    assert np.linalg.norm(learned_com - com) < 0.0007, learned_com
    assert abs(learned_mu - mu) < 0.05, learned_mu
    # and what it knew before the last push predicts that push better than the card's nominal parameters
    model = PhysicsModel(data.meta[CARD])
    last = slice(len(poses) - 14, len(poses) - 1)
    before_com, before_mu, _ = est.at(len(poses) - 14)
    pushing = (lowered[last][:-1] & lowered[last][1:])[None]
    truth = poses[last][1:, :2]

    def err(c, m):
        return np.linalg.norm(model.replay(poses[last][None, 0], pusher[last][None], pushing, np.asarray(c)[None],
                                           np.array([m]))[0, :, :2] - truth, axis=1).max()

    assert err(before_com, before_mu) < 0.5 * err(data.meta[CARD].com_m, data.meta[CARD].mu_pusher)


def test_a_disc_whose_turn_is_unseen_still_gets_its_centre_of_mass():
    card = load_card("push-cylinder")
    com, mu = np.array([0.0025, 0.001]), 0.3
    poses, pusher, lowered = _pushes(card, com, mu, seed=3)
    data = _data(card, poses, pusher, lowered, noise_m=0.00005)
    data = replace(data, card=np.full(len(poses), "push-cylinder", object),
                   meta={"push-cylinder": PushMeta.from_card(card)})
    data.pose[:, 2] = np.nan  # a disc's turn is not in its labels
    est = identify_episodes(data, [0])[0]
    learned_com, _, turn = est.at(len(poses))
    # the offset's size is seen whatever the carried turn's error; the turn itself tracks the simulator's
    assert abs(np.linalg.norm(learned_com) - np.linalg.norm(com)) < 0.0008
    true_turn = poses[-1, 2] - poses[0, 2]
    assert abs(true_turn) > math.radians(20)  # it did turn, so a filter that did not carry it would miss
    assert abs(turn - true_turn) < math.radians(5)


def test_a_lost_or_wild_pose_does_not_derail_the_filter():
    card = load_card(CARD)
    com, mu = np.array([0.0022, -0.0018]), 0.33
    poses, pusher, lowered = _pushes(card, com, mu)
    clean = identify_episodes(_data(card, poses, pusher, lowered, noise_m=0.00005), [0])[0]
    data = _data(card, poses, pusher, lowered, noise_m=0.00005)
    steps = data.steps["frame"]
    data.pose[steps[5]] = np.nan  # a frame the labeller could not fit
    data.pose[steps[20], :2] += 0.005  # a fit 5 mm off
    est = identify_episodes(data, [0])[0]
    assert np.isfinite(est.com_m).all() and np.isfinite(est.mu_pusher).all()
    learned_com, learned_mu, _ = est.at(len(poses))
    assert np.linalg.norm(learned_com - com) < 0.0007 and abs(learned_mu - mu) < 0.05
    # the steps it could not use changed nothing: the two around the lost pose, the two around the wild one
    for skipped, before in ((4, 3), (5, 3), (19, 18), (20, 18)):
        np.testing.assert_array_equal(est.com_m[skipped], est.com_m[before])
        assert est.mu_pusher[skipped] == est.mu_pusher[before]
    assert np.linalg.norm(clean.at(len(poses))[0] - learned_com) < 0.0005
