"""An episode labelled in order, each streak of flagged frames read again backwards from the frame after it.

The episode is simulated (rope-thin, as `benchmarks/label.py` collects it), so every label has its truth.
"""

import numpy as np
import pytest

from gripflow.collectors.run import collect
from gripflow.datasets import load_card, read_episode
from gripflow.labelers.calibration.calibrate import calibrate_directory
from gripflow.labelers.rope.nodes import RopeParams, label_frame
from gripflow.labelers.rope.sequence import REREAD_REASONS, SequenceLabeller


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    base = tmp_path_factory.mktemp("sequence")
    collect(load_card("calibration"), base / "calib", episodes=1, seed=11)
    card = load_card("rope-thin")
    collect(card, base / "rope", episodes=3, seed=0)
    frames = list(read_episode(sorted((base / "rope" / "episodes").glob("*.mcap"))[2]))
    images = [f.image.decode() for f in frames]
    truth = [f.sim["rope/nodes_px"] for f in frames]
    params, calib = RopeParams.from_card(card), calibrate_directory(base / "calib")
    forward, prev = [], None  # the plain reading: each frame with the previous frame's label
    for image in images:
        prev = label_frame(image, params, prev=prev, calibration=calib)
        forward.append(prev)
    return params, calib, images, truth, forward, _labels(SequenceLabeller(params, calib), images)


def _labels(seq: SequenceLabeller, images) -> list:
    out = {}
    for image in images:
        for k, label, _ in seq.push(image):
            out[k] = label  # the last heard for a frame is its label
    return [out[k] for k in range(len(images))]


def test_streaks_are_read_again_backwards_and_nothing_else_changes(episode):
    params, calib, images, truth, forward, final = episode
    rescued = [k for k in range(len(images)) if final[k].ok and not forward[k].ok]
    assert len(rescued) >= 10
    for k in range(len(images)):
        if k in rescued:
            # a frame flagged for a crossing, read again from the passing frame right after it
            assert forward[k].reason.startswith(REREAD_REASONS), forward[k].reason
            assert final[k + 1].ok
        else:
            assert final[k].reason == forward[k].reason
            np.testing.assert_array_equal(final[k].nodes_px, forward[k].nodes_px)
    err = [np.linalg.norm(final[k].nodes_px - truth[k], axis=1).mean() for k in rescued]
    assert np.mean(err) < 1.5 and max(err) < 3.0
    # without the streaks' images kept, the labels are the plain forward ones
    plain = _labels(SequenceLabeller(params, calib, max_streak=0), images)
    assert [x.reason for x in plain] == [x.reason for x in forward]


def test_an_unreadable_frame_ends_the_walk_back(episode):
    params, calib, images, _, forward, final = episode
    rescued = [k for k in range(len(images)) if final[k].ok and not forward[k].ok]
    k = next(k for k in rescued if k - 1 in rescued)  # a frame read again, and the one before it
    seq, out = SequenceLabeller(params, calib), {}
    for j, image in enumerate(images):  # frame k's image is lost: it comes flagged, with no image to read again
        updates = seq.push(None, "unreadable image (test)") if j == k else seq.push(image)
        out.update({i: label for i, label, _ in updates})
    assert out[k].reason == "unreadable image (test)" and not out[k - 1].ok
    assert [out[j].reason for j in range(k + 1, len(images))] == [final[j].reason for j in range(k + 1, len(images))]


def test_an_image_label_frame_refuses_is_flagged_and_the_frames_go_on(episode):
    params, calib, images, _, forward, _ = episode
    seq = SequenceLabeller(params, calib)
    seq.push(images[0])
    (k, label, _), = seq.push(images[1].astype(np.float32))  # not uint8: label_frame refuses it
    assert k == 1 and not label.ok and label.reason.startswith("unreadable image (")
    assert seq.push(images[2])[0][0] == 2
