"""Run with the .venv-lerobot interpreter: windows per second of lerobot.LeRobotDataset.

    python _lerobot_load.py ROOT NODES_KEY ACTION_KEY HORIZON SECONDS

Prints one JSON line: single-process windows/s (random indices, one window per
``__getitem__``) and through a DataLoader with 2 workers, plus peak RSS.
"""

import json
import os
import resource
import sys
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402


def main(root, nodes_key, action_key, horizon, seconds):
    horizon, seconds = int(horizon), float(seconds)
    probe = LeRobotDataset("bench/load", root=root)
    fps = probe.meta.fps
    delta = {nodes_key: [k / fps for k in range(horizon + 1)], action_key: [k / fps for k in range(horizon + 1)]}
    ds = LeRobotDataset("bench/load", root=root, delta_timestamps=delta)
    rng = np.random.default_rng(0)
    ds[0]
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        item = ds[int(rng.integers(len(ds)))]
        n += 1
    single = n / (time.perf_counter() - t0)
    shape = list(item[nodes_key].shape)
    loader = torch.utils.data.DataLoader(ds, batch_size=32, shuffle=True, num_workers=2, persistent_workers=True)
    it = iter(loader)
    next(it)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        n += len(next(it)[nodes_key])
    workers = n / (time.perf_counter() - t0)
    print(json.dumps({"windows_per_s": single, "dataloader_windows_per_s": workers, "window_shape": shape,
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


if __name__ == "__main__":
    main(*sys.argv[1:6])
