"""Drawing the rope: its chain of capsules, the taped tip in tape colour, an outline darker than its lit core."""

from __future__ import annotations

import numpy as np

from gripflow.collectors import raster_kernels
from gripflow.collectors.imaging import TILE_H, TILE_W, Renderer

__all__ = ["ROPE_COLOURS", "RopePainter", "rope_points_m"]

SHADE = 0.72  # the rope's outline is this much darker than its lit core
CORE_SHARE = 0.55  # the lit core's share of the rope's width
ROPE_COLOURS = ("rope", "tape")  # the names of its colours in the episode's Appearance


def rope_points_m(centreline_m: np.ndarray, tape_length_m: float) -> tuple[np.ndarray, int]:
    """The points the rope is drawn through and how many of them the tape spans.

    The centreline gets a vertex exactly where the tape ends. Its ends stay where the
    capsules end: :meth:`RopePainter.draw_px` pulls them in by the drawn cap's reach.

    Parameters
    ----------
    centreline_m : (M, 3) array
        Joint positions from the taped tip to the other end.

    Returns
    -------
    points_m : (M + 1, 3) ndarray
    tape : int
        The first ``tape`` points carry the tape.
    """
    pts = np.asarray(centreline_m, dtype=np.float64)  # a 1 cm link bends by well under 0.1 px in the lens
    seg = np.linalg.norm(pts[1:] - pts[:-1], axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    cut = int(np.searchsorted(arc, tape_length_m))
    k = min(max(cut, 1), len(pts) - 1)  # the tape ends inside segment k-1 → k
    f = (tape_length_m - arc[k - 1]) / seg[k - 1] if seg[k - 1] > 0 else 0.0
    end = pts[k - 1] + (pts[k] - pts[k - 1]) * min(max(f, 0.0), 1.0)
    return np.concatenate([pts[:cut], end[None], pts[cut:]]), cut + 1


class RopePainter:
    """Draws one episode's rope with a :class:`~gripflow.collectors.imaging.Renderer`."""

    def __init__(self, renderer: Renderer):
        self.renderer = renderer
        look = renderer.look.colours_bgr
        rope, tape = (np.asarray(look[c], np.float64) for c in ROPE_COLOURS)
        self._colours = (np.floor(rope * SHADE), rope, np.floor(tape * SHADE), tape)  # outline, core, each

    def draw(self, img: np.ndarray, centreline_m: np.ndarray, radius_m: float, tape_length_m: float) -> None:
        """Draw the rope as its chain of capsules, the first ``tape_length_m`` in tape colour.

        Parameters
        ----------
        centreline_m : (M, 3) array
            Joint positions from the taped tip to the other end.
        """
        pts, tape = rope_points_m(centreline_m, tape_length_m)
        r = self.renderer
        self.draw_px(img, r.camera.project(pts), 2.0 * radius_m * r.px_per_m(pts[:, :2]), tape)

    def draw_px(self, img: np.ndarray, px: np.ndarray, width_px: np.ndarray, tape: int) -> None:
        """Draw the rope through projected points (K, 2) with local widths (K,) in px, the tape over the first ``tape``.

        ``px`` runs from the rope's true ends (where its capsules end). Each pixel's coverage comes
        from its exact distance to the chain of capsules (:mod:`~gripflow.collectors.raster_kernels`),
        so the drawn rope's half-contrast edge lies on the simulated rope's outline, ends included.
        """
        raster_kernels.draw_rope(img, np.asarray(px, np.float64), np.asarray(width_px, np.float64), int(tape),
                                 *self._colours, CORE_SHARE, self.renderer.marks, TILE_H, TILE_W)
