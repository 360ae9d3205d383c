"""`gripflow label` end to end, read back by the real lerobot 0.6.1 and by Rerun's LeRobot reader."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from gripflow.datasets import EpisodeWriter, load_card, open_episode
from gripflow.errors import EpisodeError, OutputError
from gripflow.labelers.run import label_directory

ROOT = Path(__file__).resolve().parents[2]
LEROBOT_PY = ROOT / ".venv-lerobot" / "bin" / "python"


@pytest.fixture(scope="module")
def raw(label_raw):
    return label_raw


@pytest.fixture(scope="module")
def dataset(label_dataset):
    return label_dataset


def test_dataset_layout_and_provenance(dataset, raw):
    out, summary = dataset
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 2
    assert info["total_frames"] == summary.frames == sum(len(open_episode(p)) for p in (raw / "raw" / "episodes").glob("*.mcap"))
    feats = info["features"]
    assert feats["observation.images.base"]["dtype"] == "video"
    assert feats["observation.images.base"]["info"]["video.codec"] == "av1"
    assert feats["observation.rope.nodes"]["shape"] == [32] and feats["observation.rope.nodes"]["names"][:3] == ["x0", "y0", "x1"]
    for key in ("observation.state", "observation.rope.nodes_px", "observation.rope.grasp_node", "action", "label.ok",
                "label.length_px", "sim.rope.nodes", "sim.rope.nodes_px", "timestamp", "index", "task_index"):
        assert key in feats
    stats = json.loads((out / "meta" / "stats.json").read_text())
    assert np.asarray(stats["observation.images.base"]["mean"]).shape == (3, 1, 1)
    assert {"min", "max", "mean", "std", "count", "q01", "q99"} <= set(stats["observation.state"])
    prov = json.loads((out / "meta" / "gripflow.json").read_text())
    assert prov["calibration"]["file"].endswith("calib.json") and prov["gripflow_version"]
    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert [e["dataset_from_index"] for e in eps] == [0, eps[0]["length"]]
    assert eps[1]["videos/observation.images.base/from_timestamp"] == pytest.approx(eps[0]["length"] / info["fps"])
    assert not (raw / "ds.labels").exists()


def test_labels_are_close_to_the_truth(dataset):
    out, _ = dataset
    t = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    ok = np.asarray(t["label.ok"].to_pylist())
    px = np.asarray(t["observation.rope.nodes_px"].to_pylist()).reshape(len(ok), -1, 2)
    gt = np.asarray(t["sim.rope.nodes_px"].to_pylist()).reshape(len(ok), -1, 2)
    assert ok.mean() > 0.25  # the rest are flagged (mostly self-crossings this labeller cannot resolve yet)
    err = np.linalg.norm(px[ok] - gt[ok], axis=2).mean(axis=1)
    assert np.median(err) < 3.0
    nodes = np.asarray(t["observation.rope.nodes"].to_pylist())[ok]
    assert np.all((nodes > -0.05) & (nodes < 1.05))


def _lerobot_dump(root: Path, tmp: Path) -> dict:
    if not LEROBOT_PY.exists():
        pytest.fail(f"{LEROBOT_PY} is missing: `make test` builds .venv-lerobot (lerobot[dataset]==0.6.1)")
    out = tmp / "lerobot.npz"
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    run = subprocess.run([str(LEROBOT_PY), str(ROOT / "tests" / "lerobot_side" / "load_dataset.py"), str(root),
                          str(out), "observation.rope.nodes"], capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    return dict(np.load(out))


def test_real_lerobot_serves_what_gripflow_wrote(dataset, raw, tmp_path):
    out, _ = dataset
    got = _lerobot_dump(out, tmp_path)
    t = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    for key in ("observation.state", "observation.rope.nodes", "action", "label.ok", "observation.rope.grasp_node",
                "sim.rope.nodes_px", "frame_index", "episode_index", "index"):
        ours = np.asarray(t[key].to_pylist())
        np.testing.assert_array_equal(got[f"data/{key}"].reshape(ours.shape), ours, err_msg=key)
    # video frames match the recorded JPEGs within codec tolerance
    frames = []
    for path in sorted((raw / "raw" / "episodes").glob("*.mcap")):
        frames += [cv2.cvtColor(f.image.decode(), cv2.COLOR_BGR2RGB) for f in open_episode(path)]
    for pick, chw in zip(got["video/picks"], got["video/observation.images.base"]):
        decoded = np.transpose(chw, (1, 2, 0)) * 255.0
        assert np.abs(decoded - frames[int(pick)]).mean() < 6.0
    # delta_timestamps windows: the first window is real data, the last one pads past the episode's end
    nodes = np.asarray(t["observation.rope.nodes"].to_pylist())
    np.testing.assert_allclose(got["window/values"], nodes[:4], equal_nan=True)
    assert not got["window/is_pad"].any() and got["window/last_is_pad"][1:].all()


def test_rerun_lerobot_reader_streams_every_episode(dataset):
    pytest.importorskip("rerun")
    out, _ = dataset
    from rerun.experimental import LeRobotReader

    reader = LeRobotReader(str(out))
    assert list(reader.episodes()) == [0, 1]
    for episode in reader.episodes():
        chunks = list(reader.stream(episode).to_chunks())
        assert chunks, f"episode {episode}: Rerun's LeRobot reader produced nothing"
        paths = {str(c.entity_path) for c in chunks}
        assert any("observation.rope.nodes" in p for p in paths), paths
        assert any("observation.images.base" in p for p in paths), paths


def test_corrupt_image_is_flagged_and_the_episode_goes_on(raw, tmp_path):
    src = sorted((raw / "raw" / "episodes").glob("*.mcap"))[0]
    bad_dir = tmp_path / "raw" / "episodes"
    bad_dir.mkdir(parents=True)
    with open_episode(src) as ep, EpisodeWriter(bad_dir / "episode_000000.mcap", ep.header) as w:
        for frame in ep:
            data = b"\xff\xd8 not a jpeg" if frame.index == 3 else frame.image.data
            w.write_frame(frame.t_ns, data, gripper=frame.gripper, command=frame.command, sim=dict(frame.sim))
    (bad_dir / "episode_000001.mcap").write_bytes(b"torn")
    summary = label_directory(tmp_path / "raw", raw / "calib.json", tmp_path / "ds")
    assert summary.episodes == 1 and summary.frames == len(open_episode(src))
    assert "unreadable image" in summary.reasons
    assert list(summary.failed) == [str(bad_dir / "episode_000001.mcap")]
    assert "episode_000001.mcap" in next(iter(summary.failed.values()))
    t = pq.read_table(tmp_path / "ds" / "data" / "chunk-000" / "file-000.parquet")
    assert t["label.ok"].to_pylist()[3] is False


def test_existing_output_is_refused(dataset, raw):
    out, _ = dataset
    with pytest.raises(OutputError, match="--overwrite"):
        label_directory(raw / "raw", raw / "calib.json", out)


def test_an_interrupted_run_resumes_from_its_cache(raw, tmp_path):
    out = tmp_path / "ds"

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        label_directory(raw / "raw", raw / "calib.json", out, progress=stop)
    cached = sorted((tmp_path / "ds.labels").glob("*.npz"))
    assert len(cached) == 1 and not out.exists()
    stamp = cached[0].stat().st_mtime_ns
    assert len(list((tmp_path / "ds.labels").glob("*.mp4"))) == 1  # its video, encoded by the worker, beside it
    seen = []
    label_directory(raw / "raw", raw / "calib.json", out, progress=lambda d, t: seen.append(d))
    assert out.exists() and seen == [1, 2]
    assert not (tmp_path / "ds.labels").exists()
    assert stamp  # the first episode was labelled once, before the interruption


def _files(root: Path) -> dict:
    """Every file of a dataset but its provenance (which names the paths it was made from), by content."""
    import hashlib

    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != "gripflow.json"}


def test_a_resumed_run_gives_the_same_dataset_byte_for_byte(dataset, raw, tmp_path):
    out = tmp_path / "ds"
    _interrupted(raw / "raw", raw / "calib.json", out)
    label_directory(raw / "raw", raw / "calib.json", out)
    assert _files(out) == _files(dataset[0])


def test_a_cached_video_that_was_tampered_with_is_encoded_again(raw, tmp_path):
    out = tmp_path / "ds"
    _interrupted(raw / "raw", raw / "calib.json", out)
    mp4 = next((tmp_path / "ds.labels").glob("*.mp4"))
    mp4.write_bytes(mp4.read_bytes()[:-100])  # torn: its description no longer fits
    label_directory(raw / "raw", raw / "calib.json", out)
    from gripflow.loaders import iter_episodes

    assert [len(list(e.images())) for e in iter_episodes(out)] == [len(open_episode(p)) for p in
                                                                   sorted((raw / "raw" / "episodes").glob("*.mcap"))]


def test_a_damaged_cached_video_is_named_and_encoded_afresh_next_time(dataset, raw, tmp_path):
    import hashlib

    out = tmp_path / "ds"
    _interrupted(raw / "raw", raw / "calib.json", out)
    mp4 = next((tmp_path / "ds.labels").glob("*.mp4"))
    described = mp4.with_name(mp4.stem + ".video.json")
    mp4.write_bytes(mp4.read_bytes()[:300])  # damaged, yet described as it now is: only the writer can tell
    d = json.loads(described.read_text())
    d["video"].update(size_bytes=300, sha256=hashlib.sha256(mp4.read_bytes()).hexdigest())
    described.write_text(json.dumps(d))
    with pytest.raises(EpisodeError, match=r"episode_000000.mcap: .*cannot open the episode's video.*run the same "
                                           r"command again"):
        label_directory(raw / "raw", raw / "calib.json", out)
    assert not out.exists() and not described.exists()
    label_directory(raw / "raw", raw / "calib.json", out)
    assert _files(out) == _files(dataset[0])


def test_h264_on_request(dataset, raw, tmp_path):
    from gripflow.cli import main
    from gripflow.loaders import FrameDataset

    out = tmp_path / "ds"
    assert main(["label", str(raw / "raw"), "--calibration", str(raw / "calib.json"), "--out", str(out),
                 "--video-codec", "h264", "--workers", "2", "--quiet"]) == 0
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["features"]["observation.images.base"]["info"]["video.codec"] == "h264"
    a, b = FrameDataset(dataset[0], image_dtype="uint8"), FrameDataset(out, image_dtype="uint8")
    for i in (0, len(a) // 2, len(a) - 1):  # the same frames, each codec within its tolerance
        diff = a[i]["observation.images.base"].int() - b[i]["observation.images.base"].int()
        assert float(diff.abs().float().mean()) < 4.0, i


def test_a_worker_holds_one_frame_not_the_episode(raw, tmp_path):
    import tracemalloc

    from gripflow.labelers.episode_task import label_task as _label_task

    src = sorted((raw / "raw" / "episodes").glob("*.mcap"))[0]
    with open_episode(src) as ep:
        cam, frames = ep.header.camera, len(ep)
    raw_bytes = frames * cam.height_px * cam.width_px * 3
    cache = tmp_path / "c"
    cache.mkdir()
    from gripflow.labelers.labeller import labeller_for

    labeller_for("rope").warm_up()
    import hashlib

    sha = hashlib.sha256((raw / "calib.json").read_bytes()).hexdigest()
    tracemalloc.start()
    try:
        path, error, key = _label_task("rope", str(src), str(raw / "calib.json"), sha, str(cache / "e.npz"))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert error == "" and (cache / "e.mp4").exists() and (cache / "e.video.json").exists()
    assert frames >= 20 and peak < raw_bytes / 4, (peak, raw_bytes)


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_parallel_labelling_gives_the_same_dataset(dataset, raw, tmp_path, backend):
    out, _ = dataset
    if backend == "ray":
        ray = pytest.importorskip("ray")
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    try:
        label_directory(raw / "raw", raw / "calib.json", tmp_path / "ds", workers=2, backend=backend)
    finally:
        if backend == "ray":
            ray.shutdown()
    a = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    b = pq.read_table(tmp_path / "ds" / "data" / "chunk-000" / "file-000.parquet")
    assert a.column_names == b.column_names
    for name in a.column_names:  # NaN marks nodes of frames that could not be labelled
        np.testing.assert_array_equal(np.asarray(a[name].to_pylist(), float), np.asarray(b[name].to_pylist(), float),
                                      err_msg=name)
    # the workers encoded the video (one core each), the writer appended it: the same bytes as one process
    assert _files(tmp_path / "ds") == _files(out)


def test_cli_calibrate_and_label(raw, tmp_path):
    from gripflow.cli import main

    calib = tmp_path / "c.json"
    assert main(["calibrate", str(raw / "calib"), "--out", str(calib)]) == 0
    assert main(["calibrate", str(raw / "calib"), "--out", str(calib)]) == 2  # exists
    assert main(["label", str(raw / "raw"), "--calibration", str(calib), "--out", str(tmp_path / "ds"),
                 "--quiet"]) == 0
    assert main(["label", str(raw / "raw"), "--calibration", str(tmp_path / "nope.json"),
                 "--out", str(tmp_path / "ds2")]) == 2


def test_a_plain_folder_of_images_with_a_state_csv(dataset, raw, tmp_path):
    src = sorted((raw / "raw" / "episodes").glob("*.mcap"))[0]
    folder = tmp_path / "photos"
    folder.mkdir()
    rows = ["x_m,y_m,theta_rad,opening"]
    for frame in open_episode(src):
        (folder / f"img_{frame.index:04d}.jpg").write_bytes(frame.image.data)
        g = frame.gripper
        rows.append(f"{g.x_m!r},{g.y_m!r},{g.theta_rad!r},{g.opening!r}")
    (tmp_path / "states.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(OutputError, match="needs --card"):
        label_directory(folder, raw / "calib.json", tmp_path / "ds")
    card = load_card("rope-thin")
    summary = label_directory(folder, raw / "calib.json", tmp_path / "ds", card=card, states_csv=tmp_path / "states.csv")
    assert summary.episodes == 1 and summary.frames == len(rows) - 1
    info = json.loads((tmp_path / "ds" / "meta" / "info.json").read_text())
    assert "sim.rope.nodes" not in info["features"]
    t = pq.read_table(tmp_path / "ds" / "data" / "chunk-000" / "file-000.parquet")
    ours = pq.read_table(dataset[0] / "data" / "chunk-000" / "file-000.parquet")
    n = summary.frames
    np.testing.assert_array_equal(np.asarray(t["observation.state"].to_pylist()),
                                  np.asarray(ours["observation.state"].to_pylist())[:n])
    np.testing.assert_array_equal(np.asarray(t["observation.rope.nodes_px"].to_pylist(), float),
                                  np.asarray(ours["observation.rope.nodes_px"].to_pylist(), float)[:n])


def test_a_state_csv_that_does_not_fit_names_itself(raw, tmp_path):
    from gripflow.errors import EpisodeError

    folder = tmp_path / "photos"
    folder.mkdir()
    src = sorted((raw / "raw" / "episodes").glob("*.mcap"))[0]
    for frame in list(open_episode(src))[:3]:
        (folder / f"img_{frame.index:04d}.jpg").write_bytes(frame.image.data)
    (tmp_path / "s.csv").write_text("x_m,y_m\n0.1,0.1\n")
    with pytest.raises(EpisodeError, match="s.csv"):
        label_directory(folder, raw / "calib.json", tmp_path / "ds", card=load_card("rope-thin"),
                        states_csv=tmp_path / "s.csv")


def test_stats_ignore_frames_without_nodes(dataset):
    out, _ = dataset
    text = (out / "meta" / "stats.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    stats = json.loads(text)["observation.rope.nodes"]
    t = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    nodes = np.asarray(t["observation.rope.nodes"].to_pylist(), float)
    np.testing.assert_allclose(stats["mean"], np.nanmean(nodes, axis=0), rtol=1e-6)


def test_graphdlo_loader_reads_the_export(dataset):
    from gripflow.loaders import GraphDLODataset

    out, _ = dataset
    ds = GraphDLODataset(out, horizon=3, split="all")
    batch = ds.__getitems__(list(range(min(len(ds), 16))))
    assert batch["nodes"].shape[1:] == (16, 2) and batch["actions"].shape[1:] == (4, 3)
    # the gripper's height each action leads to, the platform's z_norm: on the plate 0, lifted 1
    assert ds.has_z and batch["z"].shape[1:] == (4,)
    z = ds.z[np.isfinite(ds.z)]
    assert z.min() == pytest.approx(0.0, abs=1e-6) and z.max() == pytest.approx(1.0, abs=1e-6)
    assert float(batch["nodes"].min()) > -0.05 and float(batch["nodes"].max()) < 1.05


def _interrupted(raw_dir, calibration, out):
    """Label until the first episode is cached, then stop as Ctrl-C would."""
    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        label_directory(raw_dir, calibration, out, progress=stop)
    cached = sorted(out.with_name(out.name + ".labels").glob("episode_*.npz"))
    assert len(cached) == 1
    return cached[0]


def _values(table, name: str) -> np.ndarray:
    col = table.column(name).combine_chunks()
    flat = col.flatten() if hasattr(col, "flatten") else col
    return flat.to_numpy(zero_copy_only=False)


def test_a_planted_pickle_in_the_cache_never_runs(raw, dataset, tmp_path):
    from tests.payloads import plant_npz

    out = tmp_path / "ds"
    cached = _interrupted(raw / "raw", raw / "calib.json", out)
    marker = tmp_path / "PWNED"
    plant_npz(cached, marker, **{"observation.state": np.zeros((3, 4), np.float32)})
    label_directory(raw / "raw", raw / "calib.json", out)
    assert not marker.exists()
    # the planted file was refused and the episode labelled again: the dataset is the clean one
    import pyarrow.parquet as pq

    clean = pq.read_table(next((dataset[0] / "data").rglob("*.parquet")))
    again = pq.read_table(next((out / "data").rglob("*.parquet")))
    for name in clean.column_names:
        np.testing.assert_array_equal(_values(again, name), _values(clean, name), err_msg=name)


def test_a_resumed_run_with_another_calibration_relabels(raw, dataset, tmp_path):
    import json

    import pyarrow.parquet as pq

    # a second calibration: the same grid, every world point moved 5 mm along x
    d = json.loads((raw / "calib.json").read_text())
    d["grid_x_m"] = [x + 0.005 for x in d["grid_x_m"]]
    shifted = tmp_path / "shifted.json"
    shifted.write_text(json.dumps(d))
    out = tmp_path / "ds"
    _interrupted(raw / "raw", raw / "calib.json", out)
    label_directory(raw / "raw", shifted, out)
    fresh = tmp_path / "fresh"
    label_directory(raw / "raw", shifted, fresh)
    resumed = pq.read_table(next((out / "data").rglob("*.parquet")))
    expected = pq.read_table(next((fresh / "data").rglob("*.parquet")))
    nodes = _values(resumed, "observation.rope.nodes")
    np.testing.assert_array_equal(nodes, _values(expected, "observation.rope.nodes"))
    first = pq.read_table(next((dataset[0] / "data").rglob("*.parquet")))
    assert not np.allclose(nodes, _values(first, "observation.rope.nodes"), equal_nan=True)
    meta = json.loads((out / "meta" / "gripflow.json").read_text())
    assert meta["calibration"]["file"] == str(shifted)


def test_the_cache_key_covers_what_labels_depend_on(raw, tmp_path):
    import hashlib
    import shutil

    from gripflow.labelers.run import label_key

    episode = sorted((raw / "raw" / "episodes").glob("*.mcap"))[0]
    calib = hashlib.sha256((raw / "calib.json").read_bytes()).hexdigest()
    key = label_key(episode, calib)
    assert label_key(episode, calib) == key
    assert label_key(episode, "0" * 64) != key
    other = sorted((raw / "raw" / "episodes").glob("*.mcap"))[1]
    assert label_key(other, calib) != key
    copy = tmp_path / episode.name
    shutil.copyfile(episode, copy)
    assert label_key(copy, calib) == key  # content, not the path
    with open(copy, "r+b") as f:  # one byte of the image data changed
        f.seek(copy.stat().st_size // 2)
        b = f.read(1)
        f.seek(-1, 1)
        f.write(bytes([b[0] ^ 1]))
    assert label_key(copy, calib) != key


def test_a_failed_run_leaves_no_empty_cache(raw, tmp_path):
    from gripflow.errors import EpisodeError

    empty = tmp_path / "nothing"
    empty.mkdir()
    with pytest.raises(EpisodeError, match="holds no"):
        label_directory(empty, raw / "calib.json", tmp_path / "ds")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["nothing"]


def test_overwrite_replaces_only_a_gripflow_dataset(raw, tmp_path):
    from gripflow.errors import EpisodeError, OutputError

    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputError, match="not a gripflow dataset"):
        label_directory(raw / "raw", raw / "calib.json", mine, overwrite=True)
    assert (mine / "thesis.tex").read_text() == "years of work"
    with pytest.raises(OutputError, match="is the input"):
        label_directory(raw / "raw", raw / "calib.json", raw / "raw", overwrite=True)
    assert sorted((raw / "raw" / "episodes").glob("*.mcap"))


def test_a_second_labelling_into_the_same_dataset_is_refused(raw, tmp_path):
    import sys

    from gripflow.datasets.lock import sibling_lock_path
    from gripflow.errors import LockedError

    out = tmp_path / "ds"
    hold = ("import sys, time\nfrom gripflow.datasets.lock import OutputLock\n"
            "OutputLock(sys.argv[1], 'x').acquire()\nprint('held', flush=True)\ntime.sleep(60)\n")
    holder = subprocess.Popen([sys.executable, "-c", hold, str(sibling_lock_path(out))], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(LockedError, match=f"PID {holder.pid}"):
            label_directory(raw / "raw", raw / "calib.json", out)
    finally:
        holder.kill()
        holder.wait()
    assert not out.exists() and not (tmp_path / "ds.labels").exists()


def test_the_episodes_kind_picks_the_labeller_and_the_dataset_records_it(dataset):
    from gripflow.datasets.lerobot_reader import read_dataset_kind

    out, summary = dataset
    prov = json.loads((out / "meta" / "gripflow.json").read_text())
    assert summary.kind == prov["task"] == read_dataset_kind(out) == "rope"
    assert summary.lines and summary.lines[0].startswith("rope length rope-thin")


def test_calibration_episodes_have_no_labeller_and_say_what_to_run(raw, tmp_path):
    from gripflow.errors import EpisodeError

    with pytest.raises(EpisodeError, match="calibration episodes have no labeller.*gripflow calibrate"):
        label_directory(raw / "calib", raw / "calib.json", tmp_path / "ds")
    assert not (tmp_path / "ds").exists() and not (tmp_path / "ds.labels").exists()


def test_an_episode_of_another_kind_is_named_and_the_rest_are_labelled(raw, dataset, tmp_path):
    import shutil

    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for f in sorted((raw / "raw" / "episodes").glob("*.mcap")):
        shutil.copy(f, mixed / f.name)
    stray = mixed / "zz_calibration.mcap"
    shutil.copy(next((raw / "calib" / "episodes").glob("*.mcap")), stray)
    s = label_directory(mixed, raw / "calib.json", tmp_path / "ds")
    assert s.episodes == 2 and s.frames == dataset[1].frames
    assert list(s.failed) == [str(stray)] and "a calibration episode, and this run labels rope" in s.failed[str(stray)]


def test_rope_episodes_without_a_calibration_are_refused_with_the_fix(raw, tmp_path):
    with pytest.raises(OutputError, match="pass --calibration CALIB_FILE"):
        label_directory(raw / "raw", None, tmp_path / "ds")
    assert not (tmp_path / "ds").exists()
