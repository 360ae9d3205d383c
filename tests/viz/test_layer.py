"""View layers and reports by task: a kind without a layer is still viewed; a dataset's kind is found."""

from __future__ import annotations

import shutil

import pytest

from gripflow.datasets.lerobot_reader import read_dataset_kind
from gripflow.errors import DatasetError, ViewError
from gripflow.viz.layer import ViewLayer, stats_module, view_layer


def test_each_task_gets_its_layer_and_a_kind_without_one_the_base():
    assert view_layer("rope").kind == "rope" and view_layer("calibration").kind == "calibration"
    base = view_layer("no-such-task")
    assert type(base) is ViewLayer and base.episode(None, None, None, [], None) == [] and base.series() == []
    with pytest.raises(ViewError, match="no model predictions"):
        base.predictions(None, None, "ds", 0, "run", None, {}, 0, 0, None)


def test_a_task_without_a_report_says_so():
    with pytest.raises(ViewError, match="calibration datasets have no report"):
        stats_module("calibration", where="ds")


def test_a_dataset_without_gripflow_meta_is_known_by_its_marker_feature(label_dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(label_dataset[0], root)
    (root / "meta" / "gripflow.json").unlink()
    assert read_dataset_kind(root) == "rope"
    info = (root / "meta" / "info.json").read_text().replace("observation.rope.nodes\"", "observation.other\"")
    (root / "meta" / "info.json").write_text(info)
    with pytest.raises(DatasetError, match="not a dataset of any task gripflow knows"):
        read_dataset_kind(root)


def test_a_calibration_episode_is_viewed_with_its_cube(small_calibration_card, tmp_path):
    from gripflow.collectors.run import collect
    from gripflow.viz.rerun_view import view

    collect(small_calibration_card, tmp_path / "c", episodes=1)
    s = view(tmp_path / "c", save=str(tmp_path / "c.rrd"))
    assert {"image", "image/cube", "world/cube", "image/gripper"} <= set(s.entities)
