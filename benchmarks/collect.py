"""Collection pace and scaling (issue: Foundation).

Pace = robot time the recorded frames would take on the real platform
(``real_pose_period_s`` = 0.6 s per intermediate pose) divided by wall time.
The baseline is the real cell itself (pace 1) and, for scaling, one worker on
the same episodes in the same run.

    python benchmarks/collect.py [--episodes 3] [--scaling-episodes 24] [--json PATH]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _summary import write_summary  # noqa: E402

from gripflow.collectors.run import record_one  # noqa: E402
from gripflow.collectors.warm import warm_up  # noqa: E402
from gripflow.datasets import card_to_dict, load_card  # noqa: E402
from gripflow.parallel import run_tasks  # noqa: E402

ROPES = ("rope-thin", "rope-standard", "rope-thick")


def pace_by_card(episodes: int, root: Path) -> dict:
    """Single process, one core: full-length episodes at 640x480, JPEG encoded and written.

    The cards take turns episode by episode, so a burst of load from elsewhere on the machine is
    shared between them rather than landing on one card. Wall time is the measure; CPU time of the
    process is reported beside it.
    """
    results: dict[str, list] = {name: [] for name in ROPES}
    cpu: dict[str, float] = dict.fromkeys(ROPES, 0.0)
    cards = {name: card_to_dict(load_card(name)) for name in ROPES}
    for name in ROPES:
        (root / name / "episodes").mkdir(parents=True, exist_ok=True)
    for i in range(episodes):
        for name in ROPES:
            c0 = time.process_time()
            results[name].append(record_one(cards[name], 0, i, str(root / name)))
            cpu[name] += time.process_time() - c0
    out = {}
    for name, rs in results.items():
        wall = sum(r.wall_s for r in rs)
        robot = sum(r.robot_time_s for r in rs)
        split = {k: sum(getattr(r, f"{k}_s") for r in rs) / wall for k in ("physics", "render", "encode", "write")}
        out[name] = {"frames": sum(r.frames for r in rs), "robot_time_s": robot, "wall_s": wall, "pace": robot / wall,
                     "cpu_s": cpu[name], "cpu_pace": robot / cpu[name], "time_split": split,
                     "unphysical": sum(r.status != "ok" for r in rs)}
    return out


def scaling(backend: str, episodes: int, root: Path) -> dict:
    """Two workers against one on the same episodes; efficiency = speed-up / 2.

    Both runs use the backend's workers: on the local backend one worker is a process of its
    own too (``processes=True``), so both pay the same start-up and only the scaling is measured.
    """
    card = card_to_dict(load_card("rope-standard"))
    times = {}
    for workers in (1, 2):
        out = root / f"{backend}-{workers}"
        (out / "episodes").mkdir(parents=True, exist_ok=True)
        calls = [(card, 1, i, str(out)) for i in range(episodes)]
        t0 = time.perf_counter()
        for _ in run_tasks(record_one, calls, workers=workers, backend=backend, processes=True):
            pass
        times[workers] = time.perf_counter() - t0
    return {"wall_s_1": times[1], "wall_s_2": times[2], "efficiency": times[1] / (2 * times[2])}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=3, help="full episodes per rope card for the pace")
    parser.add_argument("--scaling-episodes", type=int, default=24,
                        help="episodes for the scaling runs (a worker takes about 1 s to start; runs this long amortise it)")
    parser.add_argument("--json", metavar="PATH", help="write the summary here")
    args = parser.parse_args(argv)

    warm_up()  # numba's cache of the collector kernels, as `gripflow collect` does before its workers start
    with tempfile.TemporaryDirectory(prefix="gripflow-bench-") as tmp:
        root = Path(tmp)
        cards = pace_by_card(args.episodes, root / "pace")
        local = scaling("local", args.scaling_episodes, root)
        import ray

        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
        try:
            scaling("ray", 2, root / "warmup")  # workers import gripflow once, as a long run amortises
            rayres = scaling("ray", args.scaling_episodes, root)
        finally:
            ray.shutdown()

    print(f"{'card':14s} {'frames':>7s} {'wall s':>7s} {'pace/core':>9s} {'cpu pace':>8s}   physics render encode write  (share of wall)")
    for name, r in cards.items():
        s = r["time_split"]
        print(f"{name:14s} {r['frames']:7d} {r['wall_s']:7.2f} {r['pace']:8.0f}x {r['cpu_pace']:7.0f}x   {s['physics']:7.0%} {s['render']:6.0%} "
              f"{s['encode']:6.0%} {s['write']:5.0%}")
    slowest = min(r["pace"] for r in cards.values())
    print(f"pace_per_core (slowest card) = {slowest:.0f}x the real cell (target >= 300)")
    for name, r in (("local", local), ("ray", rayres)):
        print(f"scaling {name:5s}: 1 worker {r['wall_s_1']:.1f} s, 2 workers {r['wall_s_2']:.1f} s, "
              f"efficiency {r['efficiency']:.2f} (target >= 0.8)")
    summary = {"pace_per_core": slowest, "pace_by_card": {k: v["pace"] for k, v in cards.items()},
               "cpu_pace_by_card": {k: v["cpu_pace"] for k, v in cards.items()},
               "time_split_by_card": {k: v["time_split"] for k, v in cards.items()},
               "scaling_efficiency_local": local["efficiency"], "scaling_efficiency_ray": rayres["efficiency"],
               "scaling_wall_s": {"local": local, "ray": rayres}, "cpu_count": os.cpu_count()}
    write_summary(args.json, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
