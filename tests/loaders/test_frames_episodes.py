"""FrameDataset and iter_episodes over a real labelled export: numeric values exact, images decoded from the video."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from gripflow.datasets import open_episode
from gripflow.loaders import DatasetError, FrameDataset, iter_episodes
from gripflow.datasets.lerobot_reader import read_columns


def _source_image(raw, episode: int, frame: int) -> np.ndarray:
    files = sorted((raw / "raw" / "episodes").glob("*.mcap"))
    with open_episode(files[episode]) as ep:
        for i, fr in enumerate(ep.frames()):
            if i == frame:
                return cv2.cvtColor(fr.image.decode(), cv2.COLOR_BGR2RGB)
    raise AssertionError("frame missing")


def test_frames_serve_numeric_features_and_decoded_images(label_dataset, label_raw):
    root, _ = label_dataset
    ds = FrameDataset(root)
    cols = read_columns(root, ["observation.rope.nodes_px", "episode_index", "frame_index"])
    assert len(ds) == len(cols["episode_index"])
    i = len(ds) - 3  # in the second episode
    s = ds[i]
    np.testing.assert_array_equal(s["observation.rope.nodes_px"].numpy(), cols["observation.rope.nodes_px"][i])
    img = s["observation.images.base"]
    assert img.shape == (3, 480, 640) and img.dtype == torch.float32 and 0 <= float(img.min()) <= float(img.max()) <= 1
    e, f = int(s["episode_index"]), int(s["frame_index"])
    assert e == 1
    truth = _source_image(label_raw, e, f)
    decoded = (img.permute(1, 2, 0).numpy() * 255).round()
    assert np.abs(decoded - truth).mean() < 6.0  # AV1 at crf 30: close, not exact


def test_frames_in_a_dataloader_with_workers(label_dataset):
    root, _ = label_dataset
    ds = FrameDataset(root, features=["label.ok", "label.length_px"], image_dtype="uint8", episodes=[0])
    loader = DataLoader(ds, batch_size=4, shuffle=False, num_workers=2, persistent_workers=True)
    batch = next(iter(loader))
    assert batch["observation.images.base"].shape == (4, 3, 480, 640)
    assert batch["observation.images.base"].dtype == torch.uint8
    assert batch["frame_index"].tolist() == [0, 1, 2, 3]


def test_episodes_iterate_in_order_with_images_in_order(label_dataset, label_raw):
    root, summary = label_dataset
    eps = list(iter_episodes(root, features=["label.length_px", "observation.rope.nodes"]))
    assert [e.index for e in eps] == [0, 1] and sum(e.length for e in eps) == summary.frames
    assert eps[0].data["observation.rope.nodes"].shape == (eps[0].length, 32)
    frames = list(eps[0].images())
    assert len(frames) == eps[0].length and frames[0].shape == (480, 640, 3)
    assert np.abs(frames[5].astype(float) - _source_image(label_raw, 0, 5)).mean() < 6.0
    assert "rope-thin" in eps[0].task


def test_unknown_features_and_episodes_are_named(label_dataset):
    root, _ = label_dataset
    with pytest.raises(DatasetError, match="missing numeric features nope; it has .*label.ok"):
        FrameDataset(root, features=["nope"])
    with pytest.raises(DatasetError, match=r"episodes \[7\] are not in the dataset"):
        list(iter_episodes(root, episodes=[7]))
    with pytest.raises(DatasetError, match="missing video features"):
        FrameDataset(root, images=["observation.images.top"])
