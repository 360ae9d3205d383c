"""Every command against a table of bad inputs: one line on stderr, exit status 2, no input changed, no debris.

To cover a new command or task, add its rows to ``ROWS``: the arguments (with
``{name}`` standing for a path of the ``world`` fixture, ``{new}`` for a fresh
path that must stay absent) and a fragment the one-line message must contain.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import socket
from pathlib import Path

import pytest

from gripflow.cli import main
from tests.payloads import plant_checkpoint

ROWS = [
    # collect
    ("collect rope-thin --episodes 1000000000000 --out {new}", "--episodes: must be from 1 to 1000000"),
    ("collect rope-thin --episodes 1 --seed -1 --out {new}", "--seed: must be from 0"),
    ("collect rope-thin --episodes 1 --workers 0 --out {new}", "--workers: must be from 1 to 1024"),
    ("collect nope --episodes 1 --out {new}", "known cards: calibration"),
    ("collect rope-thin --episodes 1 --out {new} --set episode.push_share=nan", "episode.push_share: nan is not a finite"),
    ("collect rope-thin --episodes 1 --out {new} --set camera.fx_px=inf", "camera.fx_px: inf is not a finite"),
    ("collect rope-thin --episodes 1 --out {new} --set real_pose_period_s=inf", "real_pose_period_s: inf is not a finite"),
    ("collect rope-thin --episodes 1 --out {calib_json}", "is a file, not a directory"),
    ("collect rope-thin --episodes 1 --out {readonly}/c", "cannot write there"),
    ("collect rope-thin --episodes 1 --out {ds} --overwrite", "not a gripflow collection"),
    ("collect rope-thin --episodes 1 --out {raw}", "holds a collection of card"),
    ("collect rope-thin --episodes 2 --quiet --out {foreign} --seed 4 " + " ".join(
        f"--set {k}={v}" for k, v in {"episode.waypoints_min": 4, "episode.waypoints_max": 5,
                                      "episode.grasp_waypoints_min": 1, "episode.grasp_waypoints_max": 2}.items()),
     "not of this collection"),
    # calibrate
    ("calibrate {calib} --out {calib}", "is the input"),
    ("calibrate {calib}/episodes/episode_000000.mcap --out {calib}/episodes/episode_000000.mcap --overwrite",
     "is the input"),
    ("calibrate {calib} --out {empty_dir}", "is a directory"),
    ("calibrate {calib} --out {calib_json}", "exists; pass --overwrite"),
    ("calibrate {calib} --out {raw}/manifest.json --overwrite", "not a gripflow calibration"),
    ("calibrate {calib} --out {new}/c.json", "no such directory"),
    ("calibrate {raw} --out {new}.json", "not a calibration run"),
    ("calibrate {meta_only} --out {new}.json", "not a calibration run"),
    # label
    ("label {raw} --calibration {calib_json} --out {raw} --overwrite --quiet", "is the input"),
    ("label {raw} --calibration {calib_json} --out {root} --overwrite --quiet", "holds the input"),
    ("label {raw} --calibration {calib_json} --out {calib_json} --overwrite --quiet", "is the input"),
    ("label {raw} --calibration {calib_json} --out {ds} --quiet", "exists; pass --overwrite"),
    ("label {raw} --calibration {calib_json} --out {calib} --overwrite --quiet", "not a gripflow dataset"),
    ("label {raw} --calibration {calib_reversed} --out {new} --quiet", "grid_x_m: coordinates must increase"),
    ("label {raw} --calibration {calib_nan} --out {new} --quiet", "grid_y_m: needs at least 2 finite"),
    ("label {raw} --calibration {calib_shape} --out {new} --quiet", "grid_px: shape"),
    ("label {raw} --calibration {calib_type} --out {new} --quiet", "homography: expected"),
    ("label {raw} --calibration {raw} --out {new} --quiet", "is a directory"),
    ("label {raw} --calibration {calib_json} --out {reversed_json} --overwrite --quiet", "a file, not a directory"),
    ("label {raw} --calibration {calib_json} --out {readonly}/ds --quiet", "cannot create the dataset's folder"),
    ("label {new}-missing --calibration {calib_json} --out {new} --quiet", "no such file or directory"),
    ("label {meta_only} --calibration {calib_json} --out {new} --quiet", "no episode could be labelled"),
    ("label {non_json} --calibration {calib_json} --out {new} --quiet", "malformed gripflow episode metadata"),
    # info
    ("info {meta_only}/episode_000000.mcap --check", "no frames"),
    ("info {non_json}/episode_000000.mcap", "malformed gripflow episode metadata"),
    ("info {torn} --check", "1 problem with the episode files"),
    ("info {empty_dir}", "no manifest.json"),
    # view
    ("view {holey} --episode 1 --save {new}.rrd", "episode 1 is not in this collection; it holds episodes 0"),
    ("view {ds} --episode -1", "--episode: must be at least 0"),
    ("view {ds_no_video} --save {new}.rrd", "cannot read episode 0's video"),
    ("view {ds_cut_video} --save {new}.rrd", "cannot read episode 0's video"),
    ("view {raw}/episodes/episode_000000.mcap --save {raw}/episodes/episode_000000.mcap", "is the input"),
    ("view {raw} --serve --port {taken_port}", "in use"),
    # cards
    ("cards nope", "unknown card 'nope'"),
    ("cards {calib_json}", "not valid TOML"),
    # demo
    ("demo --out {calib_json}", "is a file, not a directory"),
    ("demo --episodes 0", "--episodes: must be from 1 to 1000"),
    # stats
    ("stats {ds} --out {ds}", "is the input"),
    ("stats {ds} --out {calib}", "not a gripflow report"),
    ("stats {raw} --out {new}", "not a LeRobot v3.0 dataset"),
    # train
    ("train graphdlo {ds} --out {ds} --quiet", "is the input"),
    ("train graphdlo {ds} --out {calib} --quiet", "not a gripflow training run"),
    ("train graphdlo {ds} --out {new} --minutes nan --quiet", "--minutes: must be a finite number"),
    ("train graphdlo {ds} --out {new} --lr 0 --quiet", "--lr: must be a finite number above 0"),
    # eval
    ("eval graphdlo {evil_run} {ds}", "refused: the file holds more than tensors"),
    ("eval graphdlo {run} {ds} --json {ds}/meta/info.json", "not a gripflow eval table"),
    ("eval graphdlo {run} {ds} --json {ds}", "is the input"),
    # export (the push task's formats)
    ("export mit-push {ds} --out {new} --quiet", "a rope dataset; mit-push exports push datasets"),
    ("export mit-push {raw} --out {new} --quiet", "not a LeRobot v3.0 dataset"),
    ("export mit-push {ds} --out {ds} --quiet", "a rope dataset"),
    ("export bogus {ds} --out {new}", "invalid choice: 'bogus'"),
    ("export dexnet {ds} --out {new}", "a rope dataset; dexnet exports grasp datasets"),
    ("trial {ds} --out {new}", "a rope dataset; `gripflow trial` executes grasp datasets"),
    ("trial {ds} --out {new} --trials 0", "--trials"),
    # push cards
    ("collect push-t --episodes 1 --out {new} --set push_object.com_m=[0.02,0.02]", "lies outside the footprint"),
    ("collect push-t --episodes 1 --out {new} --set push_object.radius_m=0.01", "a polygon object gives polygon_m"),
    # grasp cards
    ("collect grasp-primitives --episodes 1 --out {new} --set grasp_objects.shapes=[\"cone\"]",
     "grasp_objects.shapes: unknown cone"),
    ("collect grasp-primitives --episodes 1 --out {new} --set grasp_objects.per_scene=[3,1]",
     "grasp_objects.per_scene: low must not exceed high"),
]


def _tree(root: Path) -> dict:
    """Every path under ``root``: a file's digest, or "dir"."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = "dir"
        for f in filenames:
            p = os.path.join(dirpath, f)
            out[os.path.relpath(p, root)] = hashlib.sha256(Path(p).read_bytes()).hexdigest()
    return out


def _calibration_variant(src: Path, dst: Path, change) -> str:
    d = json.loads(src.read_text())
    change(d)
    dst.write_text(json.dumps(d))
    return str(dst)


def _mcap_folder(folder: Path, metadata: dict[str, dict[str, str]]) -> str:
    """A folder holding one MCAP file with only these metadata records (no messages)."""
    from mcap.writer import Writer

    folder.mkdir()
    with open(folder / "episode_000000.mcap", "wb") as f:
        w = Writer(f)
        w.start()
        for name, data in metadata.items():
            w.add_metadata(name, data)
        w.finish()
    return str(folder)


@pytest.fixture(scope="module")
def world(label_raw, label_dataset, tmp_path_factory):
    """Copies of a collection, a calibration, a dataset and a run, and damaged variants of each."""
    from gripflow.datasets.episode_reader import open_episode
    from gripflow.models.rope.graphdlo import GraphDLOConfig
    from gripflow.models.rope.train import TrainSettings, train_graphdlo

    root = tmp_path_factory.mktemp("world")
    shutil.copytree(label_raw / "raw", root / "raw")
    shutil.copytree(label_raw / "calib", root / "calib")
    shutil.copyfile(label_raw / "calib.json", root / "calib.json")
    shutil.copytree(label_dataset[0], root / "ds")
    train_graphdlo(root / "ds", root / "run", GraphDLOConfig(horizon=2, hidden=8), TrainSettings(minutes=0.01))
    shutil.copytree(root / "run", root / "evil_run")
    plant_checkpoint(root / "evil_run" / "model.pt", root / "PWNED")
    (root / "empty_dir").mkdir()
    paths = {name: str(root / name) for name in ("raw", "calib", "ds", "run", "evil_run", "empty_dir")}
    paths.update(root=str(root), calib_json=str(root / "calib.json"), reversed_json=str(root / "reversed.json"))
    calib = root / "calib.json"
    paths["calib_reversed"] = _calibration_variant(calib, root / "reversed.json", lambda d: d["grid_x_m"].reverse())
    paths["calib_nan"] = _calibration_variant(calib, root / "nan.json", lambda d: d.update(grid_y_m=[float("nan")] * len(d["grid_y_m"])))
    paths["calib_shape"] = _calibration_variant(calib, root / "shape.json", lambda d: d["grid_px"].pop())
    paths["calib_type"] = _calibration_variant(calib, root / "type.json", lambda d: d.update(homography="eye(3)"))
    with open_episode(root / "raw" / "episodes" / "episode_000000.mcap") as ep:
        header = {k: v for k, v in ep._reader.iter_metadata().__next__().metadata.items()}
    paths["meta_only"] = _mcap_folder(root / "meta_only", {"gripflow.episode": header})
    paths["non_json"] = _mcap_folder(root / "non_json", {"gripflow.episode": {**header, "card": "{not json"}})
    for name in ("foreign", "torn", "holey"):
        shutil.copytree(root / "raw", root / name)
        paths[name] = str(root / name)
    shutil.copyfile(root / "calib" / "episodes" / "episode_000000.mcap", root / "foreign" / "episodes" / "episode_000001.mcap")
    torn = root / "torn" / "episodes" / "episode_000001.mcap"
    torn.write_bytes(torn.read_bytes()[: torn.stat().st_size // 2])
    (root / "holey" / "episodes" / "episode_000001.mcap").unlink()
    for name, cut in (("ds_no_video", None), ("ds_cut_video", 0.3)):
        shutil.copytree(root / "ds", root / name)
        video = next((root / name / "videos").rglob("*.mp4"))
        if cut is None:
            video.unlink()
        else:
            video.write_bytes(video.read_bytes()[: int(video.stat().st_size * cut)])
        paths[name] = str(root / name)
    paths["readonly"] = _readonly_dir(root)
    return root, paths


def _readonly_dir(root: Path) -> str:
    if os.geteuid() == 0:  # root writes anywhere a mode allows nothing: sysfs refuses new entries even to root
        return "/sys/gripflow-test-readonly"
    d = root / "readonly"
    d.mkdir()
    d.chmod(0o555)
    return str(d)


@pytest.fixture(scope="module")
def taken_port():
    """A port some other program listens on, for the duration of the module."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(1)
    yield sock.getsockname()[1]
    sock.close()


@pytest.mark.parametrize("args, message", ROWS, ids=[r[0].split(" {")[0] + f"-{i}" for i, r in enumerate(ROWS)])
def test_bad_input_gets_one_line_and_changes_nothing(world, taken_port, args, message, tmp_path, capsys):
    root, paths = world
    new = tmp_path / "new-output"
    argv = [a.format(**paths, new=new, taken_port=taken_port) for a in args.split(" ")]
    before = _tree(root)
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's refusals
        code = exc.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert message in lines[0]
    assert "weights_only" not in err and "\x1b[" not in err
    assert _tree(root) == before, "an input changed, or a failed command left files behind"
    assert not any(p.name.startswith("new-output") for p in tmp_path.iterdir()), "a failed command left debris"
    assert not (root / "PWNED").exists()
