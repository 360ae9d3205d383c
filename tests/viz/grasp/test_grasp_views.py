"""Grasp scenes, trials, datasets and a GQ-CNN's plan in the viewer."""

from __future__ import annotations

import pytest

from gripflow.collectors.grasp.trials import run_trials
from gripflow.collectors.run import collect
from gripflow.datasets import load_card
from gripflow.labelers.run import label_directory


@pytest.fixture(scope="module")
def grasp_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gview")
    collect(load_card("grasp-primitives", overrides={"grasps.per_scene": 8}), tmp / "col", episodes=3, seed=6)
    label_directory(tmp / "col", None, tmp / "ds")
    run_trials(tmp / "ds", tmp / "trials", trials=1)
    from gripflow.models.grasp.gqcnn import GQCNNSettings
    from gripflow.models.grasp.train import train_gqcnn_run

    train_gqcnn_run(tmp / "ds", tmp / "run", GQCNNSettings(minutes=0.02, epochs=1), split_mode="image",
                    val_share=0.34)
    return tmp


def test_the_viewer_draws_scenes_trials_grasps_and_the_plan(grasp_run, tmp_path):
    from gripflow.viz.rerun_view import view

    s = view(grasp_run / "col" / "episodes" / "episode_000000.mcap", save=str(tmp_path / "scene.rrd"))
    assert "world/objects" in s.entities
    trial = next((grasp_run / "trials" / "episodes").glob("*.mcap"))
    s = view(trial, save=str(tmp_path / "trial.rrd"))
    assert {"world/jaws", "world/objects", "trial/phase", "trial/outcome"} <= set(s.entities)
    s = view(grasp_run / "ds", episode=0, save=str(tmp_path / "ds.rrd"))
    assert {"world/grasps", "world/grasp", "world/collision", "grasp/robust_ferrari_canny",
            "grasp/max_force_n"} <= set(s.entities)
    s = view(grasp_run / "ds", episode=0, run=str(grasp_run / "run"), save=str(tmp_path / "plan.rrd"))
    assert {"grasp/gqcnn", "world/plan"} <= set(s.entities)
    assert (tmp_path / "plan.rrd").stat().st_size > 10_000


def test_the_grasp_report_counts_and_draws(grasp_run, tmp_path):
    import numpy as np
    import pyarrow.parquet as pq
    from PIL import Image

    from gripflow.cli import main
    from gripflow.datasets.grasp import schema
    from gripflow.viz.stats import compute_stats, merge_stats, write_report

    s = compute_stats(grasp_run / "ds")
    t = pq.read_table(grasp_run / "ds" / "data" / "chunk-000" / "file-000.parquet")
    robust = np.asarray(t[schema.ROBUST].to_pylist()).ravel()
    assert s.kind == "grasp" and s.scenes == 3 and s.grasps == t.num_rows
    np.testing.assert_allclose(s.robust, robust, rtol=1e-6)
    files = write_report(s, tmp_path / "report")
    assert {"quality", "robust_vs_plain", "widths", "summary"} <= set(files)
    for name, path in files.items():
        if path.suffix == ".png":
            assert np.asarray(Image.open(path).convert("L"), float).std() > 5, f"{name} looks blank"
    md = files["summary"].read_text()
    assert f"| grasps | {t.num_rows} |" in md and "| grasp-primitives |" in md
    assert merge_stats([s, s]).grasps == 2 * s.grasps
    assert main(["stats", str(grasp_run / "ds"), "--out", str(tmp_path / "cli-report")]) == 0
