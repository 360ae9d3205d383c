"""Grasp datapoints, physical trials, the GQ-CNN and the planner (issue: grasping).

1. **Speed.** Scenes of both grasp cards; ``label_scene`` (antipodal sampling, the jaws' collision
   check, force closure, Ferrari–Canny, robust Ferrari–Canny, the force SOCP and the depth crop of
   every grasp) timed on one core, after one more scene labelled untimed (a worker's start: the compiled
   kernels load from their cache): ``datapoints_per_s_per_core`` (target >= 200).
2. **GQ-CNN.** ``--train-scenes`` scenes of ``grasp-random-objects`` (the train objects) labelled by
   ``gripflow label``; a GQ-CNN trained object-wise for ``--train-minutes``:
   ``gqcnn_val_accuracy_objectwise`` (target >= 0.90), beside the majority label's accuracy.
   The epoch kept is the one of the best validation accuracy, so the network is also scored on the
   held-out objects' datapoints (3. below), which nothing chose on: ``gqcnn_test_accuracy_heldout_objects``
   (beside ``gqcnn_test_majority_accuracy``) and ``gqcnn_test_roc_auc_heldout_objects``.
   **Label noise.** ``--noise-grasps`` of those grasps scored 40 times over, each time with the
   robust metric's 25 draws (:mod:`gripflow.labelers.grasp.label_noise`): how often two labellings
   agree (``robust_label_self_agreement``), the best accuracy any predictor of these labels can
   expect (``robust_label_accuracy_ceiling``, one that knows the mesh and the pose exactly), and the
   positive share at 25 draws against 1,000 (``robust_label_positive_share``,
   ``robust_label_expected_positive_share``).
3. **Physical trials on held-out objects.** ``--test-scenes`` scenes of the test objects (the
   ``random_urdfs`` whose name ends in 0), labelled; ``--trials`` of their grasps executed in PyBullet
   (``gripflow trial``: approach, close, lift 12.5 cm, shake, 5 mm execution error):
   ``physical_auc_robust_fc`` (target >= 0.85), ``physical_auc_ferrari_canny``,
   ``physical_auc_force_closure`` (ROC AUC of each metric against success),
   ``physical_auc_robust_fc_expected`` (the same for the robust metric's expectation, 400 draws), and
   ``physical_width_mismatch_share``: the trials whose pads, once closed, stood more than 3 mm from the
   label's jaw width (the label's contacts lie on the grasp line, the pads are 12 × 30 mm and meet the
   object's widest part within them), with the success rate of each group; and the robust metric's ROC AUC
   on the collision-free trials alone (``physical_auc_robust_fc_collision_free``: the metric knows nothing
   of the jaws meeting the table or a neighbour).
4. **Planner.** On each held-out scene's depth image, the cross-entropy planner over the GQ-CNN picks
   a grasp, and a random antipodal grasp on the same image is the baseline; both executed as
   trials: ``planner_success_heldout`` (target >= 0.90) and ``baseline_success_heldout`` (the
   planner must reach 1.3 times it: ``planner_over_baseline``). Both try grasps up to the labeller's
   widest (``GraspsSpec.usable_width_m``), the widest the GQ-CNN was trained on.

    python benchmarks/grasp.py [--scenes 20] [--grasps 50] [--train-scenes 300] [--train-minutes 14]
                               [--noise-grasps 400] [--test-scenes 40] [--trials 200] [--json PATH]
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _summary import write_summary  # noqa: E402

from gripflow.collectors.run import collect  # noqa: E402
from gripflow.datasets import load_card, open_episode  # noqa: E402
from gripflow.datasets.grasp import schema  # noqa: E402
from gripflow.datasets.grasp.dexnet import POSITIVE_THRESHOLD  # noqa: E402
from gripflow.labelers.grasp.episode import GraspParams  # noqa: E402
from gripflow.labelers.grasp.scene import label_scene  # noqa: E402
from gripflow.runtime import frame_worker  # noqa: E402

CARDS = ("grasp-primitives", "grasp-random-objects")
WIDTH_MISMATCH_M = 0.003  # the pads closed this much wider or narrower than the label's jaw width


def speed(tmp: Path, scenes: int, grasps: int) -> dict:
    frame_worker()
    per_card, seconds, count = {}, 0.0, 0
    fields: dict[str, list] = {schema.ROBUST: [], schema.FERRARI_CANNY: [], schema.COLLISION_FREE: [],
                               schema.MAX_FORCE: []}
    for name in CARDS:
        card = load_card(name)
        collect(card, tmp / name, episodes=scenes + 1, seed=0)  # the first one warms up, untimed
        gripper = GraspParams.from_card(card).gripper
        n_card, s_card = 0, 0.0
        for k, path in enumerate(sorted((tmp / name / "episodes").glob("*.mcap"))):
            with open_episode(path) as ep:
                cam = ep.header.cameras["depth"]
                frame = next(iter(ep.frames()))
            if k == 0:  # a worker's start, untimed: the compiled kernels load from their cache on first use
                label_scene(dict(frame.sim), frame.images["depth"].decode(), cam, gripper, np.random.default_rng(k),
                            per_scene=grasps)
                continue
            t0 = time.perf_counter()
            res = label_scene(dict(frame.sim), frame.images["depth"].decode(), cam, gripper,
                              np.random.default_rng(k), per_scene=grasps)
            s_card += time.perf_counter() - t0
            n_card += res.count
            for key in fields:
                fields[key].append(res.rows[key].ravel())
        per_card[name] = n_card / s_card
        seconds += s_card
        count += n_card
        print(f"{name}: {n_card} datapoints in {s_card:.1f} s = {n_card / s_card:.0f} per second per core")
    robust = np.concatenate(fields[schema.ROBUST])
    return {"datapoints_per_s_per_core": count / seconds, "datapoints_per_s_per_core_by_card": per_card,
            "datapoints": count, "positive_share": float((robust > POSITIVE_THRESHOLD).mean()),
            "robust_ferrari_canny_p50": float(np.median(robust)),
            "robust_ferrari_canny_p90": float(np.percentile(robust, 90)),
            "ferrari_canny_p50": float(np.median(np.concatenate(fields[schema.FERRARI_CANNY]))),
            "collision_free_share": float(np.concatenate(fields[schema.COLLISION_FREE]).mean()),
            "force_feasible_share": float(np.isfinite(np.concatenate(fields[schema.MAX_FORCE])).mean())}


def labelled(tmp: Path, name: str, split: str, scenes: int, grasps: int, seed: int) -> Path:
    from gripflow.labelers.run import label_directory

    card = load_card("grasp-random-objects", overrides={"grasp_objects.split": split, "grasps.per_scene": grasps})
    collect(card, tmp / f"{name}-col", episodes=scenes, seed=seed, workers=2)
    s = label_directory(tmp / f"{name}-col", None, tmp / f"{name}-ds", workers=2)
    print(f"{name}: {s.episodes} scenes, {s.frames} grasps labelled")
    return tmp / f"{name}-ds"


def _scene_mesh(episodes: list, e: int, obj: int, cache: dict):
    from gripflow.labelers.grasp.scene import scene_meshes

    if e not in cache:
        with open_episode(episodes[e]) as ep:
            cache[e] = scene_meshes(dict(next(iter(ep.frames())).sim))[0]
    return cache[e][obj]


def repeatability(ds: Path, rows: np.ndarray, groups: int, seed: int) -> tuple[dict, np.ndarray]:
    """The robust label's own repeatability on ``rows`` of ``ds`` (their grasps scored ``groups`` times over, each
    with the card's 25 draws), and each row's robust metric over all ``groups`` x 25 draws (its expectation)."""
    from dataclasses import asdict

    from gripflow.datasets.lerobot_reader import read_columns
    from gripflow.datasets.side_files import read_provenance
    from gripflow.labelers.grasp.label_noise import label_draws, label_noise
    from gripflow.labelers.grasp.sampling import Grasp

    params = GraspParams.from_card(load_card("grasp-random-objects"))  # the labeller's gripper and noise
    gripper, noise = params.gripper, params.noise
    episodes = read_provenance(ds)["episodes"]
    cols = read_columns(ds, [schema.POSE, schema.OBJECT, "episode_index"])
    rng, cache, draws = np.random.default_rng(seed), {}, []
    for r in rows:
        pose = cols[schema.POSE][r].astype(np.float64)
        mesh = _scene_mesh(episodes, int(cols["episode_index"][r, 0]), int(cols[schema.OBJECT][r, 0]), cache)
        grasp = Grasp(pose[:3], pose[3:6], float(pose[6]), np.zeros((2, 3)), np.zeros((2, 3)))
        draws.append(label_draws(mesh, grasp, gripper, rng, com_m=mesh.centre_of_mass(), noise=noise, groups=groups))
    draws = np.stack(draws)
    return asdict(label_noise(draws, samples=noise.samples)), draws.mean(axis=1)


def physical(ds: Path, out: Path, trials: int) -> dict:
    import pyarrow.parquet as pq

    from gripflow.collectors.grasp.trials import run_trials
    from gripflow.models.grasp.gqcnn import roc_auc

    t0 = time.perf_counter()
    s = run_trials(ds, out, trials=trials, seed=0, workers=2)
    rows = list(csv.DictReader(open(s.table)))
    r = np.array([int(x["row"]) for x in rows])
    y = np.array([int(x["success"]) for x in rows])
    t = pq.read_table(ds / "data" / "chunk-000" / "file-000.parquet")
    col = {k: np.asarray(t[k].to_pylist(), np.float64).ravel()[r] for k in (schema.ROBUST, schema.FERRARI_CANNY,
                                                                           schema.CLOSURE)}
    # where the pads met the object against the label's jaw width: a label whose contacts are not where the
    # jaws close describes another grasp
    gap = np.abs(np.array([float(x["closed_width_m"]) - float(x["width_m"]) for x in rows]))
    apart = gap > WIDTH_MISMATCH_M
    out = {"physical_trials": len(y), "physical_success_share": float(y.mean()),
           "physical_width_mismatch_share": float(apart.mean()),
           "physical_success_width_match": float(y[~apart].mean()) if (~apart).any() else None,
           "physical_success_width_mismatch": float(y[apart].mean()) if apart.any() else None,
           "physical_auc_robust_fc": roc_auc(col[schema.ROBUST], y),
           "physical_auc_ferrari_canny": roc_auc(col[schema.FERRARI_CANNY], y),
           "physical_auc_force_closure": roc_auc(col[schema.CLOSURE], y),
           "physical_trial_s": (time.perf_counter() - t0) / max(len(y), 1)}
    # the trials whose open jaws clear the table and the neighbours in the labeller's check (the grasps a planner
    # would execute), and the others: the robust metric knows nothing of a collision
    free = np.asarray(t[schema.COLLISION_FREE].to_pylist(), np.float64).ravel()[r] > 0
    out |= {"physical_collision_free_share": float(free.mean()),
            "physical_success_collision_free": float(y[free].mean()) if free.any() else None,
            "physical_success_colliding": float(y[~free].mean()) if (~free).any() else None,
            "physical_auc_robust_fc_collision_free": roc_auc(col[schema.ROBUST][free], y[free]) if free.any()
            else float("nan")}
    # the metric's expectation on the same grasps: is it the metric, or its 25 draws' noise, that misses?
    _, expected = repeatability(ds, r, groups=16, seed=5)
    out["physical_auc_robust_fc_expected"] = roc_auc(expected, y)
    print(f"trials: {len(y)} on held-out objects, {y.mean():.0%} held; ROC AUC robust Ferrari-Canny "
          f"{out['physical_auc_robust_fc']:.3f}, Ferrari-Canny {out['physical_auc_ferrari_canny']:.3f}, force closure "
          f"{out['physical_auc_force_closure']}; the pads closed more than 3 mm off the label's width in "
          f"{out['physical_width_mismatch_share']:.0%} of the trials; the robust metric's expectation (400 draws) "
          f"against success: ROC AUC {out['physical_auc_robust_fc_expected']:.3f}")
    if free.any() and (~free).any():
        print(f"  on the {free.mean():.0%} collision-free trials (held {out['physical_success_collision_free']:.0%}, "
              f"the others {out['physical_success_colliding']:.0%}) robust Ferrari-Canny's ROC AUC is "
              f"{out['physical_auc_robust_fc_collision_free']:.3f}")
    return out


def planning(model, col: Path, scenes: int) -> dict:
    from gripflow.collectors.grasp.trial import GraspTrial, GraspTrialWorkcell
    from gripflow.collectors.grasp.trials import GRASP_SIGMA_M, MU_MEAN, MU_MIN, MU_SIGMA
    from gripflow.datasets.card import card_from_dict
    from gripflow.models.grasp.planner import antipodal_candidates, plan_grasp

    rng = np.random.default_rng(7)
    hits = {"planner": [], "baseline": []}
    t_plan = []
    for k, path in enumerate(sorted((col / "episodes").glob("*.mcap"))[:scenes]):
        with open_episode(path) as ep:
            card = card_from_dict(ep.header.card)
            cam = ep.header.cameras["depth"]
            frame = next(iter(ep.frames()))
        sim = dict(frame.sim)
        depth = frame.images["depth"].decode().astype(np.float64) / 1000.0
        # the widest grasp the labeller keeps: the GQ-CNN has seen none wider (the baseline gets the same bound)
        usable_m = card.grasps.usable_width_m
        t0 = time.perf_counter()
        plan = plan_grasp(model, depth, cam, rng, max_width_m=usable_m, mu=card.grasps.mu)
        t_plan.append(time.perf_counter() - t0)
        cands = antipodal_candidates(depth, cam, rng, 50, max_width_m=usable_m, mu=card.grasps.mu)
        pick = cands[int(rng.integers(len(cands)))] if cands else None
        for name, g in (("planner", plan), ("baseline", pick)):
            if g is None:
                hits[name].append(False)
                continue
            centre, axis, width = g.in_world(cam)
            obj = int(np.argmin(np.linalg.norm(np.asarray(sim["objects/pose_m"])[:, :2] - centre[:2], axis=1)))
            trial = GraspTrial(tuple(centre), tuple(axis), width, obj, -1,
                               offset_m=tuple(rng.normal(0.0, GRASP_SIGMA_M, 3)),
                               mu=max(MU_MIN, float(rng.normal(MU_MEAN, MU_SIGMA))))
            with GraspTrialWorkcell(card, 0, k, sim, trial) as cell:
                for _ in cell.frames():
                    pass
                hits[name].append(cell.success)
    p, b = float(np.mean(hits["planner"])), float(np.mean(hits["baseline"]))
    print(f"planner: {p:.0%} of {len(hits['planner'])} held-out scenes grasped (random antipodal: {b:.0%}); "
          f"{np.mean(t_plan):.1f} s per plan")
    return {"planner_success_heldout": p, "baseline_success_heldout": b,
            "planner_over_baseline": p / b if b > 0 else math.inf, "planner_s_per_plan": float(np.mean(t_plan)),
            "planner_scenes": len(hits["planner"])}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=20,
                        help="scenes per card for the speed (default 20; 6 timed only about 1.5 s a card, too short "
                             "to read)")
    parser.add_argument("--grasps", type=int, default=50, help="grasps sampled per scene (default 50)")
    parser.add_argument("--train-scenes", type=int, default=300,
                        help="train-object scenes for the GQ-CNN (default 300: about 10,000 datapoints)")
    parser.add_argument("--noise-grasps", type=int, default=400,
                        help="train grasps whose robust label is measured for repeatability (default 400)")
    parser.add_argument("--train-minutes", type=float, default=14.0, help="GQ-CNN budget (default 14; issue: <= 15)")
    parser.add_argument("--test-scenes", type=int, default=40,
                        help="held-out-object scenes (default 40: each planner's success rate within about 7 points)")
    parser.add_argument("--trials", type=int, default=200, help="physical trials of held-out grasps (default 200)")
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gripflow-grasp-bench-") as tmp_name:
        tmp = Path(tmp_name)
        summary = speed(tmp, args.scenes, args.grasps)
        print(f"{summary['datapoints_per_s_per_core']:.0f} datapoints/s per core (target >= 200); positive share "
              f"{summary['positive_share']:.1%} (Dex-Net 2.0: about 21 %)")
        from gripflow.models.grasp.gqcnn import GQCNNSettings
        from gripflow.models.grasp.train import train_gqcnn_run

        train_ds = labelled(tmp, "train", "train", args.train_scenes, args.grasps, seed=1)
        from gripflow.datasets.lerobot_reader import read_info

        n_train = int(read_info(train_ds)["total_frames"])
        rows = np.random.default_rng(4).choice(n_train, min(args.noise_grasps, n_train), replace=False)
        noise, _ = repeatability(train_ds, np.sort(rows), groups=40, seed=6)
        summary |= {f"robust_label_{k}": v for k, v in noise.items()}
        print(f"robust labels of {noise['grasps']} train grasps, labelled {noise['groups']} times over: two labellings "
              f"agree on {noise['self_agreement']:.1%}; no predictor can expect more than "
              f"{noise['accuracy_ceiling']:.1%} accuracy (majority {noise['majority_accuracy']:.1%}); positive "
              f"{noise['positive_share']:.1%} at {noise['samples']} draws, {noise['expected_positive_share']:.1%} at "
              f"{noise['groups'] * noise['samples']:,}")
        r = train_gqcnn_run(train_ds, tmp / "run", GQCNNSettings(minutes=args.train_minutes, epochs=1000))
        summary |= {"gqcnn_val_accuracy_objectwise": r.val["accuracy"], "gqcnn_val_roc_auc": r.val["roc_auc"],
                    "gqcnn_val_positive_share": r.val["positive_share"],
                    "gqcnn_majority_accuracy": max(r.val["positive_share"], 1 - r.val["positive_share"]),
                    "gqcnn_train_datapoints": r.train_datapoints, "gqcnn_minutes": r.minutes}
        print(r.describe()[0])
        test_ds = labelled(tmp, "test", "test", args.test_scenes, args.grasps, seed=2)
        summary |= physical(test_ds, tmp / "trials", args.trials)
        from gripflow.models.grasp.evaluate import evaluate_gqcnn, load_gqcnn_run

        # the same network on the held-out objects' datapoints: no epoch was chosen on them
        result = evaluate_gqcnn(tmp / "run", test_ds)
        test = result.metrics
        summary |= {"gqcnn_test_accuracy_heldout_objects": test["gqcnn"]["accuracy"],
                    "gqcnn_test_roc_auc_heldout_objects": test["gqcnn"]["roc_auc"],
                    "gqcnn_test_majority_accuracy": test["majority"]["accuracy"]}
        print(f"GQ-CNN on the held-out objects' {result.datapoints} datapoints: accuracy "
              f"{test['gqcnn']['accuracy']:.3f} (majority {test['majority']['accuracy']:.3f}), ROC AUC "
              f"{test['gqcnn']['roc_auc']:.3f}")
        _, model = load_gqcnn_run(tmp / "run")
        summary |= planning(model, tmp / "test-col", args.test_scenes)
    write_summary(args.json, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
