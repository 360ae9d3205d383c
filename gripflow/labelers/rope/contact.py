"""How much of a rope lies against another stretch of itself (a pure function of its nodes).

A rope's mask is the union of its stretches. Where two stretches touch or cross, the mask
merges them and no longer shows how each runs: a single crossing leaves about four rope
widths of the rope in contact (two on each strand), a thick rope folded on itself many
more. :func:`contact_widths` measures that from a centreline, the simulator's truth or a
label, so a dataset's frames can be sorted by how much the mask can show
(``benchmarks/label.py`` reports the yield by it).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from gripflow.labelers.rope.kernels import arc_lengths, resample

__all__ = ["CONTACT_CLASSES", "contact_class", "contact_widths"]

#: Upper bounds (rope widths in contact) of the classes ``contact_class`` sorts frames into.
CONTACT_CLASSES = (("none", 0.5), ("one crossing", 6.0), ("two crossings", 10.0), ("tangled", np.inf))


def contact_widths(nodes_px: np.ndarray, width_px: float, *, reach: float = 1.05, skip: float = 2.5) -> float:
    """The length of the rope that lies against another stretch of it, in rope widths.

    The centreline through ``nodes_px`` is sampled every pixel; a sample is in contact where a
    sample more than ``skip`` widths away along the rope lies within ``reach`` widths of it
    (the two stretches' tubes touch or overlap).

    Parameters
    ----------
    nodes_px : (N, 2) float ndarray
        The rope's nodes in order (u, v), px; N >= 2.
    width_px : float
        The rope's width in the image, px (> 0).
    reach, skip : float
        In rope widths.

    Returns
    -------
    float
        The contact length divided by ``width_px`` (0 for a rope that touches itself nowhere).
    """
    nodes = np.ascontiguousarray(nodes_px, dtype=np.float64)
    if nodes.ndim != 2 or nodes.shape[1] != 2 or len(nodes) < 2:
        raise ValueError(f"nodes_px must be (N, 2) with N >= 2, got shape {nodes.shape}")
    if not np.all(np.isfinite(nodes)):
        raise ValueError("nodes_px has NaN or infinite nodes: a flagged label has no centreline to measure")
    if not (np.isfinite(width_px) and width_px > 0):
        raise ValueError(f"width_px must be positive, got {width_px}")
    length = float(arc_lengths(nodes)[-1])
    n = max(2, int(np.ceil(length)) + 1)
    pts = resample(nodes, n)
    step = length / (n - 1)
    pairs = cKDTree(pts).query_pairs(reach * width_px, output_type="ndarray")
    if len(pairs) == 0:
        return 0.0
    far = np.abs(pairs[:, 0] - pairs[:, 1]) * step > skip * width_px
    touching = np.unique(pairs[far].ravel())
    return float(len(touching) * step / width_px)


def contact_class(widths: float) -> str:
    """The class of :data:`CONTACT_CLASSES` an amount of contact falls in.

    The names say what such an amount usually is: a crossing at an angle θ puts about
    ``4.2 / sin θ`` widths in contact, so one at a shallow angle counts as more.

    Parameters
    ----------
    widths : float
        Rope widths in contact (:func:`contact_widths`), >= 0.

    Returns
    -------
    str
        "none", "one crossing", "two crossings" or "tangled".
    """
    if not widths >= 0:
        raise ValueError(f"widths must be a number of rope widths >= 0, got {widths}")
    for name, upper in CONTACT_CLASSES:
        if widths < upper:
            return name
    return CONTACT_CLASSES[-1][0]
