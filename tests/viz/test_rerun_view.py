"""`gripflow view` recordings read back with rerun-sdk's own readers, and `gripflow stats` plots."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from gripflow.viz.sources import ViewError


def _rows(rrd) -> Counter:
    from rerun.chunk import RrdReader

    rows = Counter()
    for c in RrdReader(str(rrd)).stream().to_chunks():
        if not c.is_static:
            rows[c.entity_path] += c.num_rows
    return rows


def test_view_raw_episode_logs_every_frame(label_raw, tmp_path):
    from gripflow.datasets import open_episode
    from gripflow.viz.rerun_view import view

    ep = sorted((label_raw / "raw" / "episodes").glob("*.mcap"))[0]
    s = view(ep, save=str(tmp_path / "raw.rrd"))
    n = len(open_episode(ep))
    rows = _rows(tmp_path / "raw.rrd")
    for entity in ("/image", "/image/truth", "/image/gripper", "/world/truth", "/image/waypoint"):
        assert rows[entity] == n, entity
    assert s.frames == n


def test_raw_episode_opens_in_rerun_mcap_reader_with_decoded_images(label_raw):
    from rerun.chunk import McapReader

    ep = sorted((label_raw / "raw" / "episodes").glob("*.mcap"))[0]
    chunks = McapReader(str(ep)).stream().to_chunks()
    images = [c for c in chunks if "EncodedImage:blob" in c.to_record_batch().schema.names]
    assert images and sum(c.num_rows for c in images) > 10
    import cv2

    blob = images[0].to_record_batch().column("EncodedImage:blob")[0].as_py()[0]
    img = cv2.imdecode(np.asarray(blob, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == (480, 640, 3)  # the recorded JPEG, as Rerun read it


def test_view_dataset_with_predictions(label_dataset, tmp_path):
    from gripflow.models.rope.graphdlo import GraphDLO, GraphDLOConfig, save_checkpoint
    from gripflow.viz.rerun_view import view

    root, _ = label_dataset
    save_checkpoint(GraphDLO(GraphDLOConfig(n_nodes=16, horizon=10, hidden=16)), tmp_path / "run")
    s = view(root, episode=0, run=str(tmp_path / "run"), save=str(tmp_path / "ds.rrd"))
    rows = _rows(tmp_path / "ds.rrd")
    for entity in ("/image", "/image/nodes", "/image/rope", "/image/truth", "/image/grasped", "/image/gripper",
                   "/world/nodes", "/quality/ok", "/rope/length_px", "/image/prediction", "/image/truth_t5",
                   "/image/truth_t10"):
        assert rows[entity] == s.frames, entity
    assert s.episode == 0


def test_dataset_video_clip_is_the_episode_without_reencoding(label_dataset):
    import av

    from gripflow.datasets.lerobot_reader import read_episode_table, read_info
    from gripflow.loaders.video import VideoFrames
    from gripflow.viz.video_clip import clip_episode

    root, _ = label_dataset
    info, table = read_info(root), read_episode_table(root)
    row = table[1]
    k = "videos/observation.images.base/"
    path = root / info["video_path"].format(video_key="observation.images.base", chunk_index=0, file_index=0)
    clip = clip_episode(path, row[k + "from_timestamp"], row[k + "to_timestamp"], info["fps"])
    import io

    with av.open(io.BytesIO(clip.mp4)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == row["length"] + clip.lead_frames
    ref = VideoFrames(root, "observation.images.base", info, table)
    np.testing.assert_array_equal(frames[clip.lead_frames + 3], ref.get(1, 3))


def test_bad_paths_and_episode_out_of_range(label_raw, label_dataset, tmp_path):
    from gripflow.viz.rerun_view import view

    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ViewError, match="not an episode"):
        view(tmp_path / "notes.txt", save=str(tmp_path / "x.rrd"))
    with pytest.raises(ViewError, match="neither an episode"):
        view(tmp_path, save=str(tmp_path / "x.rrd"))
    with pytest.raises(ViewError, match=r"episode 5 is not in this collection; it holds episodes 0-1 \(2 in all\)"):
        view(label_raw / "raw", episode=5, save=str(tmp_path / "x.rrd"))
    root, _ = label_dataset
    with pytest.raises(ViewError, match="episode 9 out of range; the dataset holds episodes 0-1"):
        view(root, episode=9, save=str(tmp_path / "x.rrd"))


def test_serve_binds_to_localhost_unless_told(tmp_path):
    from gripflow.viz.serve import serve_command

    cmd = serve_command(str(tmp_path / "v.rrd"), "127.0.0.1", 9876)
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
    from gripflow.cli import _parser

    assert _parser().parse_args(["view", "x", "--serve"]).bind == "127.0.0.1"


def test_stats_writes_every_plot_and_the_table(label_dataset, tmp_path):
    from PIL import Image

    from gripflow.viz.stats import compute_stats, write_report

    root, summary = label_dataset
    s = compute_stats(root)
    assert s.frames == summary.frames and s.episodes == 2 and "rope-thin" in s.length_px
    files = write_report(s, tmp_path / "report")
    assert {"rope_length", "episode_lengths", "waypoints", "flags", "node_error", "summary"} <= set(files)
    for name, path in files.items():
        if path.suffix == ".png":
            img = np.asarray(Image.open(path).convert("L"), float)
            assert img.std() > 5, f"{name} looks blank"
    md = files["summary"].read_text()
    assert "| rope-thin |" in md and f"| frames | {summary.frames}" in md


def test_stats_refuses_a_non_dataset(tmp_path):
    from gripflow.viz.stats import compute_stats

    with pytest.raises(ViewError, match="not a LeRobot v3.0 dataset"):
        compute_stats(tmp_path)


def test_stats_of_several_datasets_add_up(label_dataset, tmp_path):
    from gripflow.viz.stats import compute_stats, merge_stats

    root, _ = label_dataset
    one = compute_stats(root)
    two = merge_stats([one, one])
    assert two.frames == 2 * one.frames and two.episodes == 2 * one.episodes
    assert len(two.length_px["rope-thin"]) == 2 * len(one.length_px["rope-thin"])
    assert sum(two.reasons.values()) == 2 * sum(one.reasons.values())


def test_serve_stops_its_viewer_on_ctrl_c_and_leaves_nothing(label_raw):
    import re
    import signal
    import subprocess
    import sys
    from pathlib import Path

    import psutil

    episode = sorted((label_raw / "raw" / "episodes").glob("*.mcap"))[0]
    proc = subprocess.Popen([sys.executable, "-m", "gripflow.cli", "view", str(episode), "--serve", "--port", "0",
                             "--web-port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    viewers = []
    try:
        line = proc.stdout.readline()
        assert line.startswith("serving "), line + proc.stderr.read()
        assert "127.0.0.1" in line
        rrd = Path(re.match(r"serving (\S+)", line).group(1))
        assert rrd.exists() and rrd.parent.name.startswith("gripflow-view-")
        viewers = psutil.Process(proc.pid).children(recursive=True)
        assert viewers
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 130
        gone, alive = psutil.wait_procs(viewers, timeout=10)
        assert not alive, "the viewer server outlived gripflow"
    finally:  # whatever failed above, leave no server spinning on the test machine
        proc.kill()
        for v in viewers:
            try:
                v.kill()
            except psutil.NoSuchProcess:
                pass
    assert not rrd.parent.exists(), "the temporary recording was left behind"
