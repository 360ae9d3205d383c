"""Push datasets in the viewer and in the report."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.errors import ViewError


def test_the_viewer_draws_a_push_dataset_label_truth_contact_and_cone(push_dataset, tmp_path):
    from gripflow.viz.rerun_view import view

    root, _ = push_dataset
    s = view(root, episode=0, save=str(tmp_path / "ds.rrd"))
    assert {"image/object_label", "world/object_label", "world/object", "world/contact_label", "world/motion_cone",
            "world/analytic_velocity", "object/theta_label_rad"} <= set(s.entities)
    assert (tmp_path / "ds.rrd").stat().st_size > 10_000


def test_push_stats_count_the_pushes_and_draw_every_plot(push_dataset, tmp_path):
    from PIL import Image

    from gripflow.viz.stats import compute_stats, merge_stats, write_report

    root, summary = push_dataset
    s = compute_stats(root)
    assert s.kind == "push" and s.frames == summary.frames and s.episodes == 2
    assert len(s.pushes["push-t"]) == 6  # three pushes an episode
    assert 0 < s.contact_share < 1 and s.pose_error_mm.mean() < 0.3
    files = write_report(s, tmp_path / "report")
    assert {"contacts", "speeds", "episode_lengths", "pose_error", "summary"} <= set(files)
    for name, path in files.items():
        if path.suffix == ".png":
            assert np.asarray(Image.open(path).convert("L"), float).std() > 5, f"{name} looks blank"
    md = files["summary"].read_text()
    assert "| push-t | 6 |" in md and f"| frames | {summary.frames}" in md
    two = merge_stats([s, s])
    assert two.frames == 2 * s.frames and len(two.pushes["push-t"]) == 12


def test_one_report_holds_one_task(push_dataset, label_dataset):
    from gripflow.viz.stats import compute_stats, merge_stats

    with pytest.raises(ViewError, match="one report holds datasets of one task"):
        merge_stats([compute_stats(push_dataset[0]), compute_stats(label_dataset[0])])


def test_the_viewer_draws_a_push_run_s_predictions(push_dataset, tmp_path):
    from gripflow.models.push.train import PushTrainSettings, train_push
    from gripflow.viz.rerun_view import view

    root, _ = push_dataset
    train_push(root, tmp_path / "run", settings=PushTrainSettings(minutes=0.02))
    s = view(root, episode=0, run=str(tmp_path / "run"), save=str(tmp_path / "p.rrd"))
    assert {"world/prediction/learned", "world/prediction/hybrid", "world/prediction/physics",
            "world/prediction/analytic",
            "world/prediction/truth_t5"} <= set(s.entities)
