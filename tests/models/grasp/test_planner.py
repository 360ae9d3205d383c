"""The depth-image antipodal sampler and the cross-entropy planner, on a rendered scene of two boxes."""

from __future__ import annotations

import numpy as np
import pytest

from gripflow.collectors.run import collect
from gripflow.datasets import load_card, open_episode
from gripflow.models.grasp.planner import antipodal_candidates, plan_grasp


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan")
    card = load_card("grasp-primitives", overrides={"grasp_objects.shapes": ["box"], "grasp_objects.per_scene": [2, 2],
                                                    "grasps.depth_noise_mm": 0.0})
    collect(card, out, episodes=1, seed=4)
    with open_episode(out / "episodes" / "episode_000000.mcap") as ep:
        frame = next(iter(ep.frames()))
        return ep.header.cameras["depth"], dict(frame.sim), frame.images["depth"].decode() / 1000.0


def test_candidates_are_antipodal_pairs_across_the_objects(scene):
    cam, sim, depth = scene
    cands = antipodal_candidates(depth, cam, np.random.default_rng(0), 60)
    assert len(cands) >= 30
    plate = np.nanmax(depth)
    over = []
    for g in cands:
        centre, axis, width = g.in_world(cam)
        assert abs(axis[2]) < 1e-9 and 0.002 < width < 0.05
        v, u = int(round(g.v_px)), int(round(g.u_px))
        over.append(depth[v, u] < plate - 0.003)
        assert g.depth_m <= plate - 0.002  # the jaws stop above the plate
    # the centres lie over an object (a pair may span both boxes where they stand side by side)
    assert np.mean(over) > 0.9
    near = [np.min(np.linalg.norm(sim["objects/pose_m"][:, :2] - g.in_world(cam)[0][:2], axis=1)) for g in cands]
    assert np.median(near) < 0.02  # about the boxes' centres, which are 1.5-3.5 cm wide


def test_the_cross_entropy_method_finds_the_best_scored_region(scene):
    cam, sim, depth = scene
    target = cam.project(sim["objects/pose_m"][1, :3][None])[0]

    def score(_, grasps):  # a transparent quality: the nearer the second box's centre, the better
        return np.array([np.exp(-np.hypot(g.u_px - target[0], g.v_px - target[1]) / 10.0) for g in grasps])

    rng = np.random.default_rng(1)
    best = plan_grasp(None, depth, cam, rng, samples=40, elite=8, iterations=3, score=score)
    pool = antipodal_candidates(depth, cam, np.random.default_rng(1), 160)
    assert best is not None and best.quality == pytest.approx(score(None, [best])[0])
    # it ends at least as good as the best of a single random round of the same size, and near the target
    single = max(score(None, pool[:40]))
    assert best.quality >= single
    assert np.hypot(best.u_px - target[0], best.v_px - target[1]) < 12
    assert plan_grasp(None, np.full_like(depth, 0.7), cam, rng, score=score) is None  # a bare plate: no grasp


def test_candidates_keep_within_the_given_jaw_width(scene):
    # the planner is given the labeller's widest grasp (the GQ-CNN has seen none wider): no candidate may exceed
    # it in metres at its own depth, where the full opening admits wider ones on the same image
    cam, _, depth = scene
    wide = [g.in_world(cam)[2] for g in antipodal_candidates(depth, cam, np.random.default_rng(2), 80)]
    narrow = [g.in_world(cam)[2] for g in antipodal_candidates(depth, cam, np.random.default_rng(2), 80,
                                                                max_width_m=0.02)]
    assert max(wide) > 0.02 and len(narrow) >= 20
    assert max(narrow) <= 0.02


def test_a_refit_draws_past_densities_too_small_to_draw():
    # far from every elite a candidate's density underflows against the others' (seen on a held-out scene):
    # its probability rounds to 0, and it must not count towards the draw
    from gripflow.models.grasp.planner import _draw_by_density

    rng = np.random.default_rng(0)
    density = np.array([1.0, 5e-324, 0.0, 2.0, 1e-320])
    with pytest.raises(ValueError):  # what numpy does when asked for as many as are positive
        rng.choice(5, size=4, replace=False, p=density / density.sum())
    pick = _draw_by_density(rng, density, 4)
    assert sorted(pick.tolist()) == [0, 3, 4]  # 5e-324 / 3 rounds to 0; 1e-320 / 3 does not
    assert _draw_by_density(rng, np.zeros(3), 2) is None
    assert len(_draw_by_density(rng, np.ones(10), 4)) == 4
