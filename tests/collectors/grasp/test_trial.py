"""Physical grasp trials in PyBullet: a held grasp lifts its object, a miss does not, and `gripflow trial`
records every trial as an episode with its outcome."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from gripflow.cli import main
from gripflow.collectors.grasp.trial import LIFT_M, GraspTrial, GraspTrialWorkcell
from gripflow.collectors.grasp.trials import run_trials
from gripflow.collectors.run import collect
from gripflow.datasets import load_card, open_episode
from gripflow.labelers.run import label_directory

CARD = load_card("grasp-primitives")


def _cube_scene(mass_kg: float = 0.05) -> dict:
    """One 30 mm cube resting flat at (0.1, 0.08) on the plate."""
    return {"objects/pose_m": np.array([[0.1, 0.08, 0.015, 0.0, 0.0, 0.0, 1.0]]), "objects/kind": np.array([0]),
            "objects/dims_m": np.array([[0.03, 0.03, 0.03]]), "objects/urdf": np.array([-1]),
            "objects/mass_kg": np.array([mass_kg]), "objects/mu": np.array([0.5])}


def _run(trial: GraspTrial, sim: dict) -> tuple[GraspTrialWorkcell, list]:
    cell = GraspTrialWorkcell(CARD, 0, 0, sim, trial)
    try:
        frames = list(cell.frames())
    finally:
        cell.close()
    return cell, frames


def test_a_squeeze_across_the_cube_lifts_it_and_a_miss_does_not():
    held, frames = _run(GraspTrial((0.1, 0.08, 0.015), (1.0, 0.0, 0.0), 0.03, 0, 0), _cube_scene())
    assert held.success and held.lift_m == pytest.approx(LIFT_M, abs=0.01)
    phases = [int(f.sim["trial/phase"][0]) for f in frames]
    assert phases == sorted(phases) and set(phases) == {0, 1, 2, 3, 4}
    assert frames[-1].sim["trial/success"][0] == 1
    # the pads closed on the cube's faces, 30 mm apart
    assert held.closed_width_m == pytest.approx(0.03, abs=0.001)
    assert frames[-1].sim["trial/closed_width_m"][0] == held.closed_width_m
    # the jaws close 4 cm to the side of the cube: nothing between them
    missed, _ = _run(GraspTrial((0.1, 0.12, 0.015), (1.0, 0.0, 0.0), 0.03, 0, 0), _cube_scene())
    # nothing stops the pads: they close to where they are driven, 6 mm inside each planned contact
    assert not missed.success and abs(missed.lift_m) < 0.01 and missed.closed_width_m == pytest.approx(0.018, abs=5e-4)
    # the same grasp with frictionless jaws cannot hold the weight
    slippery, _ = _run(GraspTrial((0.1, 0.08, 0.015), (1.0, 0.0, 0.0), 0.03, 0, 0, mu=0.01), _cube_scene(0.2))
    assert not slippery.success


@pytest.fixture(scope="module")
def grasp_dataset(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("trials")
    collect(load_card("grasp-primitives", overrides={"grasps.per_scene": 6}), tmp / "col", episodes=2, seed=3)
    label_directory(tmp / "col", None, tmp / "ds")
    return tmp


def test_trials_are_episodes_with_outcomes_and_repeat_exactly(grasp_dataset, tmp_path):
    s = run_trials(grasp_dataset / "ds", tmp_path / "t", trials=4, seed=1)
    rows = list(csv.DictReader(open(s.table)))
    assert s.trials == len(rows) == 4 and s.successes == sum(int(r["success"]) for r in rows)
    for r in rows:
        with open_episode(tmp_path / "t" / "episodes" / r["episode"]) as ep:
            frames = list(ep.frames())
            assert ep.header.fps == 10 and len(frames) > 20
        last = frames[-1].sim
        assert int(last["trial/success"][0]) == int(r["success"]) and int(last["trial/row"][0]) == int(r["row"])
        assert float(r["closed_width_m"]) == pytest.approx(float(last["trial/closed_width_m"][0]), abs=1e-5)
        assert 0.0 < float(r["width_m"]) <= CARD.grasps.max_width_m
    again = run_trials(grasp_dataset / "ds", tmp_path / "t2", trials=4, seed=1, workers=2)
    assert open(again.table).read() == open(s.table).read()


def test_bad_trial_runs_say_why(grasp_dataset, tmp_path, capsys):
    keep = tmp_path / "mine"
    keep.mkdir()
    (keep / "notes.txt").write_text("mine")
    assert main(["trial", str(grasp_dataset / "ds"), "--out", str(keep), "--overwrite", "--trials", "1",
                 "--quiet"]) != 0
    assert (keep / "notes.txt").exists() and "not a gripflow trial run" in capsys.readouterr().err
    assert main(["trial", str(grasp_dataset / "col"), "--out", str(tmp_path / "x"), "--quiet"]) != 0
    assert "not a LeRobot v3.0 dataset" in capsys.readouterr().err
    # a scene labelled from episodes since moved away: named, not a traceback
    moved = grasp_dataset / "col-moved"
    (grasp_dataset / "col").rename(moved)
    try:
        assert main(["trial", str(grasp_dataset / "ds"), "--out", str(tmp_path / "y"), "--trials", "2",
                     "--quiet"]) != 0
        err = capsys.readouterr().err
        assert "is missing" in err and "Traceback" not in err
    finally:
        moved.rename(grasp_dataset / "col")
