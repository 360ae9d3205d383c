"""The same card, seed and index give the same episode bytes; the same raw episodes give the same datasets.

The recorded digests (tests/golden/digests.json) may change only in a commit that
says which output changed and why.
"""

import json

import pytest

from tests.golden.digests import GOLDEN, compute


def test_outputs_match_the_recorded_digests(tmp_path):
    from gripflow.collectors.record import versions

    golden = json.loads(GOLDEN.read_text())
    now = compute(tmp_path)
    expected = dict(golden["digests"])
    if golden["versions"] != versions():
        # episode headers record these versions, so the files' bytes differ; their contents must not
        expected = {k: v for k, v in expected.items() if "-ds/" in k}
        now = {k: v for k, v in now.items() if "-ds/" in k}
    assert set(now) == set(expected)
    # another machine type's last-bit variants of the same output (see tests/golden/digests.py)
    alternates = golden.get("alternates", {})
    changed = sorted(k for k in expected if now[k] != expected[k] and now[k] not in alternates.get(k, []))
    assert not changed, f"outputs changed: {changed}"
