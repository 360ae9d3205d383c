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
