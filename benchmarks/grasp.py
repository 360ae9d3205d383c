"""Grasp datapoints (issue: grasping): what exists so far is measured; the other keys come with their parts.

Collects scenes of both grasp cards, then times ``label_scene`` (antipodal sampling,
the jaws' collision check, force closure, Ferrari–Canny, robust Ferrari–Canny and the
depth crop of every grasp) on one core, and reports the labels' shares. The physical
trials, the GQ-CNN's object-wise accuracy and the planner's success are not built yet:
their keys (``physical_auc_robust_fc``, ``gqcnn_val_accuracy_objectwise``,
``planner_success_heldout``, ``baseline_success_heldout``) are written as null.

    python benchmarks/grasp.py [--scenes 6] [--grasps 50] [--json PATH]
"""

from __future__ import annotations

import argparse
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
from gripflow.labelers.grasp.sampling import Gripper  # noqa: E402
from gripflow.labelers.grasp.scene import label_scene  # noqa: E402
from gripflow.runtime import frame_worker  # noqa: E402

CARDS = ("grasp-primitives", "grasp-random-objects")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=6, help="scenes per card (default 6)")
    parser.add_argument("--grasps", type=int, default=50, help="grasps sampled per scene (default 50)")
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    frame_worker()
    per_card, seconds, count = {}, 0.0, 0
    fields: dict[str, list] = {schema.ROBUST: [], schema.FERRARI_CANNY: [], schema.COLLISION_FREE: [],
                               schema.MAX_FORCE: []}
    with tempfile.TemporaryDirectory(prefix="gripflow-grasp-bench-") as tmp:
        for name in CARDS:
            card = load_card(name)
            collect(card, Path(tmp) / name, episodes=args.scenes, seed=0)
            g = card.grasps
            gripper = Gripper(max_width_m=g.max_width_m, finger_thickness_m=g.finger_thickness_m,
                              finger_width_m=g.finger_width_m, mu=g.mu)
            n_card, s_card = 0, 0.0
            for k, path in enumerate(sorted((Path(tmp) / name / "episodes").glob("*.mcap"))):
                with open_episode(path) as ep:
                    cam = ep.header.cameras["depth"]
                    frame = next(iter(ep.frames()))
                t0 = time.perf_counter()
                res = label_scene(dict(frame.sim), frame.images["depth"].decode(), cam, gripper,
                                  np.random.default_rng(k), per_scene=args.grasps)
                s_card += time.perf_counter() - t0
                n_card += res.count
                for key in fields:
                    fields[key].append(res.rows[key].ravel())
            per_card[name] = n_card / s_card
            seconds += s_card
            count += n_card
            print(f"{name}: {n_card} datapoints in {s_card:.1f} s = {n_card / s_card:.0f} per second per core")
    robust = np.concatenate(fields[schema.ROBUST])
    summary = {
        "datapoints_per_s_per_core": count / seconds,
        "datapoints_per_s_per_core_by_card": per_card,
        "datapoints": count,
        "positive_share": float((robust > POSITIVE_THRESHOLD).mean()),
        "robust_ferrari_canny_p50": float(np.median(robust)),
        "robust_ferrari_canny_p90": float(np.percentile(robust, 90)),
        "ferrari_canny_p50": float(np.median(np.concatenate(fields[schema.FERRARI_CANNY]))),
        "collision_free_share": float(np.concatenate(fields[schema.COLLISION_FREE]).mean()),
        "force_feasible_share": float(np.isfinite(np.concatenate(fields[schema.MAX_FORCE])).mean()),
        # not built yet (see the note): written as null, never guessed
        "physical_auc_robust_fc": None, "gqcnn_val_accuracy_objectwise": None,
        "planner_success_heldout": None, "baseline_success_heldout": None,
    }
    print(f"{summary['datapoints_per_s_per_core']:.0f} datapoints/s per core (target >= 200); "
          f"positive share {summary['positive_share']:.1%} (Dex-Net 2.0: about 21 %); "
          f"collision-free {summary['collision_free_share']:.0%}")
    write_summary(args.json, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
