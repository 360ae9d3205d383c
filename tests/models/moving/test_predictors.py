"""The pose predictors: the Kalman filter extrapolates what it has seen, every predictor beats the static object on
held-out tracks, and a pose run trains, evaluates and refuses what is not one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gripflow.cli import main
from gripflow.collectors.run import collect
from gripflow.datasets import load_card
from gripflow.errors import CheckpointError
from gripflow.models.moving.kalman import KalmanPredictor, StaticPredictor, transition


def test_the_constant_acceleration_model_moves_each_axis_by_its_rate_and_acceleration():
    x = np.zeros(9)
    x[[0, 1, 2]] = (1.0, 2.0, 4.0)  # x, its rate, its acceleration
    x[[6, 7]] = (0.5, -1.0)
    out = transition(0.5) @ x
    assert out[0] == pytest.approx(1.0 + 2.0 * 0.5 + 0.5 * 4.0 * 0.25) and out[1] == pytest.approx(4.0)
    assert out[6] == pytest.approx(0.0) and out[3] == 0.0


def test_the_kalman_filter_extrapolates_a_line_and_a_parabola():
    kf = KalmanPredictor(noise_m=1e-4, noise_rad=1e-4)
    for k in range(15):
        t = 0.2 * k
        kf.update(t, (0.02 + 0.03 * t, 0.05 - 0.01 * t + 0.004 * t * t, 0.2 * t))
    t = 2.8 + 1.0
    got = kf.predict(t)
    assert got[:2] == pytest.approx((0.02 + 0.03 * t, 0.05 - 0.01 * t + 0.004 * t * t), abs=2e-4)
    assert got[2] == pytest.approx(0.2 * t, abs=2e-3)
    assert kf.predict([t, t]).shape == (2, 3)
    with pytest.raises(ValueError, match="update"):
        KalmanPredictor().predict(0.0)


@pytest.fixture(scope="module")
def pose_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pose")
    card = load_card("moving-primitives", overrides={"motion.duration_s": 4.0})
    collect(card, tmp / "raw", episodes=24, seed=5)
    assert main(["label", str(tmp / "raw"), "--out", str(tmp / "ds"), "--workers", "1", "--quiet"]) == 0
    assert main(["train", "pose", str(tmp / "ds"), "--out", str(tmp / "run"), "--minutes", "0.15"]) == 0
    return tmp


def test_a_pose_run_trains_and_every_predictor_beats_the_static_object(pose_run, capsys):
    from gripflow.models.moving.evaluate import evaluate_pose

    cfg = json.loads((pose_run / "run" / "config.json").read_text())
    assert cfg["model"] == "pose" and cfg["train"]["windows"] > 0 and cfg["dataset"]["val_episodes"]
    # the filter's observation noise is read off the data: the card's 2 mm per axis
    assert cfg["kalman"]["noise_m"] == pytest.approx(0.002, rel=0.15)
    # the held-out episodes are only scored: no network's epoch was picked on them
    assert cfg["train"]["windows"] + cfg["train"]["val_windows"] > 0
    r = evaluate_pose(pose_run / "run", pose_run / "ds")
    assert r.split == "val" and set(r.episodes) == set(cfg["dataset"]["val_episodes"])
    for m in ("mlp", "lstm", "kalman"):
        assert r.mm[m]["all"][-1] < r.mm["static"]["all"][-1], m
    assert r.mm["kalman"]["all"][0] < r.mm["kalman"]["all"][-1]  # further ahead is harder
    d = r.to_dict()
    assert d["pred_error_mm_1s_linear_kalman"] == r.mm["kalman"]["linear"][-1]
    assert main(["eval", "pose", str(pose_run / "run"), str(pose_run / "ds")]) == 0
    assert "best network / Kalman filter 1 s ahead" in capsys.readouterr().out


def test_the_predictors_of_a_run_are_what_the_controller_runs(pose_run):
    from gripflow.envs.dynamic import make_predictor
    from gripflow.models.moving.nets import NetPredictor

    lstm = make_predictor("lstm", str(pose_run / "run"))
    assert isinstance(lstm, NetPredictor) and lstm.name == "lstm"
    # until it has a full history it answers as its Kalman filter does
    lstm.update(0.0, (0.1, 0.1, 0.0))
    assert lstm.predict(0.5) == pytest.approx(lstm.fallback.predict(0.5))
    for k in range(1, lstm.history):
        lstm.update(0.2 * k, (0.1 + 0.004 * k, 0.1, 0.0))
    assert lstm.ahead is not None  # a full history: the network answers
    ahead = lstm.predict(np.array([2.0, 2.5, 3.5]))
    assert ahead.shape == (3, 3) and np.isfinite(ahead).all()
    assert isinstance(make_predictor("kalman", str(pose_run / "run")), KalmanPredictor)


def test_a_run_that_is_not_a_pose_run_is_refused(tmp_path, pose_run):
    from gripflow.models.moving.train import load_pose_run

    with pytest.raises(CheckpointError, match="not readable"):
        load_pose_run(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({"model": "bc"}))
    with pytest.raises(CheckpointError, match="model 'bc', not pose"):
        load_pose_run(tmp_path)
    cfg = json.loads((pose_run / "run" / "config.json").read_text())
    cfg["history"] = "six"
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="trained on 'six' observations"):
        load_pose_run(tmp_path)
    with pytest.raises(CheckpointError, match="needs a `gripflow train pose` run"):
        from gripflow.models.moving.train import make_run_predictor

        make_run_predictor("mlp", None)


def test_a_run_whose_networks_do_not_load_is_refused(tmp_path, pose_run):
    import shutil

    from gripflow.models.moving.train import load_pose_run

    run = tmp_path / "run"
    shutil.copytree(pose_run / "run", run)
    (run / "lstm.pt").write_bytes(b"not a torch file")
    with pytest.raises(CheckpointError, match="lstm.pt: does not load"):
        load_pose_run(run)
    cfg = json.loads((run / "config.json").read_text())
    del cfg["kalman"]
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="not a pose run's config"):
        load_pose_run(run)


def test_the_static_baseline_holds_the_last_observation():
    s = StaticPredictor()
    s.update(0.0, (1.0, 2.0, 3.0))
    assert s.predict(5.0).tolist() == [1.0, 2.0, 3.0] and s.predict([1.0, 2.0]).shape == (2, 3)
