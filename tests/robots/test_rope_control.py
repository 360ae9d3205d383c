"""Rope shape control through the API: the moves, the heuristic, GraphDLO's planner plumbing."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.collectors.api.cells import LiveRope
from gripflow.collectors.api.host import CellHost
from gripflow.collectors.api.server import ServerThread
from gripflow.errors import CheckpointError
from gripflow.robots.client import RobotClient
from gripflow.robots.rope_control import (FarthestNodePlanner, GraphDLOPlanner, RopeMove, control_rope, move_poses,
                                          node_error_mm)

KEY = "rope-key-3c9d"


def _target(card, index):
    """The rope of episode ``index`` after two drags: reachable from the episode's start."""
    with LiveRope(card, 0, index) as cell:
        for j, d in ((3, (0.03, 0.01)), (12, (-0.01, 0.03))):
            nodes = cell.truth()["rope/nodes_m"]
            for pose, _ in move_poses(card, cell.gripper, nodes, RopeMove(j, nodes[j, :2] + np.array(d))):
                cell.move(pose)
        return cell.truth()["rope/nodes_m"]


def test_a_move_grasps_its_node_drags_it_and_lets_go(small_rope_card):
    card = small_rope_card
    with LiveRope(card, 0, 0) as cell:
        nodes = cell.truth()["rope/nodes_m"]
        goal = nodes[5, :2] + np.array([0.02, -0.01])
        poses = move_poses(card, cell.gripper, nodes, RopeMove(5, goal))
        assert len(poses) == 5 * card.episode.poses_per_transition
        for pose, mode in poses:
            cell.move(pose)
            if mode == "grasp":
                assert int(cell.truth()["rope/grasped_node"]) == 5
        after = cell.truth()["rope/nodes_m"]
        assert int(cell.truth()["rope/grasped_node"]) == -1  # let go
    assert np.linalg.norm(after[5, :2] - goal) < 0.004  # the held node went where it was dragged
    assert np.linalg.norm(after[0, :2] - nodes[0, :2]) < np.linalg.norm(after[5, :2] - nodes[5, :2])


def test_the_heuristic_brings_the_served_rope_nearer_its_target(small_rope_card):
    card = small_rope_card
    target = _target(card, 1)
    host = CellHost(card, 0)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        client.reset(episode=1)
        run = control_rope(client, card, FarthestNodePlanner(card), target, moves=3)
    host.close()
    assert len(run.errors_mm) == 4 and len(run.moves) == 3
    assert run.errors_mm[0] > 10 and run.final_error_mm < 0.5 * run.errors_mm[0]
    assert node_error_mm(target, target) == 0.0


def test_graphdlos_planner_feeds_the_model_its_candidate_drags(small_rope_card, tmp_path):
    from gripflow.models.rope.graphdlo import GraphDLO, GraphDLOConfig, save_checkpoint

    card = small_rope_card
    save_checkpoint(GraphDLO(GraphDLOConfig(horizon=10, hidden=32, opening=True)), tmp_path / "run")
    planner = GraphDLOPlanner(tmp_path / "run", card, search="cem", population=8, iterations=2, elites=2)
    with LiveRope(card, 0, 2) as cell:
        nodes = cell.truth()["rope/nodes_m"]
    node = np.array([0, 7, 15])
    end = planner.predict_end(nodes, node, nodes[node, :2] + 0.01)
    # an untrained GraphDLO is the static rope: every candidate's predicted end is the rope as it is, in metres
    assert end.shape == (3, len(nodes), 2) and np.allclose(end, nodes[None, :, :2], atol=1e-6)
    move = planner.plan(nodes, nodes + 0.005, cell.gripper)
    assert 0 <= move.node < len(nodes) and np.isfinite(move.goal_m).all()
    save_checkpoint(GraphDLO(GraphDLOConfig(horizon=4, hidden=32, opening=True)), tmp_path / "short")
    with pytest.raises(CheckpointError, match="--horizon 10"):
        GraphDLOPlanner(tmp_path / "short", card)


def test_graphdlos_default_search_drags_the_best_scored_node_onto_its_target(small_rope_card, tmp_path):
    from gripflow.models.rope.graphdlo import GraphDLO, GraphDLOConfig, save_checkpoint

    card = small_rope_card
    save_checkpoint(GraphDLO(GraphDLOConfig(horizon=10, hidden=32, opening=True)), tmp_path / "run")
    planner = GraphDLOPlanner(tmp_path / "run", card)
    assert planner.search == "targets"
    with LiveRope(card, 0, 2) as cell:
        nodes = cell.truth()["rope/nodes_m"]
    target = nodes.copy()
    target[4, :2] += [0.004, -0.003]  # node 4 is 5 mm off, node 11 farther than one drag reaches
    target[11, :2] += [0.0, 3 * card.episode.step_max_m]
    scored = []
    real = planner.predict_end

    def spy(x, node, goal):  # the model as it is (the rope stays), but dragging node 7 ends on the target
        scored.append((node.copy(), goal.copy()))
        end = real(x, node, goal)
        end[node == 7] = target[:, :2]
        return end

    planner.predict_end = spy
    move = planner.plan(nodes, target, cell.gripper)
    node, goal = scored[0]
    assert len(scored) == 1 and list(node) == list(range(len(nodes)))  # one candidate per node, one model call
    np.testing.assert_allclose(goal[4], target[4, :2])  # a node's candidate takes it onto its target ...
    np.testing.assert_allclose(goal[11] - nodes[11, :2], [0.0, card.episode.step_max_m])  # ... a step at most
    np.testing.assert_allclose(goal[7], nodes[7, :2])  # (node 7 is on its target already)
    # the move is the candidate the model predicts ends nearest the target, whatever the heuristic would pick
    assert move.node == 7 and np.allclose(move.goal_m, goal[7])
    with pytest.raises(ValueError, match="search must be one of"):
        GraphDLOPlanner(tmp_path / "run", card, search="grid")


def test_graphdlos_symmetrised_prediction_mirrors_with_the_scene(small_rope_card, tmp_path):
    import torch

    from gripflow.models.rope.graphdlo import GraphDLO, GraphDLOConfig, save_checkpoint

    card = small_rope_card
    torch.manual_seed(0)
    model = GraphDLO(GraphDLOConfig(horizon=10, hidden=32, opening=True))
    with torch.no_grad():  # a model that moves the rope, and not symmetrically
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    save_checkpoint(model, tmp_path / "run")
    with LiveRope(card, 0, 2) as cell:
        nodes = np.asarray(cell.truth()["rope/nodes_m"], np.float64)[:, :2]
    ws = card.workspace
    sums = np.array([sum(ws.enclosure_x_m), sum(ws.enclosure_y_m)])
    node = np.array([0, 5, 11])
    goal = nodes[node] + np.array([[0.01, 0.004], [-0.006, 0.008], [0.0, -0.01]])
    # the mirrors across the enclosure's centre lines: x, y and both (each its own inverse)
    mirrors = [lambda xy, f=np.array(f): xy * f + (1 - f) / 2 * sums for f in ([-1.0, 1.0], [1.0, -1.0], [-1.0, -1.0])]
    n = len(nodes)
    for symmetrise in (True, False):
        planner = GraphDLOPlanner(tmp_path / "run", card, symmetrise=symmetrise)
        end = planner.predict_end(nodes, node, goal)
        assert end.shape == (3, n, 2) and np.isfinite(end).all()
        same = [np.allclose(m(planner.predict_end(m(nodes), node, m(goal))), end, atol=1e-6) for m in mirrors]
        reversed_ = planner.predict_end(nodes[::-1].copy(), n - 1 - node, goal)
        same.append(np.allclose(reversed_[:, ::-1], end, atol=1e-6))
        # averaged over the cell's mirror images, GraphDLO's prediction mirrors with the scene; alone it need not
        assert same == [symmetrise] * 4
    assert np.abs(end - nodes[None]).max() > 1e-3  # the model does move the rope


def test_a_move_never_commands_past_the_enclosure(small_rope_card):
    card = small_rope_card
    ws = card.workspace
    with LiveRope(card, 0, 0) as cell:
        nodes = np.asarray(cell.truth()["rope/nodes_m"], np.float64)
        pose = cell.gripper
    nodes[3, :2] = [ws.enclosure_x_m[0] - 0.001, ws.enclosure_y_m[1] + 0.002]  # seen a hair past the walls
    poses = move_poses(card, pose, nodes, RopeMove(3, nodes[3, :2] + [0.01, -0.01]))
    xy = np.array([[p.x_m, p.y_m] for p, _ in poses])
    assert (xy[:, 0] >= ws.enclosure_x_m[0]).all() and (xy[:, 1] <= ws.enclosure_y_m[1]).all()
