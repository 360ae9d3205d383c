"""TQC with demonstrations: the previous action in the observation, the imitation step that learns the recorded
actions, and a saved run that plain sb3-contrib reads back."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("sb3_contrib")

from gripflow.datasets import load_card  # noqa: E402
from gripflow.envs.demo_tqc import (  # noqa: E402
    ACTION_CLIP,
    ACTOR_LR_SCALE,
    DemoTQC,
    PreviousAction,
    Standardise,
    flat_observation,
)
from gripflow.envs.grasp import GraspEnv  # noqa: E402


@pytest.fixture(scope="module")
def env():
    e = PreviousAction(GraspEnv(load_card("rl-grasp-primitives"), split="train", obs_mode="state", rgb=False,
                                max_steps=20))
    yield e
    e.close()


def test_the_observation_carries_the_last_action_taken_clipped_and_zeros_after_a_reset(env):
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs["prev_action"], np.zeros(5, np.float32))
    obs, *_ = env.step(np.array([0.5, -2.0, 0.1, 0.0, 1.0], np.float32))
    np.testing.assert_allclose(obs["prev_action"], [0.5, -1.0, 0.1, 0.0, 1.0])
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs["prev_action"], np.zeros(5, np.float32))


def _demos(env, n=64, seed=0):
    """A fixed observation-to-action rule to imitate: the action is a function of the state."""
    rng = np.random.default_rng(seed)
    obs = {k: rng.uniform(s.low, s.high, (n, *s.shape)).astype(np.float32) if np.isfinite(s.low).all()
           else rng.normal(size=(n, *s.shape)).astype(np.float32) for k, s in env.observation_space.spaces.items()}
    actions = np.tanh(np.stack([obs["state"][:, 0] * 3, -obs["state"][:, 1] * 3, obs["state"][:, 2],
                                np.full(n, 0.5), np.sign(obs["state"][:, 0])], axis=1)).astype(np.float32)
    return obs, actions


def test_the_imitation_steps_learn_the_demonstrations_and_a_saved_run_is_plain_tqc(env, tmp_path):
    import torch as th
    from sb3_contrib import TQC

    obs, actions = _demos(env)
    flat = flat_observation(obs)
    model = DemoTQC("MultiInputPolicy", env, seed=0, learning_starts=0, batch_size=64, buffer_size=1000,
                    policy_kwargs={"net_arch": [64, 64], "n_critics": 2, "features_extractor_class": Standardise,
                                   "features_extractor_kwargs": {"mean": flat.mean(0).tolist(),
                                                                 "std": flat.std(0).tolist()}}, device="cpu")
    # the networks see the observation standardised by the demonstrations' statistics
    with th.no_grad():
        z = model.actor.features_extractor({k: th.as_tensor(v) for k, v in obs.items()}).numpy()
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-4)
    np.testing.assert_allclose(z.std(0), 1.0, atol=1e-3)
    model.set_demos(obs, actions, batch_size=64, lr=1e-3)
    model.pretrain(400)
    losses = model.bc_losses
    assert np.mean(losses[-20:]) < 0.3 * np.mean(losses[:20])
    pred = np.stack([model.predict({k: v[i] for k, v in obs.items()}, deterministic=True)[0] for i in range(64)])
    target = np.clip(actions, -ACTION_CLIP, ACTION_CLIP)
    assert float(((pred - target) ** 2).mean()) < 0.25 * float(target.var(axis=0).mean())
    # the exploration noise narrowed from its initial spread (std 1 before the squash) towards the fit's error
    with th.no_grad():
        _, log_std, _ = model.actor.get_action_dist_params({k: th.as_tensor(v) for k, v in obs.items()})
    assert float(log_std.exp().mean()) < 0.7
    # TQC's own updates on the buffer, each followed by an imitation step
    for i in range(8):
        o = {k: v[i:i + 1] for k, v in obs.items()}
        model.replay_buffer.add(o, o, actions[i:i + 1], np.ones(1, np.float32), np.zeros(1, bool), [{}])
    actor = [t.detach().clone() for t in model.actor.parameters()]
    critic = [t.detach().clone() for t in model.critic.parameters()]
    model.warm_up(30)
    assert model._n_updates == 30
    # the critics learnt, the actor was held still (an untrained critic would steer it away from the imitation)
    assert all(th.equal(a, b) for a, b in zip(actor, model.actor.parameters()))
    assert not all(th.equal(a, b) for a, b in zip(critic, model.critic.parameters()))
    assert not model.actor.optimizer.state  # nor kept the untrained critics' gradients in its Adam moments
    before = len(model.bc_losses)
    model.train(gradient_steps=5, batch_size=8)  # online: each TQC update is followed by an imitation step
    assert len(model.bc_losses) == before + 5
    # the actor's TQC step runs at its share of the critics' rate; the imitation step at its own
    lr = model.critic.optimizer.param_groups[0]["lr"]
    assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(ACTOR_LR_SCALE * lr)
    assert model._bc_opt.param_groups[0]["lr"] == pytest.approx(1e-3)
    assert not all(th.equal(a, b) for a, b in zip(actor, model.actor.parameters()))
    model.save(tmp_path / "model.zip")
    back = TQC.load(tmp_path / "model.zip", device="cpu")
    o = {k: v[0] for k, v in obs.items()}
    np.testing.assert_allclose(back.predict(o, deterministic=True)[0], model.predict(o, deterministic=True)[0],
                               atol=1e-6)
