"""The moving-object environment and its recording: the carrier moves the object along its path, the observer sees it
at 5 Hz with noise and latency, and `gripflow collect` / `gripflow label` turn episodes into tracks a predictor reads."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from gripflow.cli import main  # noqa: E402
from gripflow.collectors.run import collect  # noqa: E402
from gripflow.datasets import load_card  # noqa: E402
from gripflow.datasets.moving import schema  # noqa: E402
from gripflow.datasets.moving.paths import KINDS, path_pose  # noqa: E402
from gripflow.envs.moving import MovingGraspEnv  # noqa: E402


@pytest.mark.parametrize("kind", KINDS)
def test_the_carrier_moves_the_object_along_its_path(kind):
    env = MovingGraspEnv("moving-primitives")
    obs, info = env.reset(seed=4, options={"path": kind})
    assert env.path.kind == kind and set(obs) == {"state", "object_pose", "observed", "object_age_s"}
    worst = 0.0
    truncated = False
    while not truncated:
        obs, _r, _term, truncated, info = env.step(np.zeros(5))
        want = path_pose(env.path, info["t_s"])[0]
        worst = max(worst, np.hypot(*(info["true_pose"][:2] - want[:2])),
                    abs(info["true_pose"][3] - want[2]) * 0.02)
    assert worst < 0.001  # within a millimetre (and a turn of 1/20 rad) all the way
    assert info["t_s"] == pytest.approx(env.motion.duration_s) and info["carried"]
    assert (len(env.obstacle_bodies) == env.motion.obstacles) == (kind == "obstacles")
    env.close()


def test_observations_arrive_at_5_hz_late_and_noisy():
    card = load_card("moving-primitives", overrides={"motion.paths": ["linear"]})
    env = MovingGraspEnv(card)
    obs, info = env.reset(seed=1)
    arrived, errors = [], []
    truth = {0.0: info["true_pose"]}
    truncated = False
    while not truncated:
        obs, _r, _t, truncated, info = env.step(np.zeros(5))
        truth[round(info["t_s"], 3)] = info["true_pose"]
        if obs["observed"][0]:
            made = round(info["t_s"] - float(obs["object_age_s"][0]), 3)
            arrived.append(info["t_s"])
            errors.append(obs["object_pose"][:2] - truth[made][:2])
    m = card.motion
    # one every 0.2 s, each reaching the controller at the first step its latency after it was made
    assert np.diff(arrived) == pytest.approx(1 / m.observe_hz)
    assert 0.0 <= arrived[0] - (0.2 + m.latency_s) < env.step_s
    assert np.std(np.concatenate(errors)) == pytest.approx(m.noise_m, rel=0.35)
    env.close()


def test_it_is_a_registered_gymnasium_environment_that_passes_the_checker():
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    import gripflow.envs  # noqa: F401  (registers it)

    env = gymnasium.make("gripflow/MovingGraspCloudGripper-v0", card="moving-primitives")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.close()


def test_the_card_and_the_environment_agree_on_the_clock():
    from gripflow.datasets.moving.card import STEP_SUBSTEPS
    from gripflow.envs.grasp import SUBSTEPS
    from gripflow.errors import GripflowError

    assert STEP_SUBSTEPS == SUBSTEPS
    env = MovingGraspEnv("moving-primitives")
    env.reset(seed=0)
    assert env.step_s * env.card.fps == pytest.approx(1.0)
    with pytest.raises(ValueError, match="options\\['path'\\] must be one of"):
        env.reset(seed=0, options={"path": "zigzag"})
    env.close()
    with pytest.raises(GripflowError, match="fps: a moving card records one frame per environment step"):
        load_card("moving-primitives", overrides={"fps": 10})
    with pytest.raises(GripflowError, match="motion.checkpoint: /nonexistent holds no config.json"):
        load_card("moving-primitives", overrides={"motion.controller": "dynamic", "motion.predictor": "mlp",
                                                  "motion.checkpoint": "/nonexistent"})


def test_the_same_seed_gives_the_same_episode():
    def run():
        env = MovingGraspEnv("moving-primitives")
        obs, _ = env.reset(seed=9, options={"path": "sinusoidal"})
        out = [obs["object_pose"].copy()]
        for _ in range(40):
            obs, *_ = env.step(np.array([0.3, -0.2, -0.5, 0.1, 0.0]))
            out.append(np.concatenate([obs["object_pose"], obs["state"]]))
        env.close()
        return np.concatenate(out)

    assert run().tobytes() == run().tobytes()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("moving")
    card = load_card("moving-primitives", overrides={"motion.duration_s": 3.2})
    collect(card, tmp / "raw", episodes=4, seed=3)
    assert main(["label", str(tmp / "raw"), "--out", str(tmp / "ds"), "--workers", "1", "--quiet"]) == 0
    return tmp


def test_collect_and_label_write_tracks_that_read_back(recorded):
    from gripflow.loaders.moving.tracks import HISTORY, load_tracks, windows

    info = json.loads((recorded / "ds" / "meta" / "info.json").read_text())
    for key in (*schema.REQUIRED, schema.CARRIED, schema.SUCCESS, schema.VIDEO, schema.OK):
        assert key in info["features"], key
    tracks = load_tracks(recorded / "ds")
    # episode i takes the card's paths in turn
    assert [t.kind for t in sorted(tracks, key=lambda t: t.episode)] == list(KINDS)
    for tr in tracks:
        assert len(tr.t_s) == 80 and tr.carried.all()
        assert np.diff(tr.obs_t_s) == pytest.approx(0.2)  # when each observation was made
        err = tr.obs_pose[:, :2] - tr.truth_at(tr.obs_t_s)[:, :2]
        assert 0.0005 < np.sqrt((err ** 2).mean()) < 0.005
    # 3.2 s episodes: windows start with a full history and end a second before the episode does
    w = windows(tracks)
    assert len(w) > 0 and w.history.shape[1:] == (HISTORY, 4)
    assert (w.t_s >= 0.2 * (HISTORY - 1) - 1e-9).all()
    assert (w.t_s + 1.0 <= 3.16 + 1e-9).all()  # the last step recorded is at 3.16 s
    # the targets are the truth in the window's frame: at horizon 0 the newest observation's true pose
    from gripflow.loaders.moving.tracks import from_canonical

    back = from_canonical(w.targets[:, 0], (w.origin[0], w.angle[0]))[0]
    tr = next(t for t in tracks if t.episode == w.episode[0])
    assert back[:2] == pytest.approx(tr.truth_at([w.t_s[0]])[0, :2], abs=1e-6)


def test_an_episode_is_the_same_bytes_under_the_same_seed(tmp_path):
    card = load_card("moving-primitives", overrides={"motion.duration_s": 1.0})
    digests = []
    for name in ("a", "b"):
        collect(card, tmp_path / name, episodes=1, seed=11)
        f = sorted((tmp_path / name / "episodes").glob("*.mcap"))[0]
        digests.append(hashlib.sha256(f.read_bytes()).hexdigest())
    assert digests[0] == digests[1]


def test_labelling_another_tasks_episode_names_the_task(recorded, tmp_path):
    from gripflow.errors import EpisodeError
    from gripflow.labelers.moving.episode import label_episode

    collect(load_card("grasp-primitives"), tmp_path / "g", episodes=1, seed=1)
    f = sorted((tmp_path / "g" / "episodes").glob("*.mcap"))[0]
    with pytest.raises(EpisodeError, match="not a moving-object episode"):
        label_episode(f)
