"""Model plug-ins: found by name across tasks, declared without torch, trained only on their task's datasets."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from gripflow.errors import CheckpointError, DatasetError, GripflowError
from gripflow.models.spec import find_model, model_specs


def test_every_model_names_its_task_options_and_entry_points():
    from gripflow.datasets.tasks import TASKS

    specs = model_specs()
    assert "graphdlo" in specs
    for spec in specs.values():
        assert spec.kind in TASKS and spec.baselines and spec.summary
        assert callable(spec.entry("train")) and callable(spec.entry("evaluate"))
        assert len({o.flag for o in spec.options}) == len(spec.options)


def test_declaring_the_models_imports_no_torch():
    code = "import sys; from gripflow.models.spec import model_specs; model_specs(); print('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "False"


def test_an_unknown_model_lists_the_known_ones_by_task():
    with pytest.raises(GripflowError, match="unknown model 'nope'; known models: rope: graphdlo"):
        find_model("nope")


def test_a_model_refuses_a_dataset_of_another_task(label_dataset, tmp_path):
    from gripflow.models.run import train_model

    root = tmp_path / "ds"
    shutil.copytree(label_dataset[0], root)
    meta = root / "meta" / "gripflow.json"
    meta.write_text(json.dumps({**json.loads(meta.read_text()), "task": "calibration"}))
    with pytest.raises(DatasetError, match="a calibration dataset, and graphdlo is a rope model"):
        train_model("graphdlo", root, tmp_path / "run", {})
    assert not (tmp_path / "run").exists()


def test_eval_checks_the_run_holds_the_model(tmp_path, label_dataset):
    from gripflow.models.run import evaluate_model

    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.json").write_text(json.dumps({"model": "othermodel"}))
    with pytest.raises(CheckpointError, match="holds a run of model 'othermodel', not graphdlo"):
        evaluate_model("graphdlo", tmp_path / "run", label_dataset[0])
    with pytest.raises(CheckpointError, match="a `gripflow train` run"):
        evaluate_model("graphdlo", tmp_path / "missing", label_dataset[0])
