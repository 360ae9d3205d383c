"""`gripflow train bc` and `gripflow eval bc`: behaviour cloning learns the recorded actions, runs in the
environment on seeded held-out episodes beside its baselines, and refuses what it cannot run."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from gripflow.cli import main  # noqa: E402
from gripflow.collectors.run import collect  # noqa: E402
from gripflow.datasets import load_card  # noqa: E402


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bc")
    collect(load_card("rl-grasp-primitives", overrides={"rl.max_steps": 40}), tmp / "col", episodes=8, seed=1,
            workers=2)
    assert main(["label", str(tmp / "col"), "--out", str(tmp / "ds"), "--workers", "2", "--quiet"]) == 0
    assert main(["train", "bc", str(tmp / "ds"), "--out", str(tmp / "run"), "--minutes", "0.3", "--epochs", "300",
                 "--quiet"]) == 0
    return tmp


def test_training_fits_the_recorded_actions(trained):
    from gripflow.loaders.rl.steps import StepDataset
    from gripflow.models.rl.bc import load_policy

    cfg = json.loads((trained / "run" / "config.json").read_text())
    assert cfg["model"] == "bc" and cfg["observation"] == {"state": 7, "max_objects": 3, "object_features": 8}
    hist = cfg["train"]["history"]
    assert hist[-1] < 0.5 * hist[0]
    policy = load_policy(trained / "run")
    steps = StepDataset.load(trained / "ds", split="train")
    pred = []
    for o, prev in zip(steps.obs, steps.prev_actions):
        policy.prev = prev  # the previous action it is conditioned on, as the recorded episode took it
        pred.append(policy.act({"state": o[:7], "objects": o[7:].reshape(3, 8)}))
    pred = np.stack(pred)
    np.testing.assert_array_equal(steps.prev_actions[1:][steps.episodes[1:] == steps.episodes[:-1]],
                                  steps.actions[:-1][steps.episodes[1:] == steps.episodes[:-1]])
    mse = float(((pred - np.clip(steps.actions, -1, 1)) ** 2).mean())
    spread = float(np.clip(steps.actions, -1, 1).var(axis=0).mean())
    assert mse < 0.5 * spread  # it learnt the actions, not their mean
    assert set(steps.episodes).isdisjoint(cfg["dataset"]["val_episodes"])


def test_eval_runs_the_policy_beside_its_baselines_on_the_same_episodes(trained, tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert main(["eval", "bc", str(trained / "run"), str(trained / "ds"), "--episodes", "2", "--seed", "3",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["split"] == "test" and set(d["baselines"]) == {"scripted", "random"}
    for row in [d["model"], *d["baselines"].values()]:
        assert row["episodes"] == 2 and 0.0 <= row["success_rate"] <= 1.0 and 1 <= row["mean_length"] <= 40
    assert d["baselines"]["scripted"]["success_rate"] >= d["baselines"]["random"]["success_rate"]
    text = capsys.readouterr().out
    assert "scripted: success" in text and "bc: success" in text


def test_a_checkpoint_of_another_observation_space_is_refused(trained):
    from gripflow.envs.grasp import GraspEnv
    from gripflow.errors import CheckpointError
    from gripflow.models.rl.bc import load_policy

    env = GraspEnv(load_card("rl-grasp-primitives", overrides={"grasp_objects.per_scene": [1, 1]}), obs_mode="state")
    obs, _ = env.reset(seed=0)
    with pytest.raises(CheckpointError, match="max_objects: trained on 3, this environment has 1"):
        load_policy(trained / "run").reset(env, obs)
    env.close()


def test_rollout_options_are_refused_for_models_evaluated_on_windows(trained, capsys):
    assert main(["eval", "gqcnn", str(trained / "run"), str(trained / "ds"), "--episodes", "3"]) != 0
    assert "evaluated on its dataset's windows" in capsys.readouterr().err
    assert main(["train", "bc", str(trained / "col"), "--out", str(trained / "run2"), "--quiet"]) != 0


def test_tqc_trains_from_the_recorded_steps_and_runs_in_the_environment(trained, tmp_path):
    pytest.importorskip("sb3_contrib")
    run = tmp_path / "tqc"
    assert main(["train", "tqc", str(trained / "ds"), "--out", str(run), "--minutes", "0.1", "--quiet"]) == 0
    cfg = json.loads((run / "config.json").read_text())
    # every recorded step went into the replay buffer before the first update
    from gripflow.loaders.rl.steps import StepDataset

    every = StepDataset.load(trained / "ds", split="all", successful_only=False)
    assert cfg["model"] == "tqc" and cfg["dataset"]["demo_steps"] == len(every) and cfg["train"]["env_steps"] > 0
    out = tmp_path / "eval.json"
    assert main(["eval", "tqc", str(run), str(trained / "ds"), "--episodes", "1", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["model"]["policy"] == "tqc" and d["model"]["episodes"] == 1
    # the checkpoint policy of an RL card runs either kind of run
    from gripflow.envs.policies import make_policy
    from gripflow.envs.tqc import TQCPolicy

    policy = make_policy("checkpoint", np.random.default_rng(0), checkpoint=str(run))
    assert isinstance(policy, TQCPolicy) and cfg["inputs"] == ["state", "objects", "prev_action"]
    # it remembers its own last action, as the wrapper it trained in did, and forgets it at a reset
    from gripflow.envs.grasp import GraspEnv

    env = GraspEnv(load_card("rl-grasp-primitives"), split="train", obs_mode="state", rgb=False)
    try:
        obs, _ = env.reset(seed=0)
        policy.reset(env, obs)
        np.testing.assert_array_equal(policy.prev, np.zeros(5, np.float32))
        a = policy.act(obs)
        np.testing.assert_array_equal(policy.prev, np.clip(a, -1, 1))
        policy.reset(env, obs)
        np.testing.assert_array_equal(policy.prev, np.zeros(5, np.float32))
    finally:
        env.close()


def test_tqc_learns_from_every_recorded_step_with_its_previous_action(trained):
    from gripflow.envs.tqc import _demo_transitions
    from gripflow.loaders.rl.steps import StepDataset

    obs, next_obs, actions, rewards, dones, won = _demo_transitions(trained / "ds", 3)
    every = StepDataset.load(trained / "ds", split="all", successful_only=False)
    np.testing.assert_array_equal(obs["state"].reshape(len(actions), -1), every.obs[:, :7])
    np.testing.assert_array_equal(obs["prev_action"], np.clip(every.prev_actions, -1, 1))  # zeros at a start
    np.testing.assert_array_equal(next_obs["prev_action"], actions)  # the next step remembers this one's action
    ep = every.episodes
    last = np.r_[ep[1:] != ep[:-1], True]
    np.testing.assert_array_equal(dones, last)  # each episode's last step, and only it
    inner = ~last
    np.testing.assert_array_equal(next_obs["state"][inner], obs["state"][1:][inner[:-1]])
    lifted = StepDataset.load(trained / "ds", split="all")
    assert set(ep[won]) == set(lifted.episodes)  # imitated: the steps of the episodes that lifted
