"""Write-then-read tests of the MCAP episode format, and its failure paths."""

import json

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from mcap.reader import make_reader
from mcap.writer import Writer

from gripflow.datasets import (CameraModel, EpisodeHeader, EpisodeSummary, EpisodeWriter, GripperCommand,
                               GripperState, load_card, open_episode, read_episode)
from gripflow.errors import EpisodeError

PERIOD_NS = 500_000_000


def _header(kind="rope"):
    card = load_card("rope-thin")
    return EpisodeHeader(workcell=kind, card_name="rope-thin", card={"name": "rope-thin"}, seed=7, episode_index=3,
                         fps=2, camera=CameraModel.from_spec(card.camera), versions={"gripflow": "test"})


def _jpeg(value: int) -> bytes:
    img = np.full((48, 64, 3), value, np.uint8)
    return cv2.imencode(".jpg", img)[1].tobytes()


def _write(path, n=5, sim=True):
    with EpisodeWriter(path, _header()) as w:
        for i in range(n):
            g = GripperState(0.01 * i, 0.02, 0.0, 0.1 * i, 0.5)
            c = GripperCommand(0.1, 0.2, 0.0, 0.3, 1.0, i // 2, "grasp")
            truth = {"rope/nodes_m": np.arange(6.0).reshape(3, 2) / 7 + i, "rope/grasped_node": np.int64(i - 1)} if sim else None
            w.write_frame(i * PERIOD_NS, _jpeg(10 * i), gripper=g, command=c, sim=truth,
                          annotations_px={"rope/nodes_px": np.ones((3, 2)) * i} if sim else None)
        w.summary = EpisodeSummary(frames=n, robot_time_s=n * 0.6)
    return path


def test_round_trip_keeps_every_value_exactly(tmp_path):
    path = _write(tmp_path / "ep.mcap")
    frames = list(read_episode(path))
    assert [f.index for f in frames] == list(range(5))
    assert [f.t_ns for f in frames] == [i * PERIOD_NS for i in range(5)]
    f = frames[3]
    assert f.gripper == GripperState(0.03, 0.02, 0.0, 0.1 * 3, 0.5)
    assert f.command == GripperCommand(0.1, 0.2, 0.0, 0.3, 1.0, 1, "grasp")
    np.testing.assert_array_equal(f.sim["rope/nodes_m"], np.arange(6.0).reshape(3, 2) / 7 + 3)
    assert f.sim["rope/grasped_node"].dtype == np.int64 and int(f.sim["rope/grasped_node"]) == 2
    img = f.image.decode()
    assert img.shape == (48, 64, 3) and abs(int(img.mean()) - 30) <= 2


def test_header_and_summary_round_trip(tmp_path):
    path = _write(tmp_path / "ep.mcap")
    with open_episode(path) as ep:
        assert len(ep) == 5
        assert ep.header == _header()
        assert ep.summary == EpisodeSummary(frames=5, robot_time_s=3.0)


def test_real_recording_without_sim_truth(tmp_path):
    path = _write(tmp_path / "real.mcap", sim=False)
    frames = list(read_episode(path))
    assert len(frames) == 5 and all(f.sim == {} for f in frames)


def test_seek_by_time(tmp_path):
    path = _write(tmp_path / "ep.mcap", n=10)
    got = [f.index for f in read_episode(path, start_ns=3 * PERIOD_NS, end_ns=6 * PERIOD_NS)]
    assert got == [3, 4, 5]
    with open_episode(path) as ep:
        assert ep.frame_at(7 * PERIOD_NS + 1).index == 7


def test_foxglove_protobuf_channels_open_without_gripflow(tmp_path):
    path = _write(tmp_path / "ep.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert schemas["/camera/base/image"] == "foxglove.CompressedImage"
        assert schemas["/camera/base/calibration"] == "foxglove.CameraCalibration"
        assert schemas["/tf"] == "foxglove.FrameTransform"
        assert schemas["/sim/annotations"] == "foxglove.ImageAnnotations"
        encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
        assert encodings["/camera/base/image"] == "protobuf" and encodings["/sim/rope"] == "json"
        for _, _, m in reader.iter_messages(topics=["/camera/base/image"]):
            msg = CompressedImage.FromString(m.data)
            assert msg.format == "jpeg" and msg.frame_id == "base_camera"
            break
        for _, _, m in reader.iter_messages(topics=["/tf"]):
            tf = FrameTransform.FromString(m.data)
            assert (tf.parent_frame_id, tf.child_frame_id) == ("workspace", "gripper")
            break
        chunks = [c.compression for c in summary.chunk_indexes]
        assert chunks and set(chunks) == {"zstd"}


def test_failed_recording_leaves_nothing(tmp_path):
    path = tmp_path / "ep.mcap"
    with pytest.raises(RuntimeError):
        with EpisodeWriter(path, _header()) as w:
            w.write_frame(0, _jpeg(1))
            raise RuntimeError("simulator crashed")
    assert list(tmp_path.iterdir()) == []


def test_partial_is_never_taken_for_an_episode(tmp_path):
    path = tmp_path / "ep.mcap"
    w = EpisodeWriter(path, _header())
    w.write_frame(0, _jpeg(1))
    assert not path.exists() and w.partial_path.exists()
    with pytest.raises(EpisodeError, match="unfinished partial"):
        open_episode(w.partial_path)
    w.abort()


def test_torn_file_names_the_file(tmp_path):
    path = _write(tmp_path / "ep.mcap", n=20)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(EpisodeError) as info:
        open_episode(path)
    assert str(path) in str(info.value)


def test_foreign_mcap_is_refused(tmp_path):
    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, 0, json.dumps({"a": 1}).encode(), 0)
        w.finish()
    with pytest.raises(EpisodeError, match="not a gripflow episode"):
        open_episode(path)


def test_not_mcap_at_all(tmp_path):
    path = tmp_path / "notes.mcap"
    path.write_text("hello")
    with pytest.raises(EpisodeError, match=str(path)):
        open_episode(path)


@pytest.mark.parametrize("t_ns", [0, 5, 1_000_000_000, 123_456_789_012_345])
def test_annotations_written_directly_are_the_protobuf_message(t_ns):
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations

    from gripflow.datasets import _protobuf as pb

    rng = np.random.default_rng(t_ns % 1000)
    sets = {"rope/nodes_px": rng.uniform(-5, 650, (17, 2)), "other": rng.uniform(0, 480, (3, 2))}
    assert pb.annotations_bytes(t_ns, sets) == pb.annotations_message(t_ns, sets).SerializeToString()
    sets["other"][1] = 0.0  # protobuf leaves a zero out; written explicitly it parses the same
    assert ImageAnnotations.FromString(pb.annotations_bytes(t_ns, sets)) == pb.annotations_message(t_ns, sets)


def test_other_cameras_round_trip_colour_and_depth(tmp_path):
    from dataclasses import replace

    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

    from gripflow.datasets import Image

    top = CameraModel(64, 48, 50.0, 50.0, 32.0, 24.0, (0.0,) * 5, (0.1, 0.1, 0.4), (np.pi, 0.0, 0.0))
    header = replace(_header(), cameras={"top": top, "depth": replace(top, width_px=8, height_px=6)})
    depth = (np.arange(48, dtype=np.uint16).reshape(6, 8) + 390)
    with EpisodeWriter(tmp_path / "ep.mcap", header) as w:
        for i in range(3):
            w.write_frame(i * PERIOD_NS, _jpeg(10 * i), images={"top": Image("jpeg", _jpeg(99)),
                                                                  "depth": Image.depth(depth + i)})
        w.summary = EpisodeSummary(frames=3)
    with open_episode(tmp_path / "ep.mcap") as ep:
        assert ep.header.cameras == header.cameras and len(ep) == 3
        for i, f in enumerate(ep.frames()):
            assert f.image.data == _jpeg(10 * i) and f.images["top"].data == _jpeg(99)
            np.testing.assert_array_equal(f.images["depth"].decode(), depth + i)
    with open(tmp_path / "ep.mcap", "rb") as fh:  # depth is a plain foxglove.RawImage any viewer opens
        _, channel, msg = next(m for m in make_reader(fh).iter_messages() if m[1].topic == "/camera/depth/image")
        raw = RawImage.FromString(msg.data)
        assert (raw.width, raw.height, raw.encoding, raw.step) == (8, 6, "16UC1", 16)


def test_images_of_a_camera_the_header_does_not_list_are_refused(tmp_path):
    from gripflow.datasets import Image
    from gripflow.errors import OutputError

    with pytest.raises(OutputError, match="does not list"):
        with EpisodeWriter(tmp_path / "ep.mcap", _header()) as w:
            w.write_frame(0, _jpeg(1), images={"top": Image("jpeg", _jpeg(2))})
    assert not list(tmp_path.iterdir())
    with pytest.raises(ValueError, match="uint16"):
        Image.depth(np.zeros((2, 2), np.float32))
