"""Frame workers keep their freed frame buffers instead of page-faulting them in every frame."""

import subprocess
import sys

import pytest

_LOOP = """
import resource, sys
import cv2
import numpy as np
if sys.argv[1] == "tuned":
    from gripflow.runtime import tune_allocator
    assert tune_allocator()
from gripflow.labelers.rope import RopeParams, segment
rng = np.random.default_rng(0)
imgs = []
for k in range(3):
    img = rng.integers(30, 60, (480, 640, 3), dtype=np.uint8)
    pts = np.array([[100, 100 + 20 * k], [500, 300], [300, 400]], np.int32)
    cv2.polylines(img, [pts], False, (150, 190, 215), 12, cv2.LINE_AA)
    imgs.append(img)
params = RopeParams(min_ropeness=200)
for i in range(10):  # warm up
    segment(imgs[i % 3], params)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for i in range(60):
    segment(imgs[i % 3], params)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_tuned_allocator_stops_page_faults_while_segmenting_frames():
    def faults(mode):
        out = subprocess.run([sys.executable, "-c", _LOOP, mode], capture_output=True, text=True, check=True)
        return int(out.stdout)

    default, tuned = faults("default"), faults("tuned")
    assert default > 60 * 100  # hundreds of fresh pages per frame with glibc's defaults
    assert tuned < 0.05 * default, (default, tuned)
