"""`gripflow collect` on an RL card records the environment step by step; `gripflow label` turns the episodes into
LeRobot rows with next.reward, next.done and next.success (and the real lerobot 0.6.1 serves them)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from gripflow.cli import main
from gripflow.collectors.run import collect
from gripflow.datasets import load_card
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.rl import schema

ROOT = Path(__file__).resolve().parents[3]
LEROBOT_PY = ROOT / ".venv-lerobot" / "bin" / "python"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rl-label")
    collect(load_card("rl-grasp-primitives", overrides={"rl.max_steps": 40}), tmp / "col", episodes=3, seed=2)
    assert main(["label", str(tmp / "col"), "--out", str(tmp / "ds"), "--workers", "1", "--quiet"]) == 0
    return tmp


def _table(root: Path):
    return pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")


def test_each_step_is_a_row_with_what_followed_it(recorded):
    info = json.loads((recorded / "ds" / "meta" / "info.json").read_text())
    for key in schema.REQUIRED + (schema.TERMS, schema.OK, schema.VIDEO):
        assert key in info["features"], key
    assert info["fps"] == 25 and info["features"][schema.ENV_STATE]["shape"] == [24]
    t = _table(recorded / "ds")
    ep = np.asarray(t["episode_index"].to_pylist())
    reward = np.asarray(t[schema.REWARD].to_pylist()).ravel()
    done = np.asarray(t[schema.DONE].to_pylist()).ravel()
    success = np.asarray(t[schema.SUCCESS].to_pylist()).ravel()
    terms = np.asarray(t[schema.TERMS].to_pylist())
    np.testing.assert_allclose(terms.sum(axis=1), reward, atol=1e-5)  # the reward is its terms
    for e in np.unique(ep):
        rows = ep == e
        assert done[rows][-1] and not done[rows][:-1].any()  # done on the last step only
        with open_episode(recorded / "col" / "episodes" / f"episode_{e:06d}.mcap") as f:
            frames = list(f.frames())
        assert rows.sum() == len(frames)
        recorded_reward = np.array([fr.sim["rl/reward"][0] for fr in frames])
        np.testing.assert_allclose(reward[rows], recorded_reward, rtol=1e-6)
        # success is the lift, once, on the last step; its reward carries the lift's 343
        if success[rows].any():
            assert success[rows][-1] and success[rows].sum() == 1 and reward[rows][-1] > 300
        assert rows.sum() <= 40
    assert success.any()
    prov = json.loads((recorded / "ds" / "meta" / "gripflow.json").read_text())
    assert prov["task"] == "rl" and prov["rl"]["policy"] == "scripted" and prov["rl"]["card"]["kind"] == "rl"


def test_the_recording_repeats_byte_for_byte(recorded, tmp_path):
    collect(load_card("rl-grasp-primitives", overrides={"rl.max_steps": 40}), tmp_path / "again", episodes=1, seed=2)
    a = (recorded / "col" / "episodes" / "episode_000000.mcap").read_bytes()
    assert (tmp_path / "again" / "episodes" / "episode_000000.mcap").read_bytes() == a


def test_the_dataset_s_reward_table_is_the_environment_s():
    from gripflow.envs.grasp import REWARDS

    assert schema.REWARDS == REWARDS and schema.TERM_NAMES == tuple(REWARDS)


def test_an_rl_card_needs_its_checkpoint(tmp_path):
    from gripflow.errors import CardError

    with pytest.raises(CardError, match="rl.checkpoint"):
        load_card("rl-grasp-primitives", overrides={"rl.policy": "checkpoint"})


def test_real_lerobot_serves_the_rl_rows(recorded, tmp_path):
    if not LEROBOT_PY.exists():
        pytest.fail(f"{LEROBOT_PY} is missing: `make test` builds .venv-lerobot (lerobot[dataset]==0.6.1)")
    out = tmp_path / "lerobot.npz"
    run = subprocess.run([str(LEROBOT_PY), str(ROOT / "tests" / "lerobot_side" / "load_dataset.py"),
                          str(recorded / "ds"), str(out), schema.REWARD], capture_output=True, text=True,
                         env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    got = dict(np.load(out))
    t = _table(recorded / "ds")
    for key in (schema.STATE, schema.ENV_STATE, schema.ACTION, schema.REWARD, schema.DONE, schema.SUCCESS):
        ours = np.asarray(t[key].to_pylist())
        np.testing.assert_array_equal(got[f"data/{key}"].reshape(ours.shape), ours, err_msg=key)
    assert got["window/values"].shape[0] == 4  # a delta_timestamps window of next.reward
