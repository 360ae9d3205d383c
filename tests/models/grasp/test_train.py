"""`gripflow train gqcnn` and `gripflow eval gqcnn` on a labelled grasp dataset, object-wise split."""

from __future__ import annotations

import json

import pytest

from gripflow.cli import main
from gripflow.collectors.run import collect
from gripflow.datasets import load_card
from gripflow.labelers.run import label_directory


@pytest.fixture(scope="module")
def grasp_ds(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gq")
    collect(load_card("grasp-random-objects", overrides={"grasps.per_scene": 16}), tmp / "col", episodes=5, seed=2)
    label_directory(tmp / "col", None, tmp / "ds")
    return tmp


def test_train_then_eval_holds_out_whole_objects(grasp_ds, capsys):
    run = grasp_ds / "run"
    assert main(["train", "gqcnn", str(grasp_ds / "ds"), "--out", str(run), "--minutes", "0.05", "--epochs", "2",
                 "--quiet"]) == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["model"] == "gqcnn" and cfg["dataset"]["split_mode"] == "object"
    train = cfg["train"]
    assert (train["optimizer"], train["lr"], train["subtract"], train["batch_size"], train["weight_decay"]) == \
        ("adam", 1e-3, True, 64, 5e-4)  # the recipe that learns on a CPU, by default
    held = set(cfg["dataset"]["val_groups"])
    assert held  # whole objects (random_urdfs numbers) held out
    out = grasp_ds / "eval.json"
    assert main(["eval", "gqcnn", str(run), str(grasp_ds / "ds"), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "gqcnn" in text and "majority" in text and "ferrari_canny" in text
    r = json.loads(out.read_text())
    assert r["split"] == "val" and r["datapoints"] > 0
    for m in ("gqcnn", "majority", "ferrari_canny"):
        assert 0.0 <= r["metrics"][m]["accuracy"] <= 1.0
    assert r["error_ratio"] >= 0


def test_dexnets_own_recipe_is_one_flag_away(grasp_ds):
    run = grasp_ds / "run-sgd"
    assert main(["train", "gqcnn", str(grasp_ds / "ds"), "--out", str(run), "--minutes", "0.05", "--epochs", "1",
                 "--sgd", "--lr", "0.01", "--no-subtract", "--quiet"]) == 0
    train = json.loads((run / "config.json").read_text())["train"]
    assert (train["optimizer"], train["lr"], train["subtract"]) == ("sgd", 0.01, False)


def test_gqcnn_refuses_other_datasets_and_runs(grasp_ds, tmp_path, capsys):
    assert main(["train", "gqcnn", str(grasp_ds / "col"), "--out", str(tmp_path / "r"), "--quiet"]) != 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip()
    assert main(["eval", "gqcnn", str(tmp_path), str(grasp_ds / "ds")]) != 0
    assert "Traceback" not in capsys.readouterr().err
