"""The robust label's repeatability: a coin where the metric's draws straddle the threshold, sure where they do not."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.labelers.grasp.label_noise import label_draws, label_noise
from gripflow.labelers.grasp.mesh import box_mesh
from gripflow.labelers.grasp.robust import GraspNoise
from gripflow.labelers.grasp.sampling import Gripper, close_jaws


def test_the_measures_of_known_coins():
    sure = np.array([[0.003] * 4, [0.001] * 4])           # always positive, always negative
    n = label_noise(sure, samples=25)
    assert (n.self_agreement, n.accuracy_ceiling, n.positive_share, n.expected_positive_share) == (1.0, 1.0, 0.5, 0.5)
    coin = np.array([[0.003, 0.001] * 50])                # positive in half the labellings
    n = label_noise(coin, samples=25)
    # two labellings agree half the time (estimated without bias: 1 - 2K/(K-1) p(1-p), K = 100 groups)
    assert n.self_agreement == pytest.approx(0.5 - 0.5 / 99) and n.accuracy_ceiling == 0.5 and n.positive_share == 0.5
    assert n.expected_positive_share == 0.0               # its mean, 0.002, does not pass "> 0.002"
    tilted = np.array([[0.003, 0.003, 0.003, 0.001]])      # p = 3/4 from 4 groups
    n = label_noise(tilted, samples=25)
    assert n.self_agreement == pytest.approx(1 - 8 / 3 * 0.75 * 0.25) and n.accuracy_ceiling == 0.75
    with pytest.raises(ValueError, match="groups"):
        label_noise(np.zeros((3, 1)), samples=25)


def test_more_draws_make_the_label_repeat_itself():
    """A grasp near a face's edge straddles the threshold: its label flips between labellings of 5 draws,
    far less often between labellings of 100, and never without noise."""
    box = box_mesh((0.03, 0.03, 0.03)).transformed(np.eye(3), [0, 0, 0.015])
    com = box.centre_of_mass()
    gripper = Gripper()
    grasps = [close_jaws(box, [0, y, 0.015], [1, 0, 0]) for y in (0.0, 0.006, 0.010, 0.0135)]
    draws = {s: np.stack([label_draws(box, g, gripper, np.random.default_rng(k), com_m=com,
                                      noise=GraspNoise(samples=s), groups=24) for k, g in enumerate(grasps)])
             for s in (5, 100)}
    # the threshold where these grasps' qualities lie, so that the labels are in doubt
    t = float(np.median(draws[100]))
    few, many = (label_noise(draws[s], samples=s, threshold=t) for s in (5, 100))
    assert few.self_agreement < many.self_agreement - 0.1, (few, many)
    assert few.accuracy_ceiling < many.accuracy_ceiling
    exact = np.stack([label_draws(box, g, gripper, np.random.default_rng(0), com_m=com, groups=3,
                                  noise=GraspNoise(grasp_sigma_m=0, object_sigma_m=0, mu_sigma=0)) for g in grasps])
    assert label_noise(exact, samples=25, threshold=t).self_agreement == 1.0
    with pytest.raises(ValueError, match="2 groups"):
        label_draws(box, grasps[0], gripper, np.random.default_rng(0), com_m=com, groups=1)
