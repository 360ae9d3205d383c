"""Push windows: the frames a push model learns from and is scored on, in the object's frame."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.datasets.push.mechanics import rotate
from gripflow.errors import DatasetError
from gripflow.loaders import PushDataset
from gripflow.loaders.push.windows import CONTEXT, PushWindows, load_push_data, observed_twist, split_episodes


def test_windows_are_in_the_start_frame_and_their_targets_are_the_labelled_poses(push_dataset):
    root, _ = push_dataset
    data = load_push_data(root)
    w = PushWindows.from_data(data, data.episodes, 5)
    assert len(w) > 10 and w.pusher.shape == (len(w), 6, 3) and w.target.shape == (len(w), 5, 3)
    i = len(w) // 2
    t0 = w.start[i]
    pose0, later = data.pose[t0], data.pose[t0 + 3]
    back = rotate(w.target[i, 2, :2], pose0[2])[0] + pose0[:2]  # step 3 back on the plate
    np.testing.assert_allclose(back, later[:2], atol=1e-9)
    assert w.target[i, 2, 2] == pytest.approx(later[2] - pose0[2])
    # every window starts touching: the fingers' block is next to the object's origin
    assert np.linalg.norm(w.pusher[:, 0, :2], axis=1).max() < 0.04
    # the context is the episode's past: the first push's windows have less of it than later ones
    filled = (np.abs(w.context).sum(axis=2) > 0).sum(axis=1)
    assert filled.min() < CONTEXT and filled.max() == CONTEXT


def test_the_observed_twist_of_a_pure_turn_about_the_centre_of_mass_has_no_velocity_there():
    com = np.array([0.0, 0.004])
    pose = np.array([[0.1, 0.05, 0.0]])
    turn = 0.001  # small within a frame: the twist is the motion's rate
    origin_after = pose[0, :2] + com - rotate(com, turn)[0]  # turned about the centre of mass
    tw = observed_twist(pose, np.array([[*origin_after, turn]]), com, 10)
    np.testing.assert_allclose(tw[0], [0.0, 0.0, 0.01], atol=1e-7)
    moved = observed_twist(pose, np.array([[0.101, 0.05, 0.0]]), com, 10)  # 1 mm along x in a frame
    np.testing.assert_allclose(moved[0], [0.01, 0.0, 0.0], atol=1e-12)


def test_the_torch_dataset_batches_and_splits_by_episode(push_dataset):
    root, _ = push_dataset
    train, val = PushDataset(root, horizon=4, split="train"), PushDataset(root, horizon=4, split="val")
    assert set(train.episodes).isdisjoint(val.episodes) and len(train) and len(val)
    b = train.__getitems__([0, 1, 2])
    assert b["actions"].shape == (3, 4, 2) and b["target"].shape == (3, 4, 3) and b["context"].shape[1] == CONTEXT
    assert train[0]["pose0"].shape == (3,)
    a, b2 = split_episodes(np.arange(10), 0.2, 0)
    assert len(b2) == 2 and set(a) | set(b2) == set(range(10))


def test_a_dataset_without_push_features_is_refused_listing_them(label_dataset):
    with pytest.raises(DatasetError, match="not a push dataset: it lacks observation.object.pose"):
        load_push_data(label_dataset[0])


def test_the_meta_holds_the_collision_block_and_pressure_and_old_datasets_still_load(push_dataset, tmp_path):
    import json
    import shutil

    from gripflow.datasets import load_card
    from gripflow.datasets.push.contact import block_half_m

    root, _ = push_dataset
    meta = load_push_data(root).meta["push-t"]
    card = load_card("push-t")
    # the block the cell collides (1 mm wider than the two fingers drawn), which the models roll out against
    assert meta.pusher_m[1] == pytest.approx(2 * block_half_m(card.gripper)[1])
    assert meta.pusher_m[1] == pytest.approx(2 * card.gripper.finger_width_m + 0.001)
    assert meta.pressure == card.push_object.pressure
    # the recorded pressure is what the loader reads; one labelled before it was recorded reads as uniform
    old = tmp_path / "old"
    shutil.copytree(root, old)
    prov_file = old / "meta" / "gripflow.json"
    prov = json.loads(prov_file.read_text())
    prov["push"]["pressure"] = "rim"
    prov_file.write_text(json.dumps(prov))
    assert load_push_data(old).meta["push-t"].pressure == "rim"
    del prov["push"]["pressure"]
    prov_file.write_text(json.dumps(prov))
    assert load_push_data(old).meta["push-t"].pressure == "uniform"
