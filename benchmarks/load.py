"""Windows per second: gripflow's GraphDLODataset against lerobot.LeRobotDataset (issue: loaders).

Both read the same LeRobot v3.0 dataset in the same run (10,000 numeric frames
in 20 episodes: state 4, rope 16×2 as a flat 32-vector, grasped node, action 3,
the layout the reference figure used), windows of the rope nodes and actions
over 11 steps (horizon 10). LeRobot gets the equivalent ``delta_timestamps`` and
runs in ``.venv-lerobot`` (built with ``make`` when missing). Single process
(ours batched through ``__getitems__``, 256 windows a call; LeRobot one window a
call, its only way) and through a DataLoader with 2 workers, plus peak memory
per worker.

    python benchmarks/load.py [--seconds 5] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _summary import write_summary  # noqa: E402

from gripflow.datasets.lerobot import LeRobotWriter  # noqa: E402
from gripflow.datasets.rope import schema as rope_schema  # noqa: E402
from gripflow.loaders import GraphDLODataset, collate_batches  # noqa: E402

DATA = ROOT / ".bench" / "load" / "numeric-10k"
LEROBOT_PY = ROOT / ".venv-lerobot" / "bin" / "python"
N_NODES, EPISODES, FRAMES = 16, 20, 500
HORIZON = 10


def make_dataset(root: Path) -> Path:
    """10,000 frames of smooth random rope motion, written once and cached."""
    if (root / "meta" / "info.json").exists():
        return root
    rng = np.random.default_rng(0)
    used = (rope_schema.STATE, rope_schema.NODES, rope_schema.GRASP_NODE, rope_schema.ACTION, rope_schema.OK)
    feats = {k: f for k, f in rope_schema.rope_features(N_NODES, 1, 1, with_sim=False).items() if k in used}
    tmp = root.with_name(root.name + ".partial")
    with LeRobotWriter(tmp, fps=2, features=feats) as w:
        for _ in range(EPISODES):
            walk = rng.normal(0, 0.003, (FRAMES, 2)).cumsum(0) + 0.5
            nodes = walk[:, None] + np.linspace(-0.3, 0.3, N_NODES)[None, :, None] * [1, 0.2]
            state = np.c_[walk, rng.random((FRAMES, 2))]
            w.add_episode({rope_schema.STATE: state.astype(np.float32),
                           rope_schema.NODES: nodes.reshape(FRAMES, -1).astype(np.float32),
                           rope_schema.GRASP_NODE: rng.integers(-1, N_NODES, (FRAMES, 1)),
                           rope_schema.ACTION: np.r_[state[1:, :3], state[-1:, :3]].astype(np.float32),
                           rope_schema.OK: np.ones((FRAMES, 1), bool)}, {}, task="push the rope")
    tmp.replace(root)
    return root


def ours_single(root: Path, seconds: float) -> dict:
    ds = GraphDLODataset(root, horizon=HORIZON, split="all")
    rng = np.random.default_rng(0)
    out = {}
    for name, batch in (("batched", 256), ("per_item", 1)):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            if batch == 1:
                ds[int(rng.integers(len(ds)))]
                n += 1
            else:
                n += len(ds.__getitems__(rng.integers(0, len(ds), batch))["nodes"])
        out[name] = n / (time.perf_counter() - t0)
    return out


def _rss_peak_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def ours_dataloader(root: Path, seconds: float) -> dict:
    import psutil
    from torch.utils.data import DataLoader

    ds = GraphDLODataset(root, horizon=HORIZON, split="all")
    loader = DataLoader(ds, batch_size=256, shuffle=True, num_workers=2, persistent_workers=True,
                        collate_fn=collate_batches)
    n = 0
    t0 = None
    while True:
        for batch in loader:
            if t0 is None:  # the workers are up
                t0 = time.perf_counter()
                continue
            n += len(batch["nodes"])
            if time.perf_counter() - t0 >= seconds:
                break
        if t0 is not None and time.perf_counter() - t0 >= seconds:
            break
    rate = n / (time.perf_counter() - t0)
    workers = [c.pid for c in psutil.Process().children(recursive=True)]
    peaks = [_rss_peak_mb(pid) for pid in workers]
    del loader
    return {"windows_per_s": rate, "worker_peak_rss_mb": max(peaks) if peaks else float("nan")}


def lerobot(root: Path, seconds: float) -> dict:
    if not LEROBOT_PY.exists():
        print("building .venv-lerobot (about 2 minutes) ...", file=sys.stderr)
        subprocess.run(["make", ".venv-lerobot/.installed"], cwd=ROOT, check=True)
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    p = subprocess.run([str(LEROBOT_PY), str(Path(__file__).with_name("_lerobot_load.py")), str(root),
                        rope_schema.NODES, rope_schema.ACTION, str(HORIZON), str(seconds)],
                       capture_output=True, text=True, env=env, timeout=900)
    if p.returncode != 0:
        raise SystemExit(f"lerobot side failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=5.0, help="measuring time per case")
    parser.add_argument("--json", metavar="PATH", help="write the summary here")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    root = make_dataset(DATA)
    single = ours_single(root, args.seconds)
    loader = ours_dataloader(root, args.seconds)
    theirs = lerobot(root, args.seconds)
    import resource

    summary = {
        "windows_per_s": single["batched"],
        "lerobot_windows_per_s": theirs["windows_per_s"],
        "speedup": single["batched"] / theirs["windows_per_s"],
        "per_item_windows_per_s": single["per_item"],
        "per_item_speedup": single["per_item"] / theirs["windows_per_s"],
        "dataloader_2_workers_windows_per_s": loader["windows_per_s"],
        "lerobot_dataloader_2_workers_windows_per_s": theirs["dataloader_windows_per_s"],
        "dataloader_speedup": loader["windows_per_s"] / theirs["dataloader_windows_per_s"],
        "worker_peak_rss_mb": loader["worker_peak_rss_mb"],
        "main_peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "lerobot_peak_rss_mb": theirs["peak_rss_mb"],
        "frames": EPISODES * FRAMES, "horizon": HORIZON, "lerobot_window_shape": theirs["window_shape"],
    }
    for k, v in summary.items():
        print(f"{k:45s} {v:,.1f}" if isinstance(v, float) else f"{k:45s} {v}")
    write_summary(args.json, summary)


if __name__ == "__main__":
    main()
