"""The grasping project's Task I as data (issue: RL / moving objects).

1. **Environment speed.** ``gripflow/GraspCloudGripper-v0`` with depth and RGB at 64 px, random actions,
   one core: ``env_steps_per_s_per_core`` (target >= 500; resets excluded, and
   ``env_steps_per_s_with_resets`` with them).
2. **Scripted policy.** The grasp planner turned into waypoints, on ``--episodes`` seeded episodes of
   ``rl-grasp-random-objects``' held-out objects (the ``random_urdfs`` whose name ends in 0):
   ``scripted_success_heldout`` (target >= 0.9), with the seed's other columns.
3. **Behaviour cloning.** ``--demos`` scripted episodes on the train objects recorded by ``gripflow collect``,
   labelled by ``gripflow label``, BC trained for ``--bc-minutes`` through the loader, then run on the same
   held-out episodes: ``bc_success_heldout`` (target >= 0.7). Random actions on those episodes are the floor
   (``random_success_heldout``).
4. **TQC.** sb3-contrib's TQC in the environment (train objects, the low-dimensional observation) for
   ``--tqc-minutes``, its replay buffer seeded with the demonstrations' steps, then run on the same held-out
   episodes: ``tqc_success_heldout`` (reported; the issue hopes for >= 0.5). ``--tqc-minutes 0`` skips it.

Keys of parts not built yet (the pose predictors, the dynamic grasps) are written as null.

    python benchmarks/grasping_project.py [--steps 2000] [--episodes 200] [--demos 400] [--bc-minutes 5]
                                          [--tqc-minutes 20] [--json PATH]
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
NOT_BUILT = ("pred_error_mm_1s_linear", "pred_error_mm_1s_circular",
             "pred_error_mm_1s_sinusoidal", "dynamic_success_linear", "dynamic_success_obstacles",
             "dynamic_success_circular", "dynamic_success_sinusoidal")


def env_speed(steps: int) -> dict:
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
    parser.add_argument("--demos", type=int, default=400, help="scripted episodes BC learns from (default 400)")
    parser.add_argument("--bc-minutes", type=float, default=5.0, help="BC's training budget (default 5; issue <= 15)")
    parser.add_argument("--tqc-minutes", type=float, default=20.0, help="TQC's budget (default 20; issue <= 20; 0 skips)")
    parser.add_argument("--workers", type=int, default=2, help="collection and labelling workers (default 2)")
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)

    from gripflow.envs.evaluate import rollouts
    from gripflow.envs.policies import make_policy

    summary: dict = dict.fromkeys(NOT_BUILT)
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
                        "tqc_mean_length_heldout": tqc.mean_length, "tqc_env_steps": t.env_steps,
                        "tqc_minutes": t.minutes, "tqc_demo_steps": t.demo_steps}
    summary |= {"bc_success_heldout": bc.success_rate, "bc_mean_reward_heldout": bc.mean_reward,
                "bc_mean_length_heldout": bc.mean_length, "bc_mean_success_length_heldout": bc.mean_success_length,
                "bc_train_steps": r.train_steps, "bc_minutes": r.minutes, "bc_val_mse": r.val_mse,
                "bc_demos": args.demos}
    write_summary(args.json, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
