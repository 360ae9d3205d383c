"""Benchmark for the CloudGripper API issue: recording through the platform's API, and its pushing task.

Runs with no arguments (its data are made once and cached in ``.bench/api/``):

1. **Recording speed.** ``gripflow collect`` records rope-standard episodes; ``gripflow serve``
   (as fast as possible, on 127.0.0.1) serves the same card and seed, and ``gripflow record``'s
   ``replay:`` policy drives it frame by frame, once over the WebSocket and once over REST.
   ``record_frames_per_s`` is the WebSocket's frames per second of wall time (server and recorder
   share this machine's cores); ``rest_vs_ws_speedup`` is WebSocket ÷ REST.
2. **Planar pushing to a target** through the evaluation routes: ``--targets`` runs (the push cards
   in turn, each its own start and target), each scored by the server's ``final_score`` (∫ IoU over
   120 s), by the push issue's model-predictive pusher (``--mpc-model``: the analytic limit-surface
   model, or a ``gripflow train push`` run's hybrid model) and by the straight-line heuristic, both
   seeing only the push labeller's pose fit through a calibration from the red-cube grid.
3. **Rope shape control** through the API: ``--rope-targets`` seeded targets, each the rope of served
   episode *k* after three random grasp-and-drags (done in a cell of its own, so every target is
   reachable from the episode's start); GraphDLO's model-predictive planner and the farthest-node
   heuristic each get ``--moves`` moves from that start; ``rope_control_error_ratio`` is the planner's
   final mean node error ÷ the heuristic's (the planner's default search, each node's drag onto its own
   target); ``rope_control_error_ratio_cem`` the same for its cross-entropy search. GraphDLO is ``benchmarks/graphdlo.py``'s run (trained
   here first, about 25 minutes, when it is missing).

Keys: ``record_frames_per_s`` (target >= 100), ``rest_frames_per_s``, ``rest_vs_ws_speedup``,
``push_final_score_mpc``, ``push_final_score_straight``, ``push_final_score_ratio`` (target >= 1.5),
``push_targets``, ``push_by_target``, ``rope_control_error_ratio`` (target <= 0.5),
``rope_control_error_ratio_cem``, ``rope_control_error_mm_mpc``, ``rope_control_error_mm_cem``,
``rope_control_error_mm_heuristic``, ``rope_control_by_move``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _summary import write_summary  # noqa: E402

from gripflow.collectors.api.host import CellHost  # noqa: E402
from gripflow.collectors.api.server import ServerThread  # noqa: E402
from gripflow.collectors.run import collect  # noqa: E402
from gripflow.datasets import load_card  # noqa: E402
from gripflow.datasets.layout import find_episodes  # noqa: E402
from gripflow.robots.client import RobotClient  # noqa: E402
from gripflow.robots.policies import make_policy  # noqa: E402
from gripflow.robots.record import record  # noqa: E402

CACHE = Path(__file__).resolve().parents[1] / ".bench" / "api"
KEY = "benchmark-key"
PUSH_CARDS = ("push-cube", "push-cylinder", "push-t")


def make_data(episodes: int) -> dict:
    """The rope episodes to replay and the calibration the push detector reads (cached)."""
    from gripflow.labelers.calibration.calibrate import calibrate_directory

    rope = CACHE / f"rope-e{episodes}"
    collect(load_card("rope-standard"), rope, episodes=episodes, seed=0)
    calib = CACHE / "calibration.json"
    if not calib.exists():
        collect(load_card("calibration"), CACHE / "calibration", episodes=1, seed=0)
        calibrate_directory(CACHE / "calibration").save(calib)
    return {"rope": rope, "calibration": calib}


def measure_record(rope_dir: Path, transport: str) -> dict:
    """Replay every rope episode through gripflow serve over ``transport``; frames per second of wall time."""
    import shutil

    card = load_card("rope-standard")
    out = CACHE / f"recorded-{transport}"
    frames, wall = 0, 0.0
    host = CellHost(card, 0)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY, transport=transport) as client:
        assert client.transport == transport
        for i, path in enumerate(find_episodes(rope_dir)):
            shutil.rmtree(out, ignore_errors=True)
            t0 = time.perf_counter()
            s = record(client, card, make_policy(f"replay:{path}"), out, episodes=1, seed=0, workcell="rope")
            wall += time.perf_counter() - t0
            frames += s.frames
    host.close()
    return {"frames": frames, "wall_s": wall, "frames_per_s": frames / wall}


def measure_push(calib_path: Path, targets: int, mpc_model: str) -> dict:
    """``targets`` evaluations through the API, by the MPC pusher and the straight-line heuristic."""
    from gripflow.labelers.calibration.lookup import load_calibration
    from gripflow.loaders.push.windows import PushMeta
    from gripflow.models.push.evaluate import analytic_twist_fn, load_push_run, net_twist_fn
    from gripflow.models.push.mpc import MPCPusher, StraightLinePusher
    from gripflow.robots.push import detector, push_to_target

    calib = load_calibration(calib_path)
    net = None if mpc_model == "analytic" else load_push_run(mpc_model)[2]
    rows = []
    for i in range(targets):
        name = PUSH_CARDS[i % len(PUSH_CARDS)]
        card = load_card(name)
        meta = PushMeta.from_card(card)
        twist = ((lambda w, m=meta, n=name: analytic_twist_fn(w, {n: m})) if net is None else
                 (lambda w, m=meta, n=name: net_twist_fn(net, w, {n: m})))
        row = {"card": name, "episode": i}
        host = CellHost(card, 40)
        with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
            for label, pusher in (("mpc", MPCPusher(meta, name, twist)), ("straight", StraightLinePusher(meta))):
                client.reset(episode=i)
                t0 = time.perf_counter()
                run = push_to_target(client, card, pusher, detector(card, calib))
                row[label] = {"final_score": run.final_score, "pushes": run.pushes, "missed": run.missed,
                              "wall_s": time.perf_counter() - t0}
        host.close()
        rows.append(row)
        print(f"  target {i:2d} {name:14s} MPC {row['mpc']['final_score']:6.1f} ({row['mpc']['pushes']} pushes, "
              f"{row['mpc']['wall_s']:.0f} s)   straight line {row['straight']['final_score']:6.1f} "
              f"({row['straight']['pushes']} pushes)", flush=True)
    mpc = float(np.mean([r["mpc"]["final_score"] for r in rows])) if rows else None
    straight = float(np.mean([r["straight"]["final_score"] for r in rows])) if rows else None
    return {"push_final_score_mpc": mpc, "push_final_score_straight": straight,
            "push_final_score_ratio": mpc / straight if rows and straight > 0 else None,
            "push_targets": len(rows), "push_mpc_model": mpc_model, "push_by_target": rows}


def graphdlo_run() -> Path:
    """benchmarks/graphdlo.py's trained run (its dataset and an 8-minute training made first when missing)."""
    import graphdlo

    run = graphdlo.BASE / "run"
    if not (run / "model.pt").exists():
        from gripflow.models.rope.graphdlo import GraphDLOConfig
        from gripflow.models.rope.train import TrainSettings, train_graphdlo

        ds, _ = graphdlo.make_dataset(graphdlo.BASE)
        train_graphdlo(ds, run, GraphDLOConfig(horizon=10, opening=True), TrainSettings(minutes=8.0), overwrite=True)
    return run


def rope_target(card, seed: int, index: int, drags: int = 3) -> np.ndarray:
    """(N, 3) the rope of episode ``index`` after ``drags`` random grasp-and-drags: a reachable target shape."""
    from gripflow.collectors.api.cells import LiveRope
    from gripflow.robots.rope_control import RopeMove, move_poses

    rng = np.random.default_rng([99, index])
    with LiveRope(card, seed, index) as cell:
        for _ in range(drags):
            nodes = cell.truth()["rope/nodes_m"]
            j = int(rng.integers(0, card.rope.gt_nodes))
            a, r = rng.uniform(0, 2 * np.pi), rng.uniform(0.02, card.episode.step_max_m)
            move = RopeMove(j, nodes[j, :2] + r * np.array([np.cos(a), np.sin(a)]))
            for pose, _ in move_poses(card, cell.gripper, nodes, move):
                cell.move(pose)
        return cell.truth()["rope/nodes_m"]


def measure_rope_control(targets: int, moves: int) -> dict:
    """GraphDLO's MPC against the farthest-node heuristic on ``targets`` targets through the API."""
    from gripflow.robots.rope_control import FarthestNodePlanner, GraphDLOPlanner, control_rope

    card = load_card("rope-standard")
    cem = GraphDLOPlanner(graphdlo_run(), card, search="cem")
    cem.name = "graphdlo-cem"
    planners = (GraphDLOPlanner(graphdlo_run(), card), cem, FarthestNodePlanner(card))
    errors = {p.name: [] for p in planners}
    host = CellHost(card, 0)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        for k in range(targets):
            target = rope_target(card, 0, k)
            for planner in planners:
                client.reset(episode=k)
                errors[planner.name].append(control_rope(client, card, planner, target, moves=moves).errors_mm)
            print(f"  rope target {k:2d}: start {errors['farthest-node'][-1][0]:5.1f} mm, after {moves} moves "
                  f"GraphDLO MPC {errors['graphdlo-mpc'][-1][-1]:5.2f} mm (CEM {errors['graphdlo-cem'][-1][-1]:5.2f}), "
                  f"farthest node {errors['farthest-node'][-1][-1]:5.2f} mm", flush=True)
    host.close()
    if not targets:
        return {"rope_control_error_ratio": None, "rope_control_error_ratio_cem": None, "rope_targets": 0}
    mpc, heur = np.array(errors["graphdlo-mpc"]), np.array(errors["farthest-node"])
    cem = np.array(errors["graphdlo-cem"])
    return {"rope_control_error_ratio": float(mpc[:, -1].mean() / heur[:, -1].mean()),
            "rope_control_error_ratio_cem": float(cem[:, -1].mean() / heur[:, -1].mean()),
            "rope_control_error_mm_cem": float(cem[:, -1].mean()),
            "rope_control_error_mm_mpc": float(mpc[:, -1].mean()),
            "rope_control_error_mm_heuristic": float(heur[:, -1].mean()),
            "rope_control_start_error_mm": float(heur[:, 0].mean()), "rope_targets": targets, "rope_moves": moves,
            "rope_control_by_move": {"graphdlo-mpc": mpc.mean(axis=0).tolist(), "graphdlo-cem": cem.mean(axis=0).tolist(),
                                     "farthest-node": heur.mean(axis=0).tolist()}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=2, help="rope-standard episodes replayed (default 2)")
    parser.add_argument("--targets", type=int, default=20, help="push-to-target evaluations (default 20)")
    parser.add_argument("--mpc-model", default="analytic",
                        help="'analytic' (default) or a `gripflow train push` run directory (its hybrid model)")
    parser.add_argument("--rope-targets", type=int, default=20, help="rope shape-control targets (default 20)")
    parser.add_argument("--moves", type=int, default=6, help="moves each rope planner gets (default 6)")
    parser.add_argument("--json", help="write the summary here")
    args = parser.parse_args(argv)
    CACHE.mkdir(parents=True, exist_ok=True)
    data = make_data(args.episodes)
    ws = measure_record(data["rope"], "ws")
    rest = measure_record(data["rope"], "rest")
    print(f"recording {ws['frames']} frames through gripflow serve: WebSocket {ws['frames_per_s']:.0f} frames/s "
          f"(target >= 100), REST {rest['frames_per_s']:.0f} frames/s ({ws['frames_per_s'] / rest['frames_per_s']:.2f}x)",
          flush=True)
    push = measure_push(data["calibration"], args.targets, args.mpc_model) if args.targets else \
        {"push_final_score_ratio": None, "push_targets": 0}
    if push["push_targets"]:
        print(f"pushing to {push['push_targets']} targets through the evaluation routes: MPC ({args.mpc_model}) "
              f"{push['push_final_score_mpc']:.1f}, straight line {push['push_final_score_straight']:.1f}: ratio "
              f"{push['push_final_score_ratio']:.2f} (target >= 1.5)")
    rope = measure_rope_control(args.rope_targets, args.moves)
    if rope["rope_targets"]:
        print(f"rope shape control, {rope['rope_targets']} targets, {args.moves} moves: GraphDLO MPC "
              f"{rope['rope_control_error_mm_mpc']:.2f} mm, farthest node {rope['rope_control_error_mm_heuristic']:.2f} mm "
              f"(from {rope['rope_control_start_error_mm']:.1f} mm): ratio {rope['rope_control_error_ratio']:.2f} "
              "(target <= 0.5)")
    summary = {"record_frames_per_s": ws["frames_per_s"], "rest_frames_per_s": rest["frames_per_s"],
               "rest_vs_ws_speedup": ws["frames_per_s"] / rest["frames_per_s"], "record_frames": ws["frames"],
               **push, **rope}
    if args.json:
        write_summary(args.json, summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
