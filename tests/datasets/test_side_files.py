"""The reasons table: write then read, per episode, and its categories."""

import pytest

from gripflow.datasets.side_files import REASONS_FILE, read_reasons, reason_category, write_reasons
from gripflow.errors import DatasetError


def test_reasons_write_then_read(tmp_path):
    (tmp_path / "meta").mkdir()
    assert read_reasons(tmp_path) is None
    write_reasons(tmp_path / REASONS_FILE, [["", "crossing (3 branches)", ""], ["lost tip"]])
    assert read_reasons(tmp_path) == {(0, 1): "crossing (3 branches)", (1, 0): "lost tip"}
    assert read_reasons(tmp_path, 1) == {(1, 0): "lost tip"}
    (tmp_path / REASONS_FILE).write_bytes(b"PAR1 not really")
    with pytest.raises(DatasetError, match="gripflow_reasons.parquet: corrupted"):
        read_reasons(tmp_path)


def test_reason_category_drops_particulars():
    assert reason_category("unresolvable crossing (a junction of 5 branches)") == "unresolvable crossing"
    assert reason_category("3 nodes outside the calibrated region") == "N nodes outside the calibrated region"


def test_the_normaliser_is_written_and_read_back_and_a_bad_one_named(tmp_path):
    import json

    import pytest

    from gripflow.datasets.side_files import normaliser_entry, read_normaliser
    from gripflow.errors import DatasetError

    (tmp_path / "meta").mkdir()
    assert read_normaliser(tmp_path) is None  # not gripflow's: no units
    meta = tmp_path / "meta" / "gripflow.json"
    meta.write_text(json.dumps({"format": "gripflow.dataset/1", **normaliser_entry((0.0, 0.22), (0.0, 0.16))}))
    assert read_normaliser(tmp_path) == ((0.0, 0.22), (0.0, 0.16))
    for bad in ({"x_m": [0.2, 0.1], "y_m": [0, 1]}, {"x_m": "wide"}, [1, 2]):
        meta.write_text(json.dumps({"normaliser": bad}))
        with pytest.raises(DatasetError, match="gripflow.json: malformed normaliser"):
            read_normaliser(tmp_path)
    meta.write_text("[1, 2]")
    with pytest.raises(DatasetError, match="not a JSON object"):
        read_normaliser(tmp_path)
