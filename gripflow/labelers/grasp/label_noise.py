"""How far a robust Ferrari–Canny *label* repeats itself: the Monte Carlo noise of its few draws.

The robust metric is a mean over ``noise.samples`` random draws (Dex-Net 2.0: 25). Its label,
``robust > 0.002``, is a coin flip wherever that mean's spread over draws straddles the
threshold. Then no predictor, however good, can match the labels better than the coin allows.

:func:`label_draws` scores one grasp ``groups`` times, each with ``noise.samples`` fresh draws;
:func:`label_noise` turns those scores into the label's repeatability over many grasps:

- ``positive_p``: per grasp, the chance that one labelling is positive (the share of the groups);
- ``self_agreement``: the chance that two independent labellings of a grasp agree,
  ``p² + (1 − p)²``, averaged (estimated without bias from K groups: ``1 − 2K/(K − 1)·p̂(1 − p̂)``);
- ``accuracy_ceiling``: the best accuracy that any predictor of the labels can expect, even one
  that knows each grasp's exact mesh and pose, ``max(p, 1 − p)`` averaged (it predicts the likelier
  label; from K groups this runs slightly high, the safe side for a ceiling);
- ``expected_positive_share``: the share of grasps whose mean over all ``groups × samples`` draws
  (the metric's expectation, nearly) passes the threshold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripflow.datasets.grasp.dexnet import POSITIVE_THRESHOLD
from gripflow.labelers.grasp.mesh import Mesh
from gripflow.labelers.grasp.robust import GraspNoise, robust_ferrari_canny
from gripflow.labelers.grasp.sampling import Grasp, Gripper

__all__ = ["LabelNoise", "label_draws", "label_noise"]


@dataclass(frozen=True)
class LabelNoise:
    """The repeatability of robust labels over a set of grasps (see the module's docstring)."""

    grasps: int
    samples: int                    # draws per labelling
    groups: int                     # labellings per grasp
    positive_share: float           # mean of positive_p: what one labelling gives
    expected_positive_share: float  # at groups × samples draws
    self_agreement: float
    accuracy_ceiling: float
    majority_accuracy: float        # of one labelling's majority label


def label_draws(mesh: Mesh, grasp: Grasp, gripper: Gripper, rng: np.random.Generator, *, com_m: np.ndarray,
                noise: GraspNoise = GraspNoise(), groups: int = 64) -> np.ndarray:
    """(groups,) robust Ferrari–Canny of ``grasp``, each from ``noise.samples`` independent draws."""
    if groups < 2:
        raise ValueError(f"label_draws needs at least 2 groups to measure a spread, got {groups}")
    return np.array([robust_ferrari_canny(mesh, grasp, gripper, rng, com_m=com_m, noise=noise)
                     for _ in range(groups)])


def label_noise(draws: np.ndarray, *, samples: int, threshold: float = POSITIVE_THRESHOLD) -> LabelNoise:
    """The label's repeatability from ``draws`` (G grasps, K groups): :func:`label_draws` stacked."""
    draws = np.asarray(draws, dtype=np.float64)
    if draws.ndim != 2 or draws.shape[0] < 1 or draws.shape[1] < 2:
        raise ValueError(f"draws must be (grasps, groups) with 2 or more groups, got shape {draws.shape}")
    p = (draws > threshold).mean(axis=1)
    k = draws.shape[1]
    share = float(p.mean())
    return LabelNoise(grasps=int(draws.shape[0]), samples=int(samples), groups=int(draws.shape[1]),
                      positive_share=share,
                      expected_positive_share=float((draws.mean(axis=1) > threshold).mean()),
                      self_agreement=float((1 - 2 * k / (k - 1) * p * (1 - p)).mean()),
                      accuracy_ceiling=float(np.maximum(p, 1 - p).mean()),
                      majority_accuracy=max(share, 1 - share))
