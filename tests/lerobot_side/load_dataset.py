"""Run with the .venv-lerobot interpreter: load a dataset with the real lerobot and dump what it serves.

    python load_dataset.py ROOT OUT.npz [--delta KEY=OFFSETS ...]

Writes every numeric feature of every frame, a few decoded video frames, and one
delta_timestamps window per episode, so the main test suite can compare them
with what gripflow wrote.
"""

import json
import os
import sys

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402


def main(root: str, out: str, window_key: str) -> None:
    ds = LeRobotDataset("gripflow/test", root=root)
    meta = ds.meta
    numeric = [k for k, f in meta.features.items() if f["dtype"] != "video"]
    videos = [k for k, f in meta.features.items() if f["dtype"] == "video"]
    dump = {}
    hf = ds.hf_dataset.with_format("numpy")
    for key in numeric:
        dump[f"data/{key}"] = np.stack([np.asarray(x) for x in hf[key]])
    picks = sorted({0, len(ds) // 2, len(ds) - 1})
    for key in videos:
        frames = [ds[i][key].numpy() for i in picks]  # (C, H, W) float in [0, 1]
        dump[f"video/{key}"] = np.stack(frames)
    dump["video/picks"] = np.array(picks)
    fps = meta.fps
    window = LeRobotDataset("gripflow/test", root=root,
                            delta_timestamps={window_key: [k / fps for k in range(0, 4)]})
    first = window[0]
    dump["window/values"] = first[window_key].numpy()
    dump["window/is_pad"] = first[f"{window_key}_is_pad"].numpy()
    last = window[len(window) - 1]
    dump["window/last_is_pad"] = last[f"{window_key}_is_pad"].numpy()
    dump["meta/info"] = np.array(json.dumps({"total_episodes": meta.total_episodes, "total_frames": meta.total_frames,
                                             "fps": fps, "video_keys": videos}))
    np.savez(out, **dump)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3])
