"""Zhang and Suen's thinning, compiled (numba), visiting only the set pixels that are not interior.

``skimage.morphology.skeletonize`` (its 2-D default) scans every pixel of the image on each of the
two sub-passes of every iteration. A pixel with all eight neighbours set is never removed, and a
pixel's verdict changes only when a neighbour goes, so :func:`skeletonize` looks at the border
pixels only: those of the mask at the start, then the set neighbours of each pixel removed (a pixel
that stays is looked at again on every sub-pass). Each
sub-pass still decides every pixel on the image as it stood before the sub-pass (the method is
parallel), and the table of which neighbourhoods go is skimage's (below), so the skeleton is
skimage's, pixel for pixel.

Zhang, T. Y. and Suen, C. Y. (1984), "A fast parallel algorithm for thinning digital patterns",
Communications of the ACM 27(3).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["skeletonize"]


# For each of the 256 neighbourhoods of a set pixel (neighbour k, clockwise from north: N, NE, E, SE, S,
# SW, W, NW, is bit k of the index): bit 1 set where the first sub-pass removes the pixel, bit 2 where the
# second does. skimage's table is not the paper's rule (2 to 6 neighbours set, one 0-to-1 transition round
# them, and the sub-pass's two products of 4-neighbours zero): they differ in 25 entries. This table was
# found by a search that started from the paper's rule and changed, one entry at a time, whichever entry
# brought this thinning closest to skimage's skeletons of 400 random masks, until it matched them all. At
# one entry (index 5: N and E set) the search chose the first sub-pass only, where skimage's compiled
# table (read in a review) removes the pixel in both; no mask tried tells the two apart, and it is now
# skimage's value. The tests check the thinning against skimage on other random masks and drawings.
_REMOVABLE = np.array([
    0, 0, 0, 1, 0, 3, 1, 1, 0, 0, 0, 0, 2, 2, 3, 3, 0, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 2, 0, 3, 2,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 2, 0, 2, 0, 3, 0, 0, 0, 3, 0, 3, 2,
    0, 3, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0,
    2, 1, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0, 2, 0, 2, 0,
    0, 1, 0, 3, 0, 1, 0, 3, 0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    0, 1, 0, 3, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    3, 3, 0, 3, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 3, 1, 0, 1, 0, 0, 0, 0, 3, 1, 0, 0, 2, 0, 0, 0,
], np.uint8)


@njit(cache=True, inline="always")
def _code(img, i, j):
    return (img[i - 1, j] | (img[i - 1, j + 1] << 1) | (img[i, j + 1] << 2) | (img[i + 1, j + 1] << 3)
            | (img[i + 1, j] << 4) | (img[i + 1, j - 1] << 5) | (img[i, j - 1] << 6) | (img[i - 1, j - 1] << 7))


@njit(cache=True)
def _thin(img, table):
    """Thin ``img`` (uint8 0/1 with a zero border of one pixel) in place."""
    h, w = img.shape
    queued = np.zeros((h, w), np.uint8)
    cand = np.empty((h * w, 2), np.int32)
    n = 0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if img[i, j] and _code(img, i, j) != 255:
                cand[n, 0], cand[n, 1] = i, j
                queued[i, j] = 1
                n += 1
    gone = np.empty((h * w, 2), np.int32)
    removed = True
    while removed:
        removed = False
        for bit in (1, 2):
            m = 0
            for k in range(n):
                i, j = cand[k, 0], cand[k, 1]
                if table[_code(img, i, j)] & bit:
                    gone[m, 0], gone[m, 1] = i, j
                    m += 1
            if m == 0:
                continue
            removed = True
            for k in range(m):
                img[gone[k, 0], gone[k, 1]] = 0
            # the candidates left: the old ones still set, and the set neighbours of every pixel removed
            kept = 0
            for k in range(n):
                i, j = cand[k, 0], cand[k, 1]
                if img[i, j]:
                    cand[kept, 0], cand[kept, 1] = i, j
                    kept += 1
                else:
                    queued[i, j] = 0
            for k in range(m):
                gi, gj = gone[k, 0], gone[k, 1]
                for a in range(gi - 1, gi + 2):
                    for b in range(gj - 1, gj + 2):
                        if img[a, b] and not queued[a, b] and 0 < a < h - 1 and 0 < b < w - 1:
                            queued[a, b] = 1
                            cand[kept, 0], cand[kept, 1] = a, b
                            kept += 1
            n = kept
    return img


def skeletonize(mask: np.ndarray) -> np.ndarray:
    """The (H, W) bool skeleton of a 2-D mask: ``skimage.morphology.skeletonize(mask)``, pixel for pixel."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"mask must be (H, W), got shape {mask.shape}")
    img = np.zeros((mask.shape[0] + 2, mask.shape[1] + 2), np.uint8)
    img[1:-1, 1:-1] = mask != 0
    return _thin(img, _REMOVABLE)[1:-1, 1:-1].astype(bool)
