"""What gripflow may remove: only its own outputs, by their markers; never an input."""

import json

import pytest

from gripflow.datasets.outputs import (LABEL_CACHE_MARKER, check_not_input, check_replaceable, is_output,
                                       remove_output, writable_dir)
from gripflow.errors import OutputError


def _dataset(root):
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    (root / "data" / "chunk-000").mkdir(parents=True)
    (root / "meta" / "info.json").write_text("{}")
    (root / "meta" / "gripflow.json").write_text('{"format": "gripflow.dataset/1"}')
    (root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").write_bytes(b"x")
    (root / "data" / "chunk-000" / "file-000.parquet").write_bytes(b"x")
    return root


def test_a_marked_dataset_is_removed(tmp_path):
    root = _dataset(tmp_path / "ds")
    (root / "view.rrd").write_bytes(b"x")
    assert is_output(root, "dataset") and check_replaceable(root, "dataset")
    remove_output(root, "dataset")
    assert not root.exists()


@pytest.mark.parametrize("stray", ["notes.txt", "meta/my-analysis.csv", "data/chunk-000/extra.parquet"])
def test_a_dataset_holding_anything_else_is_refused_at_any_depth(tmp_path, stray):
    root = _dataset(tmp_path / "ds")
    (root / stray).write_text("mine")
    with pytest.raises(OutputError, match=stray.split("/")[-1].split(".")[0]):
        remove_output(root, "dataset")
    assert (root / stray).read_text() == "mine"


def test_unmarked_directories_and_files_are_refused(tmp_path):
    plain = tmp_path / "plain"
    plain.mkdir()
    (plain / "a.txt").write_text("a")
    for kind in ("dataset", "label cache", "report", "partial dataset"):
        with pytest.raises(OutputError, match="not a gripflow"):
            remove_output(plain, kind)
    with pytest.raises(OutputError, match="a file, not a directory"):
        remove_output(plain / "a.txt", "dataset")
    assert (plain / "a.txt").exists()


def test_empty_and_missing_outputs_are_nothing_to_refuse(tmp_path):
    (tmp_path / "empty").mkdir()
    assert check_replaceable(tmp_path / "empty", "dataset") is False
    remove_output(tmp_path / "empty", "dataset")
    assert not (tmp_path / "empty").exists()
    remove_output(tmp_path / "missing", "dataset")


def test_a_label_cache_holds_only_its_files(tmp_path):
    cache = tmp_path / "ds.labels"
    (cache / "source").mkdir(parents=True)
    (cache / LABEL_CACHE_MARKER).touch()
    (cache / "episode_000000.npz").write_bytes(b"x")
    remove_output(cache, "label cache")
    assert not cache.exists()


def test_markers_of_the_file_kinds(tmp_path):
    (tmp_path / "c.json").write_text(json.dumps({"format": "gripflow.calibration/1"}))
    (tmp_path / "other.json").write_text("[1, 2]")
    assert is_output(tmp_path / "c.json", "calibration") and not is_output(tmp_path / "other.json", "calibration")
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"model": "graphdlo", "config": {}}))
    assert is_output(run, "run") and not is_output(tmp_path, "run")


def test_an_output_that_is_or_holds_an_input_is_refused(tmp_path):
    raw = tmp_path / "raw"
    (raw / "episodes").mkdir(parents=True)
    with pytest.raises(OutputError, match="is the input"):
        check_not_input(raw, [raw])
    with pytest.raises(OutputError, match="holds the input"):
        check_not_input(tmp_path, [raw / "episodes"])
    with pytest.raises(OutputError, match="is the input"):
        check_not_input(tmp_path / "raw" / ".." / "raw", [raw])  # the same directory, spelt otherwise
    check_not_input(raw / "ds", [raw])  # a new output inside an input directory deletes nothing
    check_not_input(tmp_path / "ds", [raw, None])


def test_writable_dir_names_what_is_wrong(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputError, match="is a file"):
        writable_dir(tmp_path / "f")
    with pytest.raises(OutputError, match="cannot write there"):
        writable_dir(tmp_path / "f" / "sub")
    assert writable_dir(tmp_path / "a" / "b").is_dir()
    assert sorted(p.name for p in (tmp_path / "a" / "b").iterdir()) == []
