"""Process set-up for per-frame work (collection and labelling workers, benchmarks).

Each frame allocates and frees a dozen buffers of a few hundred kB (images, masks,
scores). glibc serves blocks that large with fresh pages from the kernel and hands
them back when freed (its M_MMAP_THRESHOLD and M_TRIM_THRESHOLD), so every frame
page-faults its buffers in again. On the 2-core development VM that made
OpenCV's segmentation of a frame take 2.8 ms instead of 0.84 ms, and collection
about 15 % slower. :func:`frame_worker` keeps
freed memory in the process instead.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["frame_worker", "numba_cached", "tune_allocator"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's largest allowed: every frame buffer then comes from the heap
TRIM_THRESHOLD_BYTES = 256 << 20  # freed heap kept for the next frames, up to this much


def tune_allocator() -> bool:
    """Keep freed frame buffers in this process (glibc only); True when applied.

    Raises the mmap threshold so that large blocks come from the heap and the trim
    threshold so that the heap is not handed back after each frame. Costs at most
    ``TRIM_THRESHOLD_BYTES`` of idle memory per process; a no-op elsewhere.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) & bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))


def frame_worker() -> None:
    """Set this process up for frame-by-frame work on one core: OpenCV on one thread, freed buffers kept."""
    import cv2

    cv2.setNumThreads(1)  # one episode is one core's work; workers side by side would oversubscribe
    tune_allocator()


def numba_cached(modules) -> bool:
    """Whether numba's cache beside each of ``modules`` holds all their compiled kernels (then loading is quick).

    Kernels marked ``inline="always"`` are compiled into their callers and have no cache entry.
    """
    from pathlib import Path

    from numba.core.registry import CPUDispatcher

    for module in modules:
        cache = Path(module.__file__).parent / "__pycache__"
        stem = module.__name__.rsplit(".", 1)[-1]
        for name, obj in vars(module).items():
            if not isinstance(obj, CPUDispatcher) or obj.targetoptions.get("inline") == "always":
                continue
            if not any(cache.glob(f"{stem}.{name}-*.nbi")):
                return False
    return True
