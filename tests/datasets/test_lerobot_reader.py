"""The LeRobot reader: a malformed info.json or episode table is refused, naming the file and every problem."""

import json
import shutil

import pytest

from gripflow.datasets.lerobot_reader import read_columns, read_episode_table, read_info, read_tasks
from gripflow.errors import DatasetError


def test_reads_what_the_writer_wrote(label_dataset):
    root, _ = label_dataset
    info = read_info(root)
    table = read_episode_table(root)
    cols = read_columns(root, ["episode_index", "observation.rope.nodes"])
    assert sorted(table) == [0, 1] and info["total_frames"] == len(cols["episode_index"])
    assert cols["observation.rope.nodes"].shape[1] == info["features"]["observation.rope.nodes"]["shape"][0]
    assert list(read_tasks(root).values())[0].startswith("manipulate the rope")


def test_malformed_info_lists_every_problem(label_dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(label_dataset[0], root)
    info = json.loads((root / "meta" / "info.json").read_text())
    info["fps"] = 0
    info["features"]["observation.state"]["shape"] = "4"
    del info["video_path"]
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError) as e:
        read_info(root)
    message = str(e.value)
    assert message.startswith(f"{root / 'meta' / 'info.json'}: malformed LeRobot info")
    for part in ("fps is 0", "features.observation.state.shape", "video_path: expected a string"):
        assert part in message


def test_a_missing_column_names_its_file(label_dataset):
    root, _ = label_dataset
    with pytest.raises(DatasetError, match="file-000.parquet: corrupted parquet file"):
        read_columns(root, ["no.such.feature"])
