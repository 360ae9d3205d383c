"""GraphDLO: the graph operator, the network, the loss, checkpoints, baselines, training and evaluation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from gripflow.datasets.lerobot import Feature, LeRobotWriter
from gripflow.models.rope.baselines import rigid_follow, static_rope
from gripflow.models.rope.graphdlo import (CheckpointError, GraphDLO, GraphDLOConfig, graphdlo_loss, load_checkpoint,
                                      normalized_adjacency, save_checkpoint)

N = 6


def test_normalized_adjacency_of_the_chain():
    a = normalized_adjacency(4)
    # ends have degree 1, inner nodes degree 2: Ã_ij = 1 / sqrt(d_i d_j) on the chain's edges
    np.testing.assert_allclose(a[0, 1], 1 / math.sqrt(2))
    np.testing.assert_allclose(a[1, 2], 1 / 2)
    np.testing.assert_allclose(a, a.T)
    assert np.count_nonzero(a) == 6 and np.all(np.diag(a) == 0)
    assert not np.any(normalized_adjacency(1))  # a lone node has degree 0: its row stays zero, no NaN


def test_message_passing_spreads_k_hops():
    model = GraphDLO(GraphDLOConfig(n_nodes=N, horizon=2, k_hops=2, hidden=8))
    nodes = torch.zeros(1, N, 2)
    grasp = torch.zeros(1, N)
    grasp[0, 0] = 1.0
    hops = model.hops(nodes, grasp)[0]  # per node: [x, g] at hop 0, 1, 2
    assert hops.shape == (N, 9)
    g_by_hop = hops[:, [2, 5, 8]]
    assert torch.count_nonzero(g_by_hop[:, 0]) == 1 and torch.count_nonzero(g_by_hop[:, 1]) == 1
    assert g_by_hop[2, 2] > 0 and g_by_hop[3:, 2].abs().sum() == 0  # two hops reach node 2, not node 3


@pytest.mark.parametrize("head", ["node", "flat"])
@pytest.mark.parametrize("opening,z,history", [(False, False, False), (True, False, False), (True, True, False),
                                               (True, True, True)])
def test_untrained_model_is_the_static_rope_and_shapes_are_checked(head, opening, z, history):
    c = GraphDLOConfig(n_nodes=N, horizon=3, hidden=16, head=head, opening=opening, z=z, history=history)
    model = GraphDLO(c)
    nodes = torch.rand(5, N, 2)
    grip = torch.rand(5, 4) if opening else None
    height = torch.rand(5, 4) if z else None
    before = torch.rand(5, N, 2) if history else None
    out = model(nodes, torch.zeros(5, N), torch.rand(5, 4, 3), grip, height, before)
    assert out.shape == (5, 3, N, 2)
    torch.testing.assert_close(out, nodes.unsqueeze(1).expand(-1, 3, -1, -1))
    with pytest.raises(ValueError, match="actions"):
        model(nodes, torch.zeros(5, N), torch.rand(5, 3, 3), grip, height, before)
    if opening:
        with pytest.raises(ValueError, match="opening"):
            model(nodes, torch.zeros(5, N), torch.rand(5, 4, 3), None, height, before)
    if z:
        with pytest.raises(ValueError, match="height"):
            model(nodes, torch.zeros(5, N), torch.rand(5, 4, 3), grip, None, before)
    if history:
        with pytest.raises(ValueError, match="previous nodes"):
            model(nodes, torch.zeros(5, N), torch.rand(5, 4, 3), grip, height)
        with pytest.raises(ValueError, match="previous nodes"):
            model(nodes, torch.zeros(5, N), torch.rand(5, 4, 3), grip, height, before[:, :-1])


def test_the_ropes_motion_over_the_last_frame_is_an_input_the_prediction_depends_on():
    """A rope still moving and one at rest in the same place go on differently."""
    torch.manual_seed(0)
    model = GraphDLO(GraphDLOConfig(n_nodes=N, horizon=3, hidden=16))
    torch.nn.init.normal_(model.mlp[-1].weight, std=0.1)
    nodes, actions, grip, z = torch.rand(2, N, 2), torch.rand(2, 4, 3), torch.zeros(2, 4), torch.zeros(2, 4)
    at_rest = model(nodes, torch.zeros(2, N), actions, grip, z, nodes)
    moving = model(nodes, torch.zeros(2, N), actions, grip, z, nodes - 0.01)
    assert (at_rest - moving).abs().max() > 1e-4


def test_the_height_is_an_input_the_prediction_depends_on():
    """A closed gripper lifted and one lowered to push are different actions to the model."""
    torch.manual_seed(0)
    model = GraphDLO(GraphDLOConfig(n_nodes=N, horizon=3, hidden=16, history=False))
    torch.nn.init.normal_(model.mlp[-1].weight, std=0.1)
    assert model.action_dims == 5
    nodes, actions, grip = torch.rand(2, N, 2), torch.rand(2, 4, 3), torch.zeros(2, 4)
    lowered = model(nodes, torch.zeros(2, N), actions, grip, torch.zeros(2, 4))
    lifted = model(nodes, torch.zeros(2, N), actions, grip, torch.ones(2, 4))
    assert (lowered - lifted).abs().max() > 1e-4


def test_a_run_saved_before_the_opening_input_loads_as_the_paper_inputs():
    old = {k: v for k, v in vars(GraphDLOConfig(n_nodes=N)).items() if k not in ("opening", "z", "history")}
    back = GraphDLOConfig.from_dict(old)
    assert back.opening is False and back.z is False and back.history is False
    assert GraphDLOConfig().opening is True and GraphDLOConfig().z is True and GraphDLOConfig().history is True


def test_a_run_saved_before_the_height_input_loads_and_predicts_without_it(tmp_path):
    """A checkpoint from before z (its config.json has no "z") loads as the no-z model and runs."""
    c = GraphDLOConfig(n_nodes=N, horizon=3, hidden=16, z=False, history=False)
    save_checkpoint(GraphDLO(c), tmp_path / "run")
    cfg_file = tmp_path / "run" / "config.json"
    cfg = json.loads(cfg_file.read_text())
    cfg["config"].pop("z")
    cfg["config"].pop("history")
    cfg_file.write_text(json.dumps(cfg))
    model = load_checkpoint(tmp_path / "run")
    assert model.config.z is False and model.config.history is False and model.action_dims == 4
    out = model(torch.rand(2, N, 2), torch.zeros(2, N), torch.rand(2, 4, 3), torch.rand(2, 4))
    assert out.shape == (2, 3, N, 2)


def test_centred_model_sees_the_same_motion_anywhere():
    """Shifting the rope and the gripper's path together shifts the prediction by the same amount."""
    torch.manual_seed(0)
    model = GraphDLO(GraphDLOConfig(n_nodes=N, horizon=3, hidden=16, opening=False, z=False))
    torch.nn.init.normal_(model.mlp[-1].weight, std=0.1)
    nodes, actions = torch.rand(2, N, 2), torch.rand(2, 4, 3)
    grasp = torch.zeros(2, N)
    grasp[0, 2] = 1
    shift = torch.tensor([0.1, -0.05])
    before = nodes + 0.01 * torch.rand(2, N, 2)
    a = model(nodes, grasp, actions, previous=before)
    b = model(nodes + shift, grasp, torch.cat([actions[..., :2] + shift, actions[..., 2:]], -1), previous=before + shift)
    torch.testing.assert_close(b, a + shift, atol=1e-5, rtol=0)


def test_loss_is_zero_only_for_the_truth_and_the_cosine_term_sees_shape():
    nodes = torch.rand(4, N, 2)
    target = (nodes.unsqueeze(1) + torch.tensor([0.01, 0.0])).expand(-1, 2, -1, -1)
    assert float(graphdlo_loss(target, target, nodes, alpha=0.5)) == pytest.approx(0.0, abs=1e-6)
    centre = target.mean(dim=2, keepdim=True)
    shifted = target + 0.05  # right shape, wrong place: only the MSE sees it
    mirrored = 2 * centre - target  # the shape turned through 180 degrees about its centroid
    rel = target - centre
    turned = centre + torch.stack([-rel[..., 1], rel[..., 0]], -1)  # turned through 90 degrees
    assert float(graphdlo_loss(shifted, target, nodes, alpha=0.0)) == pytest.approx(0.0, abs=1e-5)
    assert float(graphdlo_loss(shifted, target, nodes, alpha=1.0)) == pytest.approx(0.05 ** 2, rel=1e-4)
    assert float(graphdlo_loss(mirrored, target, nodes, alpha=0.0)) == pytest.approx(2.0, abs=1e-5)
    assert float(graphdlo_loss(turned, target, nodes, alpha=0.0)) == pytest.approx(1.0, abs=1e-5)


def test_the_distance_loss_is_the_mean_node_distance_the_model_is_scored_by():
    nodes = torch.rand(3, N, 2)
    target = nodes.unsqueeze(1).repeat(1, 2, 1, 1)
    pred = target.clone()
    pred[..., 0] += 0.03
    pred[0, 1, :, 1] += 0.04  # one state 5 cm off (3-4-5), the others 3 cm
    expected = (0.05 + 5 * 0.03) / 6
    assert float(graphdlo_loss(pred, target, nodes, alpha=0.5, loss="distance")) == pytest.approx(expected, rel=1e-5)
    # unlike the squared error it weighs a large miss by its size, not its square
    assert float(graphdlo_loss(pred, target, nodes, alpha=1.0)) == pytest.approx(
        (0.05 ** 2 + 5 * 0.03 ** 2) / 12, rel=1e-4)
    target[0, 1] = float("nan")  # a missing label is left out, as by the paper's loss
    assert float(graphdlo_loss(pred, target, nodes, alpha=0.5, loss="distance")) == pytest.approx(0.03, rel=1e-5)
    torch.testing.assert_close(graphdlo_loss(target.nan_to_num(), target.nan_to_num(), nodes, alpha=0.5,
                                             loss="distance"), torch.tensor(1e-5), atol=1e-6, rtol=0)


def test_runs_saved_before_the_loss_choice_load_as_the_papers_loss():
    old = {k: v for k, v in vars(GraphDLOConfig(n_nodes=N)).items() if k != "loss"}
    assert GraphDLOConfig.from_dict(old).loss == "mse" and GraphDLOConfig().loss == "distance"
    with pytest.raises(ValueError, match="loss must be one of"):
        GraphDLOConfig(loss="huber")
    with pytest.raises(ValueError, match="loss must be one of"):
        graphdlo_loss(torch.zeros(1, 1, N, 2), torch.zeros(1, 1, N, 2), torch.zeros(1, N, 2), alpha=0.5, loss="l1")


def test_loss_leaves_out_missing_target_steps():
    nodes = torch.rand(2, N, 2)
    target = nodes.unsqueeze(1).repeat(1, 3, 1, 1)
    pred = target.clone()
    target[0, 1] = float("nan")  # a frame without a usable label
    pred[0, 1] = 5.0  # whatever the model says there does not count
    loss = graphdlo_loss(pred, target, nodes, alpha=0.5)
    assert torch.isfinite(loss) and float(loss) == pytest.approx(0.0, abs=1e-6)


def test_checkpoint_round_trip_and_refusals(tmp_path):
    c = GraphDLOConfig(n_nodes=N, horizon=3, hidden=16)
    model = GraphDLO(c)
    torch.nn.init.normal_(model.mlp[-1].weight)
    save_checkpoint(model, tmp_path / "run")
    back = load_checkpoint(tmp_path / "run", expected=c)
    x = (torch.rand(2, N, 2), torch.zeros(2, N), torch.rand(2, 4, 3), torch.rand(2, 4), torch.rand(2, 4),
         torch.rand(2, N, 2))
    torch.testing.assert_close(back(*x), model(*x))
    with pytest.raises(CheckpointError, match=r"hidden: checkpoint 16, expected 32"):
        load_checkpoint(tmp_path / "run", expected=GraphDLOConfig(n_nodes=N, horizon=3, hidden=32))
    with pytest.raises(CheckpointError, match=r"opening: checkpoint True, expected False"):
        load_checkpoint(tmp_path / "run", expected=GraphDLOConfig(n_nodes=N, horizon=3, hidden=16, opening=False))
    with pytest.raises(CheckpointError, match=r"z: checkpoint True, expected False"):
        load_checkpoint(tmp_path / "run", expected=GraphDLOConfig(n_nodes=N, horizon=3, hidden=16, z=False))
    with pytest.raises(CheckpointError, match=r"history: checkpoint True, expected False"):
        load_checkpoint(tmp_path / "run", expected=GraphDLOConfig(n_nodes=N, horizon=3, hidden=16, history=False))
    (tmp_path / "run" / "model.pt").write_bytes(b"torn")
    with pytest.raises(CheckpointError, match="model.pt: not a readable checkpoint"):
        load_checkpoint(tmp_path / "run")
    with pytest.raises(CheckpointError, match="is .* a `gripflow train` run"):
        load_checkpoint(tmp_path / "nothing")


def test_rigid_follow_translates_and_turns_with_the_gripper():
    nodes = np.array([[[0.5, 0.5], [0.6, 0.5], [0.7, 0.5]]], np.float32)
    grasp = np.array([[1.0, 0.0, 0.0]])
    # the gripper at (0.5, 0.5), θ = 0, moves by +0.1 in y and turns by π/2 over one step
    actions = np.array([[[0.5, 0.6, 0.5], [0.5, 0.6, 0.5]]], np.float32)
    out = rigid_follow(nodes, grasp, actions, gripper=np.array([[0.5, 0.5, 0.0]]))
    np.testing.assert_allclose(out[0, 0], [[0.5, 0.6], [0.5, 0.7], [0.5, 0.8]], atol=1e-6)
    not_held = rigid_follow(nodes, np.zeros((1, 3)), actions, gripper=np.array([[0.5, 0.5, 0.0]]))
    np.testing.assert_array_equal(not_held, static_rope(nodes, 1))


def _dynamics_dataset(root, episodes=12, length=40, seed=0):
    """Episodes where a grasped rope translates with the gripper: learnable, and static is wrong."""
    rng = np.random.default_rng(seed)
    xy = tuple(f"{a}{i}" for i in range(N) for a in "xy")
    feats = {"observation.rope.nodes": Feature("float32", (2 * N,), xy), "action": Feature("float32", (3,)),
             "observation.rope.grasp_node": Feature("int64", (1,)), "label.ok": Feature("bool", (1,)),
             "observation.state": Feature("float32", (4,))}
    with LeRobotWriter(root, fps=2, features=feats) as w:
        for _ in range(episodes):
            base = np.stack([np.linspace(0.3, 0.6, N), np.full(N, 0.5)], 1) + rng.normal(0, 0.02, (N, 2))
            steps = rng.normal(0, 0.01, (length, 2)).cumsum(0)
            nodes = base[None] + steps[:, None]
            grip = nodes[:, 0]
            state = np.c_[grip, np.zeros((length, 2))]
            action = np.r_[state[1:, :3], state[-1:, :3]]
            w.add_episode({"observation.rope.nodes": nodes.reshape(length, -1).astype(np.float32),
                           "action": action.astype(np.float32), "observation.state": state.astype(np.float32),
                           "observation.rope.grasp_node": np.zeros((length, 1), np.int64),
                           "label.ok": np.ones((length, 1), bool)}, {}, task="t")
    return root


def test_training_beats_the_static_rope_and_eval_reports_every_horizon(tmp_path):
    from gripflow.models.rope.evaluate import evaluate_graphdlo
    from gripflow.models.rope.train import TrainSettings, train_graphdlo

    ds = _dynamics_dataset(tmp_path / "ds")
    r = train_graphdlo(ds, tmp_path / "run", GraphDLOConfig(horizon=4, hidden=64),
                       TrainSettings(minutes=0.3, epochs=60, batch_size=64, lr=3e-3))
    assert r.epochs > 0 and (tmp_path / "run" / "model.pt").exists()
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert set(cfg["dataset"]["val_episodes"]).isdisjoint(cfg["dataset"]["train_episodes"])
    ev = evaluate_graphdlo(tmp_path / "run", ds)
    assert ev.split == "val" and ev.episodes == cfg["dataset"]["val_episodes"]
    e = ev.errors["norm"]
    assert len(e["model"]) == 4 and e["model"][3] < 0.5 * e["static"][3]
    # the rope here moves exactly as rigid follow says: that baseline is near perfect
    assert e["rigid_follow"][3] < 1e-5
    assert "mm" not in ev.errors  # a dataset that does not record its units is evaluated in normalised units only
    with pytest.raises(Exception, match="already|holds a training run"):
        train_graphdlo(ds, tmp_path / "run", GraphDLOConfig(horizon=4, hidden=64), TrainSettings(minutes=0.01))


def test_horizon_longer_than_every_episode_is_refused(tmp_path):
    from gripflow.loaders import DatasetError
    from gripflow.models.rope.train import TrainSettings, train_graphdlo

    ds = _dynamics_dataset(tmp_path / "ds", episodes=3, length=8)
    with pytest.raises(DatasetError, match="longest episode: 8 frames"):
        train_graphdlo(ds, tmp_path / "run", GraphDLOConfig(horizon=10), TrainSettings(minutes=0.01))


def test_the_command_lines_mse_flag_trains_on_the_papers_loss(tmp_path):
    from gripflow.models.rope.train import train_from_options

    ds = _dynamics_dataset(tmp_path / "ds")
    base = {"horizon": 4, "hidden": 16, "k_hops": 3, "alpha": 0.9, "no_opening": False, "minutes": 0.02, "epochs": 1}
    for flag, loss in ((False, "distance"), (True, "mse")):
        train_from_options(ds, tmp_path / loss, {**base, "mse": flag})
        assert load_checkpoint(tmp_path / loss).config.loss == loss
        assert load_checkpoint(tmp_path / loss).config.history is True
    train_from_options(ds, tmp_path / "paper", {**base, "no_history": True})
    assert load_checkpoint(tmp_path / "paper").config.history is False


def test_the_command_lines_defaults_are_the_models():
    from gripflow.models.rope import MODELS

    defaults = {o.dest: o.default for o in MODELS[0].options}
    c = GraphDLOConfig()
    assert (defaults["horizon"], defaults["hidden"], defaults["k_hops"], defaults["alpha"]) == \
        (c.horizon, c.hidden, c.k_hops, c.alpha)
    assert not defaults["no_history"] and not defaults["no_z"] and not defaults["no_opening"]


def test_augmentation_turns_the_previous_frame_with_the_rope():
    """The motion over the last frame turns and mirrors with the window: its length in metres is kept."""
    from gripflow.models.rope.train import augment

    torch.manual_seed(0)
    scale = (0.22, 0.16)
    nodes = 0.4 + 0.2 * torch.rand(8, N, 2)
    before = nodes + 0.01 * torch.randn(8, N, 2)
    batch = {"nodes": nodes, "grasp": torch.zeros(8, N), "actions": torch.rand(8, 4, 3),
             "target": nodes.unsqueeze(1).repeat(1, 3, 1, 1), "previous": before}
    out = augment(batch, scale, torch.Generator().manual_seed(1))
    m = torch.tensor(scale)
    torch.testing.assert_close(((out["nodes"] - out["previous"]) * m).norm(dim=-1), ((nodes - before) * m).norm(dim=-1))
    assert not torch.allclose(out["previous"], before)  # it did turn
    still = augment({**batch, "previous": nodes}, scale, torch.Generator().manual_seed(1))
    torch.testing.assert_close(still["previous"], still["nodes"])
