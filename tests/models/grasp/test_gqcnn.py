"""The GQ-CNN: Dex-Net 2.0's layers, its metrics, and a short training that learns a grasp rule it can see."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gripflow.loaders.grasp.tensors import GQCNNDataset
from gripflow.models.grasp.gqcnn import GQCNN, ChannelLRN, GQCNNSettings, classification_metrics, predict, roc_auc, train_gqcnn
from tests.loaders.grasp.test_tensors import synthetic_tensors


def test_layers_and_shapes():
    model = GQCNN()
    convs = [m for m in model.image if isinstance(m, torch.nn.Conv2d)]
    assert [(c.kernel_size, c.out_channels) for c in convs] == [((7, 7), 64), ((5, 5), 64), ((3, 3), 64), ((3, 3), 64)]
    assert sum(isinstance(m, torch.nn.LocalResponseNorm) for m in model.image) == 2
    assert model.pose[0].out_features == 16 and model.head[0].out_features == 1024
    out = model(torch.zeros(3, 1, 32, 32), torch.zeros(3, 1))
    assert tuple(out.shape) == (3, 2)


@pytest.mark.parametrize("size", [1, 4, 5, 9])
def test_the_running_sum_normalisation_is_torchs(size):
    """ChannelLRN gives torch's LocalResponseNorm, forward and backward, at the channel edges too."""
    torch.manual_seed(size)
    x = (torch.randn(3, 7, 5, 6, dtype=torch.float64) * 30).requires_grad_()
    ref, ours = torch.nn.LocalResponseNorm(size, 1e-4, 0.75, 2.0), ChannelLRN(size, 1e-4, 0.75, 2.0)
    a, b = ref(x), ours(x)
    torch.testing.assert_close(b, a, rtol=1e-12, atol=0)
    ga, = torch.autograd.grad((a * a.detach().sin()).sum(), x)
    gb, = torch.autograd.grad((b * a.detach().sin()).sum(), x)
    torch.testing.assert_close(gb, ga, rtol=1e-10, atol=1e-14)


def test_roc_auc_and_metrics():
    y = np.array([0, 0, 1, 1])
    assert roc_auc(np.array([0.1, 0.2, 0.8, 0.9]), y) == 1.0
    assert roc_auc(np.array([0.9, 0.8, 0.2, 0.1]), y) == 0.0
    assert roc_auc(np.array([0.5, 0.5, 0.5, 0.5]), y) == 0.5
    assert np.isnan(roc_auc(np.array([0.1, 0.2]), np.array([1, 1])))
    m = classification_metrics(np.array([0.1, 0.6, 0.7, 0.9]), y)
    assert m["accuracy"] == 0.75 and m["precision"] == pytest.approx(2 / 3) and m["recall"] == 1.0


def test_a_short_training_learns_which_grasps_fit(tmp_path):
    root = synthetic_tensors(tmp_path / "dn", objects=16)
    train = GQCNNDataset(root, split="train", split_mode="object", seed=0, augment=True)
    val = GQCNNDataset(root, split="val", split_mode="object", seed=0)
    # the default recipe but a smaller batch; the 7 epochs bound it (the minutes only guard a stuck machine)
    model, info = train_gqcnn(train, val, GQCNNSettings(minutes=10.0, epochs=7, batch_size=16, seed=0))
    d, p, y = val.arrays(np.arange(len(val)))
    metrics = classification_metrics(predict(model, d, p), y)
    assert metrics["roc_auc"] > 0.9, metrics
    losses = [h["loss"] for h in info["history"]]
    assert losses[-1] < 0.8 * losses[0], losses
    assert info["history"][-1]["steps"] > 0
    assert abs(float(model.norm[0]) - train.normalisation(subtract=True)["depth_mean"]) < 1e-6


def test_the_subtract_mode_sees_the_crop_relative_to_the_jaws():
    """gqcnn's im_depth_sub mode: raising the whole scene (crop and gripper depth alike) changes nothing."""
    import torch

    from gripflow.models.grasp.gqcnn import GQCNN

    torch.manual_seed(0)
    model = GQCNN(subtract=True).eval()
    depth = torch.rand(4, 1, 32, 32) * 0.01 + 0.7
    pose = torch.full((4, 1), 0.705)
    with torch.no_grad():
        model.pose[0].weight.zero_()  # the pose stream silenced: only the image stream's input matters
        a = model(depth, pose)
        b = model(depth + 0.05, pose + 0.05)
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
    plain = GQCNN(subtract=False).eval()
    plain.pose[0].weight.data.zero_()
    with torch.no_grad():
        assert not torch.allclose(plain(depth, pose), plain(depth + 0.05, pose + 0.05))
    state = model.state_dict()
    back = GQCNN()
    back.load_state_dict(state)
    assert bool(back.subtract)
