"""The LeRobot v3.0 writer: write then read back every feature, its stats, and its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gripflow.datasets.lerobot import DATASET_FORMAT, Feature, LeRobotWriter
from gripflow.errors import OutputError


def _episode(rng, n: int, h: int = 64, w: int = 96):
    data = {"observation.state": rng.normal(size=(n, 4)).astype(np.float32),
            "label.ok": rng.random((n, 1)) > 0.3,
            "observation.rope.grasp_node": rng.integers(-1, 16, size=(n, 1))}
    # smooth images (the codec is lossy): a gradient that moves with the frame
    yy, xx = np.mgrid[0:h, 0:w]
    frames = [np.stack([(xx * 2 + 5 * t) % 256, (yy * 3 + 7 * t) % 256, np.full_like(xx, 40 + t)], -1).astype(np.uint8)
              for t in range(n)]
    return data, frames


FEATURES = {"observation.images.base": Feature("video", (64, 96, 3), ("height", "width", "channels")),
            "observation.state": Feature("float32", (4,), ("x", "y", "theta", "opening")),
            "label.ok": Feature("bool", (1,), ("ok",)),
            "observation.rope.grasp_node": Feature("int64", (1,), ("node",))}


def test_write_then_read_every_feature(tmp_path):
    from gripflow.loaders import iter_episodes

    rng = np.random.default_rng(0)
    episodes = [_episode(rng, 12), _episode(rng, 7)]
    root = tmp_path / "ds"
    with LeRobotWriter(root, fps=5, features=FEATURES, robot_type="cloudgripper", extra_info={"note": "x"}) as w:
        for i, (data, frames) in enumerate(episodes):
            assert w.add_episode(data, {"observation.images.base": iter(frames)}, task=f"task {i % 1}") == i
    assert not (tmp_path / "ds.partial").exists() and not (tmp_path / ".ds.lock").exists()
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 5 and info["total_frames"] == 19
    assert info["features"]["observation.state"]["shape"] == [4]
    assert json.loads((root / "meta" / "gripflow.json").read_text()) == {"format": DATASET_FORMAT, "note": "x"}
    stats = json.loads((root / "meta" / "stats.json").read_text())
    all_state = np.concatenate([d["observation.state"] for d, _ in episodes])
    np.testing.assert_allclose(stats["observation.state"]["mean"], all_state.mean(axis=0), rtol=1e-5)
    back = list(iter_episodes(root, images=True))
    assert [e.length for e in back] == [12, 7] and back[1].task == "task 0"
    for (data, frames), ep in zip(episodes, back):
        for key, values in data.items():
            np.testing.assert_array_equal(ep.data[key].reshape(values.shape), values)
        decoded = list(ep.images())
        assert len(decoded) == len(frames)
        err = np.mean([np.abs(a.astype(int) - b.astype(int)).mean() for a, b in zip(decoded, frames)])
        assert err < 6.0, err  # AV1 is lossy; a shifted or swapped frame would be far off


def test_a_failed_write_leaves_nothing_and_unlocks(tmp_path):
    root = tmp_path / "ds"
    rng = np.random.default_rng(1)
    data, frames = _episode(rng, 5)
    with pytest.raises(ValueError, match="video frames for an episode of 5"):
        with LeRobotWriter(root, fps=5, features=FEATURES) as w:
            w.add_episode(data, {"observation.images.base": iter(frames[:3])}, task="t")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    with LeRobotWriter(root, fps=5, features=FEATURES) as w:  # the lock was let go
        w.add_episode(data, {"observation.images.base": iter(frames)}, task="t")
    assert (root / "meta" / "info.json").exists()


def test_only_a_gripflow_dataset_is_replaced(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.md").write_text("mine")
    with pytest.raises(OutputError, match="not a gripflow dataset"):
        LeRobotWriter(mine, fps=5, features=FEATURES)
    assert (mine / "notes.md").read_text() == "mine" and not (tmp_path / ".mine.lock").exists()
