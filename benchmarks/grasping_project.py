"""The grasping project's Task I as data (issue: RL / moving objects).

1. **Environment speed.** ``gripflow/GraspCloudGripper-v0`` with depth and RGB at 64 px, random actions,
   one core, the median of three timings: ``env_steps_per_s_per_core`` (target >= 500; resets excluded, and
   ``env_steps_per_s_with_resets`` with them).
2. **Scripted policy.** The grasp planner turned into waypoints, on ``--episodes`` seeded episodes of
   ``rl-grasp-random-objects``' held-out objects (the ``random_urdfs`` whose name ends in 0):
   ``scripted_success_heldout`` (target >= 0.9), with the seed's other columns.
3. **Behaviour cloning.** ``--demos`` scripted episodes on the train objects recorded by ``gripflow collect``,
   labelled by ``gripflow label``, BC trained for ``--bc-minutes`` through the loader, then run on the same
   held-out episodes: ``bc_success_heldout`` (target >= 0.7). Random actions on those episodes are the floor
   (``random_success_heldout``).
4. **TQC.** sb3-contrib's TQC in the environment (train objects, the low-dimensional observation) for
   ``--tqc-minutes``, its replay buffer seeded with the demonstrations' steps and its actor imitating the
   successful ones (``gripflow/envs/tqc.py``), then run on the same held-out
   episodes: ``tqc_success_heldout`` (reported; the issue hopes for >= 0.5). ``--tqc-minutes 0`` skips it.

Task II (moving objects, ``moving-random-objects``):

5. **Pose prediction.** ``--tracks`` episodes of objects carried along the four path kinds (train objects,
   the gripper parked), recorded and labelled, the pose predictors trained for ``--pose-minutes``
   (`gripflow train pose`: the Kalman filter tuned, the MLP and the LSTM fitted) and scored online on the
   held-out episodes: ``pred_error_mm_{0.2s,0.5s,1s}_{kind}_{predictor}`` and, for the best predictor,
   ``pred_error_mm_1s_{linear,circular,sinusoidal}`` (target: the best <= 5 mm on linear).
6. **Dynamic grasping.** ``--trials`` seeded trials per path kind and predictor on the held-out objects,
   the static object (no prediction) as the baseline: ``dynamic_success_{kind}_{predictor}`` and, for the
   best predictor (the one with the lowest held-out 1 s error on that kind, chosen before the trials),
   ``dynamic_success_{linear,obstacles,circular,sinusoidal}`` (targets >= 0.9 linear, >= 0.8 sinusoidal),
   with each one's mean time to lift.

``--part I`` or ``--part II`` runs one task's half.

    python benchmarks/grasping_project.py [--steps 2000] [--episodes 200] [--demos 800] [--bc-minutes 5]
                                          [--tqc-minutes 20] [--tracks 400] [--pose-minutes 4] [--trials 100]
                                          [--part I|II|both] [--json PATH]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _summary import write_summary  # noqa: E402

from gripflow.collectors.run import collect  # noqa: E402
from gripflow.datasets import load_card  # noqa: E402
from gripflow.runtime import frame_worker  # noqa: E402

CARD = "rl-grasp-random-objects"
MOVING_CARD = "moving-random-objects"
PREDICTORS = ("kalman", "mlp", "lstm")


def task_two(args, summary: dict) -> None:
    """Pose prediction and dynamic grasping (Task II)."""
    from gripflow.datasets.moving.paths import KINDS
    from gripflow.envs.dynamic import dynamic_trials
    from gripflow.labelers.run import label_directory
    from gripflow.models.moving.evaluate import evaluate_pose
    from gripflow.models.moving.kalman import StaticPredictor
    from gripflow.models.moving.train import PoseSettings, make_run_predictor, train_pose_run

    card = load_card(MOVING_CARD)
    with tempfile.TemporaryDirectory(prefix="gripflow-moving-bench-") as tmp_name:
        tmp = Path(tmp_name)
        t0 = time.perf_counter()
        collect(card, tmp / "tracks", episodes=args.tracks, seed=2, workers=args.workers)
        label_directory(tmp / "tracks", None, tmp / "ds", workers=args.workers)
        summary["tracks_s"] = time.perf_counter() - t0
        r = train_pose_run(tmp / "ds", tmp / "pose", PoseSettings(minutes=args.pose_minutes, epochs=100000))
        for line in r.describe():
            print(line)
        ev = evaluate_pose(tmp / "pose", tmp / "ds")
        for line in ev.describe():
            print(line)
        for kind in [k for k in KINDS if k in ev.mm["kalman"]]:  # the kinds the held-out episodes hold
            for m in (*PREDICTORS, "static"):
                for h, v in zip(ev.horizons_s, ev.mm[m][kind]):
                    summary[f"pred_error_mm_{h:g}s_{kind}_{m}"] = v
            best = min(PREDICTORS, key=lambda m: ev.mm[m][kind][-1])
            summary[f"pred_error_mm_1s_{kind}"] = ev.mm[best][kind][-1]
            summary[f"pred_best_1s_{kind}"] = best
        summary |= {"pose_train_windows": r.train_windows, "pose_val_windows": r.val_windows,
                    "pose_minutes": r.minutes, "tracks": args.tracks}
        test = load_card(MOVING_CARD, overrides={"grasp_objects.split": "test"})
        cache: dict = {}
        for kind in KINDS:
            rates = {}
            for name in (*PREDICTORS, "static"):
                pred = StaticPredictor() if name == "static" else make_run_predictor(name, tmp / "pose")
                t0 = time.perf_counter()
                res = dynamic_trials(test, pred, kind, trials=args.trials, seed=7, cache=cache)
                rates[name] = res.success_rate
                summary[f"dynamic_success_{kind}_{name}"] = res.success_rate
                summary[f"dynamic_time_s_{kind}_{name}"] = res.mean_time_s
                print(f"dynamic grasping, {kind}, {name}: {res.successes}/{res.trials} lifted, mean time "
                      f"{res.mean_time_s:.2f} s ({time.perf_counter() - t0:.0f} s)", flush=True)
            # the predictor whose held-out tracks' 1 s error was lowest on this kind, chosen before any trial ran
            best = summary.get(f"pred_best_1s_{kind}", "kalman")
            summary[f"dynamic_success_{kind}"] = rates[best]
            summary[f"dynamic_best_{kind}"] = best
        summary["dynamic_trials"] = args.trials


def env_speed(steps: int, repeats: int = 3) -> dict:
    """The median of ``repeats`` timings of ``steps`` random steps each (this shared machine's pace varies by a
    fifth from one run to the next), and each timing."""
    runs = [_env_speed_once(steps) for _ in range(repeats)]
    out = dict(sorted(runs, key=lambda r: r["env_steps_per_s_per_core"])[len(runs) // 2])
    out["env_steps_per_s_per_core_runs"] = [r["env_steps_per_s_per_core"] for r in runs]
    return out


def _env_speed_once(steps: int) -> dict:
    from gripflow.envs.grasp import GraspEnv

    frame_worker()
    env = GraspEnv(load_card(CARD), split="train", rgb=True)
    rng = np.random.default_rng(0)
    stepping = resetting = 0.0
    done, n, episodes = True, 0, 0
    while n < steps:
        if done:
            t0 = time.perf_counter()
            env.reset(seed=episodes)
            resetting += time.perf_counter() - t0
            episodes += 1
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 5).astype(np.float32))
        stepping += time.perf_counter() - t0
        n += 1
        done = term or trunc
    env.close()
    return {"env_steps_per_s_per_core": n / stepping, "env_steps_per_s_with_resets": n / (stepping + resetting),
            "env_reset_s": resetting / episodes, "env_speed_steps": n}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2000, help="environment steps timed (default 2000)")
    parser.add_argument("--episodes", type=int, default=200, help="held-out evaluation episodes (default 200, the seed's)")
    parser.add_argument("--demos", type=int, default=800, help="scripted episodes BC learns from (default 800)")
    parser.add_argument("--bc-minutes", type=float, default=5.0, help="BC's training budget (default 5; issue <= 15)")
    parser.add_argument("--tqc-minutes", type=float, default=20.0, help="TQC's budget (default 20; issue <= 20; 0 skips)")
    parser.add_argument("--workers", type=int, default=2, help="collection and labelling workers (default 2)")
    parser.add_argument("--tracks", type=int, default=400, help="moving-object episodes the predictors learn from "
                                                                "(default 400)")
    parser.add_argument("--pose-minutes", type=float, default=4.0, help="the pose predictors' budget (default 4)")
    parser.add_argument("--trials", type=int, default=100, help="dynamic grasping trials per path kind and predictor "
                                                                "(default 100, the issue's)")
    parser.add_argument("--part", choices=("I", "II", "both"), default="both", help="which task's half (default both)")
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    summary: dict = {}
    if args.part in ("II", "both"):
        task_two(args, summary)
    if args.part == "II":
        write_summary(args.json, summary)
        return 0

    from gripflow.envs.evaluate import rollouts
    from gripflow.envs.policies import make_policy

    summary |= env_speed(args.steps)
    print(f"{summary['env_steps_per_s_per_core']:.0f} environment steps/s per core with depth and RGB "
          f"(target >= 500); {summary['env_steps_per_s_with_resets']:.0f} with resets")
    card = load_card(CARD)
    test = replace(card, grasp_objects=replace(card.grasp_objects, split="test"))
    t0 = time.perf_counter()
    scripted = rollouts(lambda rng: make_policy("scripted", rng), test, episodes=args.episodes, split=None,
                        name="scripted")
    summary |= {f"scripted_{k}_heldout": v for k, v in scripted.to_dict().items() if k not in ("policy", "episodes")}
    summary["scripted_success_heldout"] = scripted.success_rate
    summary["eval_episodes"] = args.episodes
    print(scripted.line(), f"({time.perf_counter() - t0:.0f} s)")
    random = rollouts(lambda rng: make_policy("random", rng), test, episodes=args.episodes, split=None, name="random")
    summary["random_success_heldout"] = random.success_rate
    summary["random_mean_reward_heldout"] = random.mean_reward
    print(random.line())

    from gripflow.labelers.run import label_directory
    from gripflow.models.rl.bc import BCSettings, load_policy, train_bc_run

    with tempfile.TemporaryDirectory(prefix="gripflow-rl-bench-") as tmp_name:
        tmp = Path(tmp_name)
        t0 = time.perf_counter()
        collect(card, tmp / "demos", episodes=args.demos, seed=1, workers=args.workers)
        label_directory(tmp / "demos", None, tmp / "ds", workers=args.workers)
        summary["bc_demos_s"] = time.perf_counter() - t0
        r = train_bc_run(tmp / "ds", tmp / "run", BCSettings(minutes=args.bc_minutes, epochs=100000))
        print(r.describe()[0])
        policy = load_policy(tmp / "run")
        bc = rollouts(lambda rng: policy, test, episodes=args.episodes, split=None, name="bc")
        print(bc.line())
        summary["tqc_success_heldout"] = None
        if args.tqc_minutes > 0:
            from gripflow.envs.tqc import load_tqc, train_tqc_run

            t = train_tqc_run(tmp / "ds", tmp / "tqc", minutes=args.tqc_minutes)
            print(t.describe()[0])
            tqc_policy = load_tqc(tmp / "tqc")
            tqc = rollouts(lambda rng: tqc_policy, test, episodes=args.episodes, split=None, name="tqc")
            print(tqc.line())
            summary |= {"tqc_success_heldout": tqc.success_rate, "tqc_mean_reward_heldout": tqc.mean_reward,
                        "tqc_mean_length_heldout": tqc.mean_length,
                        "tqc_mean_success_length_heldout": tqc.mean_success_length, "tqc_env_steps": t.env_steps,
                        "tqc_minutes": t.minutes, "tqc_demo_steps": t.demo_steps}
    summary |= {"bc_success_heldout": bc.success_rate, "bc_mean_reward_heldout": bc.mean_reward,
                "bc_mean_length_heldout": bc.mean_length, "bc_mean_success_length_heldout": bc.mean_success_length,
                "bc_train_steps": r.train_steps, "bc_minutes": r.minutes, "bc_val_mse": r.val_mse,
                "bc_demos": args.demos}
    write_summary(args.json, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
