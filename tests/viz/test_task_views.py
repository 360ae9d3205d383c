"""`gripflow view` of RL and moving-object episodes and datasets: the reward's terms as series, the true, observed
and predicted paths and the chosen grasps, read back with rerun-sdk's own reader."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from gripflow.cli import main  # noqa: E402
from gripflow.collectors.run import collect  # noqa: E402
from gripflow.datasets import load_card, open_episode  # noqa: E402


def _rows(rrd) -> Counter:
    from rerun.chunk import RrdReader

    rows = Counter()
    for c in RrdReader(str(rrd)).stream().to_chunks():
        if not c.is_static:
            rows[c.entity_path] += c.num_rows
    return rows


@pytest.fixture(scope="module")
def moving(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("moving-view")
    card = load_card("moving-primitives", overrides={"motion.controller": "dynamic", "motion.duration_s": 3.0,
                                                     "motion.paths": ["circular"]})
    collect(card, tmp / "raw", episodes=1, seed=2)
    assert main(["label", str(tmp / "raw"), "--out", str(tmp / "ds"), "--workers", "1", "--quiet"]) == 0
    return tmp


def test_a_moving_episode_shows_its_paths_prediction_and_grasp(moving, tmp_path):
    from gripflow.viz.rerun_view import view

    ep = sorted((moving / "raw" / "episodes").glob("*.mcap"))[0]
    n = len(open_episode(ep))
    view(ep, save=str(tmp_path / "raw.rrd"))
    rows = _rows(tmp_path / "raw.rrd")
    for entity in ("/world/object", "/world/observed", "/world/predicted", "/object/observation_error_mm",
                   "/object/prediction_error_mm", "/object/carried"):
        assert rows[entity] == n, entity
    with open_episode(ep) as e:
        frames = list(e)
    # the controller chose a grasp on most frames, and lifted the object off its carrier
    chosen = np.array([np.isfinite(f.sim["moving/grasp"]).all() for f in frames])
    assert chosen.mean() > 0.5 and rows["/world/grasp"] == n
    assert frames[-1].sim["moving/success"][0] == 1.0 and frames[-1].sim["moving/carried"][0] == 0.0
    predicted = np.array([f.sim["moving/predicted"] for f in frames])
    assert np.isfinite(predicted).all()


def test_a_moving_dataset_shows_the_same(moving, tmp_path):
    from gripflow.viz.rerun_view import view

    view(moving / "ds", episode=0, save=str(tmp_path / "ds.rrd"))
    rows = _rows(tmp_path / "ds.rrd")
    assert rows["/world/object"] == rows["/world/observed"] == rows["/object/prediction_error_mm"] > 50


def test_an_rl_episode_and_dataset_show_the_reward_by_term(tmp_path):
    from gripflow.datasets.rl.schema import TERM_NAMES
    from gripflow.viz.rerun_view import view

    collect(load_card("rl-grasp-primitives", overrides={"rl.max_steps": 20}), tmp_path / "raw", episodes=1, seed=3)
    ep = sorted((tmp_path / "raw" / "episodes").glob("*.mcap"))[0]
    n = len(open_episode(ep))
    view(ep, save=str(tmp_path / "raw.rrd"))
    rows = _rows(tmp_path / "raw.rrd")
    for entity in [f"/reward/{k}" for k in TERM_NAMES] + ["/reward/total", "/reward/return", "/jaws/z_m",
                                                          "/world/objects_seen"]:
        assert rows[entity] == n, entity
    assert main(["label", str(tmp_path / "raw"), "--out", str(tmp_path / "ds"), "--workers", "1", "--quiet"]) == 0
    view(tmp_path / "ds", episode=0, save=str(tmp_path / "ds.rrd"))
    assert _rows(tmp_path / "ds.rrd")["/reward/return"] == n
