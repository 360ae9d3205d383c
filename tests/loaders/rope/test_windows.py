"""GraphDLODataset over LeRobot v3.0 datasets written with known values."""

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from gripflow.datasets.lerobot import Feature, LeRobotWriter
from gripflow.loaders import GraphDLODataset, GraphDLOFeatures, collate_batches
from gripflow.datasets.lerobot_reader import DatasetError

N = 4
LENGTHS = (30, 12, 25, 8)


def _write(root, *, names=("observation.rope.nodes", "action", "observation.rope.grasp_node", "label.ok"),
           bad=()):
    nodes_key, action_key, grasp_key, ok_key = names
    feats = {nodes_key: Feature("float32", (2 * N,)), action_key: Feature("float32", (3,)),
             grasp_key: Feature("int64", (1,)), ok_key: Feature("bool", (1,))}
    start = 0
    with LeRobotWriter(root, fps=2, features=feats) as w:
        for length in LENGTHS:
            g = np.arange(start, start + length)
            nodes = (g[:, None] * 100 + np.arange(2 * N)[None, :]).astype(np.float32)  # frame-coded values
            ok = np.ones((length, 1), bool)
            for b in bad:
                if start <= b < start + length:
                    ok[b - start] = False
            w.add_episode({nodes_key: nodes, action_key: np.repeat(g[:, None], 3, axis=1).astype(np.float32),
                           grasp_key: (g % (N + 1) - 1)[:, None], ok_key: ok}, {}, task="t")
            start += length
    return root


def test_windows_stay_inside_episodes(tmp_path):
    ds = GraphDLODataset(_write(tmp_path / "d"), horizon=5, split="all")
    assert len(ds) == sum(max(0, n - 5) for n in LENGTHS)
    ends = np.cumsum(LENGTHS)
    for t in ds.starts:
        e = np.searchsorted(ends, t, side="right")
        assert t + 5 < ends[e]


def test_sample_is_graphdlo_shaped_and_exact(tmp_path):
    ds = GraphDLODataset(_write(tmp_path / "d"), horizon=3, split="all")
    s = ds[7]
    t = int(ds.starts[7])
    assert s["nodes"].shape == (N, 2) and s["target"].shape == (3, N, 2) and s["actions"].shape == (4, 3)
    assert s["nodes"].dtype == torch.float32
    np.testing.assert_array_equal(s["nodes"].numpy().ravel(), t * 100 + np.arange(2 * N))
    np.testing.assert_array_equal(s["target"][0].numpy().ravel(), (t + 1) * 100 + np.arange(2 * N))
    np.testing.assert_array_equal(s["actions"][:, 0].numpy(), np.arange(t, t + 4))
    held = t % (N + 1) - 1
    expected = np.zeros(N, np.float32)
    if held >= 0:
        expected[held] = 1
    np.testing.assert_array_equal(s["grasp"].numpy(), expected)


def test_previous_is_the_frame_before_or_the_frame_itself_at_an_episode_start_or_after_a_flagged_frame(tmp_path):
    ds = GraphDLODataset(_write(tmp_path / "d", bad=(35,)), horizon=3, split="all")
    for t in (5, 30, 36):  # inside the first episode; the second's first frame; right after the flagged frame 35
        s = ds[int(np.flatnonzero(ds.starts == t)[0])]
        before = t if t in (30, 36) else t - 1
        np.testing.assert_array_equal(s["previous"].numpy().ravel(), before * 100 + np.arange(2 * N))
    assert ds.__getitems__([0, 1])["previous"].shape == (2, N, 2)
    # training's windows keep frames whose targets are flagged (NaN there): the frame before is never one
    part = GraphDLODataset(tmp_path / "d", horizon=3, split="all", partial_targets=True)
    assert torch.isfinite(part.__getitems__(np.arange(len(part)))["previous"]).all()
    s = part[int(np.flatnonzero(part.starts == 36)[0])]
    np.testing.assert_array_equal(s["previous"].numpy().ravel(), 36 * 100 + np.arange(2 * N))


def test_flagged_frames_are_left_out(tmp_path):
    ds = GraphDLODataset(_write(tmp_path / "d", bad=(10,)), horizon=4, split="all")
    assert not any(t <= 10 <= t + 4 for t in ds.starts)
    every = GraphDLODataset(tmp_path / "d", horizon=4, split="all", require_ok=False)
    assert len(every) == len(ds) + 5


def test_split_is_by_episode_and_deterministic(tmp_path):
    root = _write(tmp_path / "d")
    train = GraphDLODataset(root, horizon=2, split="train", seed=1)
    val = GraphDLODataset(root, horizon=2, split="val", seed=1)
    assert set(train.episodes) & set(val.episodes) == set()
    assert sorted(set(train.episodes) | set(val.episodes)) == [0, 1, 2, 3]
    assert list(GraphDLODataset(root, horizon=2, split="val", seed=1).episodes) == list(val.episodes)
    only = GraphDLODataset(root, horizon=2, episodes=[2])
    assert len(only) == LENGTHS[2] - 2


def test_other_feature_names(tmp_path):
    root = _write(tmp_path / "d", names=("obs.rope", "act", "obs.grasp", "ok"))
    with pytest.raises(DatasetError, match="missing features observation.rope.nodes, action") as info:
        GraphDLODataset(root)
    assert "obs.rope" in str(info.value)
    ds = GraphDLODataset(root, horizon=2, split="all", features=GraphDLOFeatures("obs.rope", "act", "obs.grasp", "ok"))
    assert len(ds) > 0


def test_bad_input(tmp_path):
    root = _write(tmp_path / "d")
    with pytest.raises(DatasetError, match="no window of horizon 40 fits .longest episode: 30"):
        GraphDLODataset(root, horizon=40, split="all")
    data = next((root / "data").glob("chunk-*/file-*.parquet"))
    data.write_bytes(data.read_bytes()[:200])
    with pytest.raises(DatasetError, match="corrupted parquet") as info:
        GraphDLODataset(root)
    assert str(data) in str(info.value)


def test_dataloader_with_two_persistent_workers_serves_whole_batches(tmp_path):
    ds = GraphDLODataset(_write(tmp_path / "d"), horizon=3, split="all")
    loader = DataLoader(ds, batch_size=8, shuffle=True, num_workers=2, persistent_workers=True,
                        collate_fn=collate_batches, generator=torch.Generator().manual_seed(0))
    seen = 0
    for _ in range(2):
        for batch in loader:
            assert batch["target"].shape[1:] == (3, N, 2)
            seen += len(batch["nodes"])
    assert seen == 2 * len(ds)


def test_partial_targets_keep_windows_and_mark_missing_steps(tmp_path):
    root = _write(tmp_path / "d", bad=(10,))
    strict = GraphDLODataset(root, horizon=5, split="all")
    partial = GraphDLODataset(root, horizon=5, split="all", partial_targets=True)
    assert set(strict.starts) < set(partial.starts)
    assert 10 not in partial.starts  # X^t itself must be usable
    k = int(np.flatnonzero(partial.starts == 7)[0])  # frames 8..12 are its targets; frame 10 is flagged
    target = partial[k]["target"].numpy()
    assert np.isnan(target[2]).all() and np.isfinite(np.delete(target, 2, axis=0)).all()


def test_opening_is_the_next_frames_and_stays_inside_its_episode(tmp_path):
    """With a state feature (x, y, θ, opening) each sample carries the opening each action leads to."""
    root = tmp_path / "d"
    feats = {"observation.rope.nodes": Feature("float32", (2 * N,)), "action": Feature("float32", (3,)),
             "observation.state": Feature("float32", (4,))}
    with LeRobotWriter(root, fps=2, features=feats) as w:
        start = 0
        for length in (9, 7):
            g = np.arange(start, start + length, dtype=np.float32)
            state = np.c_[g, g, g, g / 100]  # the opening codes the frame
            w.add_episode({"observation.rope.nodes": np.repeat(g[:, None], 2 * N, 1),
                           "action": np.c_[g + 1, g + 1, g + 1], "observation.state": state}, {}, task="t")
            start += length
    ds = GraphDLODataset(root, horizon=3, split="all", features=GraphDLOFeatures(grasp_node=None, ok=None))
    assert ds.has_opening
    for i, t in enumerate(ds.starts):
        got = ds[i]["opening"].numpy()
        last = 8 if t < 9 else 15  # an episode's last frame has no next one: its own opening stands in
        want = np.minimum(np.arange(t + 1, t + 5), last) / 100
        np.testing.assert_allclose(got, want, rtol=1e-6)
    plain = GraphDLODataset(_write(tmp_path / "p"), horizon=3, split="all")
    assert not plain.has_opening and "opening" not in plain[0]
