"""GraphDLO against the static-rope and rigid-follow baselines on held-out episodes (issue: loaders).

A fixed dataset: 72 full episodes of ``rope-standard`` (seed 0, about 57,500
frames), calibrated with one calibration run and labelled by ``gripflow label``
(made once, about 10 minutes, cached in ``.bench/graphdlo/``; relabelled, about 10 minutes, whenever the
labeller's source changes). GraphDLO trains on the labelled
nodes of the train split for a fixed wall-time budget on this machine's CPU, then
every method is scored on the same windows of the held-out episodes.

    python benchmarks/graphdlo.py [--minutes 8] [--skip-no-z] [--no-history] [--json PATH]

Summary keys: ``h10_error_ratio`` and ``h1_error_ratio`` (model / best baseline,
mean node error), ``train_minutes``, plus the per-horizon errors; the same with ``_no_z``
for the model trained without the gripper's height (the action's z). The model sees the rope's
motion over the last frame (``history``) unless ``--no-history`` gives it the paper's X^t alone.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _summary import write_summary  # noqa: E402

from gripflow.collectors.run import collect  # noqa: E402
from gripflow.datasets import load_card  # noqa: E402
from gripflow.labelers.calibration.calibrate import calibrate_directory  # noqa: E402
from gripflow.labelers.run import label_directory  # noqa: E402

BASE = ROOT / ".bench" / "graphdlo"
EPISODES = 72


def labeller_fingerprint() -> str:
    """sha256 of the labeller's and the dataset writer's source: the cached dataset is made again when they change."""
    import hashlib

    h = hashlib.sha256()
    files = [*(ROOT / "gripflow" / "labelers").rglob("*.py"), ROOT / "gripflow" / "datasets" / "lerobot.py",
             ROOT / "gripflow" / "datasets" / "episode_video.py"]
    for f in sorted(files):
        h.update(f.relative_to(ROOT).as_posix().encode() + f.read_bytes())
    return h.hexdigest()[:16]


def make_dataset(base: Path) -> tuple[Path, dict]:
    """The benchmark's dataset (cached) and how long making it took: ``{collect_s, label_s, cached}``."""
    out = base / "rope-standard-lerobot"
    stamp = base / "labeller.sha"
    times_file = base / "build_times.json"
    fingerprint = labeller_fingerprint()
    if (out / "meta" / "info.json").exists() and stamp.exists() and stamp.read_text().strip() == fingerprint:
        times = json.loads(times_file.read_text()) if times_file.exists() else {}
        return out, {**times, "cached": True}
    print("making the dataset (collect, calibrate, label; cached) ...", file=sys.stderr)
    t0 = time.perf_counter()
    collect(load_card("rope-standard"), base / "raw", episodes=EPISODES, seed=0, workers=2)  # resumes: quick if made
    collect_s = time.perf_counter() - t0
    calib = base / "calibration.json"
    if not calib.exists():
        collect(load_card("calibration"), base / "calib", episodes=1)
        calibrate_directory(base / "calib").save(calib)
    t0 = time.perf_counter()
    label_directory(base / "raw", calib, out, workers=2, overwrite=True)
    times = {"collect_s": collect_s, "label_s": time.perf_counter() - t0}
    times_file.write_text(json.dumps(times))
    stamp.write_text(fingerprint + "\n")
    return out, {**times, "cached": False}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=8.0, help="training budget (default 8)")
    parser.add_argument("--hidden", type=int, default=256, help="hidden layer width (default 256)")
    parser.add_argument("--head", choices=("node", "flat"), default="node", help="MLP head (default node)")
    parser.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    parser.add_argument("--batch-size", type=int, default=256, help="windows per step (default 256)")
    parser.add_argument("--no-opening", action="store_true", help="leave the gripper's opening out of the actions "
                        "(the paper's inputs, for comparison)")
    parser.add_argument("--skip-no-z", action="store_true", help="train only the model with the gripper's height "
                        "(by default a second model without it is trained and reported beside it)")
    parser.add_argument("--mse", action="store_true", help="train on the paper's loss (MSE + cosine embedding) "
                        "instead of the mean node distance")
    parser.add_argument("--no-history", action="store_true", help="leave the rope's previous frame out of the inputs "
                        "(the paper's: the model then cannot see how the rope is moving)")
    parser.add_argument("--json", metavar="PATH", help="write the summary here")
    args = parser.parse_args()
    from gripflow.models.rope.evaluate import evaluate_graphdlo
    from gripflow.models.rope.graphdlo import GraphDLOConfig, load_checkpoint
    from gripflow.models.rope.train import TrainSettings, train_graphdlo

    ds, build = make_dataset(BASE)
    print(f"dataset: labelled and written in {build.get('label_s', float('nan')):.0f} s with 2 workers"
          f"{' (cached)' if build['cached'] else ''}")
    summary = {"hidden": args.hidden, "head": args.head, "opening": not args.no_opening, "lr": args.lr,
               "batch_size": args.batch_size, "dataset_label_s": build.get("label_s"),
               "dataset_build_cached": build["cached"], "loss": "mse" if args.mse else "distance",
               "history": not args.no_history}
    # the model as gripflow trains it (the action's x, y, θ, the opening and the height), then the same
    # without the height: the comparison the height must win
    for key, z in (("", True), ("_no_z", False)) if not args.skip_no_z else (("", True),):
        run = BASE / ("run" + key.replace("_", "-"))
        r = train_graphdlo(ds, run, GraphDLOConfig(horizon=10, hidden=args.hidden, head=args.head,
                                                   opening=not args.no_opening, z=z, history=not args.no_history,
                                                   loss="mse" if args.mse else "distance"),
                           TrainSettings(minutes=args.minutes, lr=args.lr, batch_size=args.batch_size), overwrite=True)
        ev = evaluate_graphdlo(run, ds)
        print(f"{'with' if z else 'without'} z: trained {r.epochs} epochs ({r.steps} steps, {r.train_windows} windows) "
              f"in {r.train_minutes:.2f} min; held-out: {len(ev.episodes)} episodes, {ev.windows} windows")
        print(ev.table())
        summary.update({f"h10_error_ratio{key}": ev.ratio(10), f"h1_error_ratio{key}": ev.ratio(1),
                        f"train_minutes{key}": r.train_minutes, f"epochs{key}": r.epochs, f"errors{key}": ev.errors,
                        f"z{key}": load_checkpoint(run).config.z})
        if z:
            summary.update({"best_baseline_h10": min(("static", "rigid_follow"), key=lambda m: ev.errors["norm"][m][9]),
                            "train_windows": r.train_windows, "val_windows": ev.windows})
    print(f"h10_error_ratio {summary['h10_error_ratio']:.3f} (target <= 0.35)  h1_error_ratio "
          f"{summary['h1_error_ratio']:.3f}" + (f"; without z: h10 {summary['h10_error_ratio_no_z']:.3f}"
                                               if "h10_error_ratio_no_z" in summary else ""))
    write_summary(args.json, summary)


if __name__ == "__main__":
    main()
