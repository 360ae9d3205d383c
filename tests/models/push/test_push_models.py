"""The push models: the rollout's geometry, the torch quasi-static model, training and evaluation end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gripflow.loaders.push.windows import PushWindows, load_push_data
from gripflow.models.push.evaluate import analytic_twist_fn, evaluate_push
from gripflow.models.push.nets import HybridTwist
from gripflow.models.push.rollout import rollout, static_rollout
from gripflow.models.push.train import PushTrainSettings, train_push


def test_a_fresh_hybrid_is_the_nominal_analytic_model():
    rng = np.random.default_rng(1)
    f = lambda a: torch.tensor(a, dtype=torch.float32)  # noqa: E731
    r, n, v = f(rng.uniform(-0.01, 0.01, (50, 2))), f(np.tile([0.0, 1.0], (50, 1))), f(rng.normal(0, 0.02, (50, 2)))
    analytic = f(rng.normal(0, 0.02, (50, 3)))
    out = HybridTwist()(r, n, v, torch.zeros(50, 3), analytic, torch.zeros(50, 12, 9), torch.full((50,), 0.0115),
                        torch.full((50,), 0.3))
    np.testing.assert_allclose(out.detach().numpy(), analytic.numpy())


def test_the_analytic_rollout_follows_the_object_better_than_standing_still(push_dataset):
    root, _ = push_dataset
    data = load_push_data(root)
    w = PushWindows.from_data(data, data.episodes, 5)
    pred = rollout(w, data.meta, analytic_twist_fn(w, data.meta))
    err = np.linalg.norm(pred[:, -1, :2] - w.target[:, -1, :2], axis=1).mean()
    still = np.linalg.norm(static_rollout(w)[:, -1, :2] - w.target[:, -1, :2], axis=1).mean()
    assert err < 0.8 * still


def test_train_and_eval_push_from_the_command_line(push_dataset, tmp_path, capsys):
    from gripflow.cli import main

    root, _ = push_dataset
    run = tmp_path / "run"
    assert main(["train", "push", str(root), "--out", str(run), "--minutes", "0.05", "--quiet"]) == 0
    assert {"learned.pt", "hybrid.pt", "config.json"} <= {p.name for p in run.iterdir()}
    assert json.loads((run / "config.json").read_text())["model"] == "push"
    capsys.readouterr()
    assert main(["eval", "push", str(run), str(root)]) == 0
    out = capsys.readouterr().out
    assert "analytic mm" in out and "physics mm" in out and "best model (" in out
    r = evaluate_push(run, root)
    assert r.split == "val" and r.windows > 0
    assert all(len(v) == 10 for v in r.errors["mm"].values())
    assert r.errors["mm"]["static"][9] > r.errors["mm"]["static"][0]  # the object moves away from where it was
    # the physics model (the pressure's own limit surface, the episode's parameters learned) beats the analytic one
    assert r.errors["mm"]["physics"][9] < r.errors["mm"]["analytic"][9] < r.errors["mm"]["static"][9]
    with pytest.raises(Exception, match="holds a training run"):
        train_push(root, run, settings=PushTrainSettings(minutes=0.01))
    split = json.loads((run / "config.json").read_text())["dataset"]
    # the weights are chosen on train episodes set aside, never on the held-out ones they are scored on
    assert set(split["select_episodes"]) <= set(split["train_episodes"])
    assert not set(split["train_episodes"]) & set(split["val_episodes"])


def test_a_discs_unseen_turn_is_left_out_of_the_loss():
    """A disc's labelled turn rate reads 0 (its turn is not observed): a model is not taught that discs do not
    turn, nor scored on it."""
    from gripflow.models.push.train import twist_loss

    target = torch.tensor([[0.01, 0.0, 0.0], [0.01, 0.0, 0.0]])
    pred = torch.tensor([[0.01, 0.0, 1.0], [0.01, 0.0, 1.0]])
    assert float(twist_loss(pred, target, torch.tensor([0.0, 0.0]))) == 0.0
    seen = float(twist_loss(pred, target, torch.tensor([1.0, 0.0])))
    assert seen == pytest.approx((1.0 / 2.0) ** 2 / 5)  # one seen turn among five scored numbers
    assert float(twist_loss(pred, target)) == pytest.approx((1.0 / 2.0) ** 2 * 2 / 6)


@pytest.mark.parametrize("name", ["push-cube", "push-t", "push-cylinder"])
def test_every_mpc_push_starts_with_the_fingers_clear_of_the_object(name):
    from shapely.geometry import Point, Polygon

    from gripflow.datasets import load_card
    from gripflow.datasets.push.contact import pusher_polygon_m
    from gripflow.loaders.push.windows import PushMeta
    from gripflow.models.push.mpc import APPROACH_M, MPCPusher

    meta = PushMeta.from_card(load_card(name))
    pusher = MPCPusher(meta, name, None)
    body = Point(0, 0).buffer(meta.disc_radius_m) if meta.disc_radius_m else Polygon(meta.footprint_m)
    assert len(pusher._candidates) >= 36
    for c, d, _ in pusher._candidates:  # lowered there, the fingers would start the push from inside the T
        start = c - d * (meta.pusher_m[0] / 2 + APPROACH_M)
        block = Polygon(pusher_polygon_m(meta.pusher_m, *start, float(np.arctan2(d[1], d[0]))))
        assert not block.intersects(body)
