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
rng = np.random.default_rng(0)
imgs = [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) for _ in range(3)]


def frame_work(img):  # full-frame OpenCV temporaries, as rendering and scoring a frame make
    b, g, r = cv2.split(img)
    warm = cv2.subtract(r, b, dtype=cv2.CV_16S)
    score = cv2.scaleAdd(warm, 3.0, cv2.max(cv2.max(b, g), r).astype(np.int16))
    return cv2.compare(score, 200, cv2.CMP_GE)


for i in range(10):  # warm up
    frame_work(imgs[i % 3])
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for i in range(60):
    frame_work(imgs[i % 3])
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_tuned_allocator_stops_page_faults_on_per_frame_buffers():
    def faults(mode):
        out = subprocess.run([sys.executable, "-c", _LOOP, mode], capture_output=True, text=True, check=True)
        return int(out.stdout)

    default, tuned = faults("default"), faults("tuned")
    assert default > 60 * 100  # hundreds of fresh pages per frame with glibc's defaults
    assert tuned < 0.05 * default, (default, tuned)
