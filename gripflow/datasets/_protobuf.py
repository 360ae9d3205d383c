"""Building the Foxglove protobuf messages of the episode format."""

from __future__ import annotations

import functools
import math

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.timestamp_pb2 import Timestamp

from gripflow.datasets.camera import CameraModel
from gripflow.datasets.frames import GripperState

CAMERA_FRAME = "base_camera"
WORLD_FRAME = "workspace"
GRIPPER_FRAME = "gripper"

#: The protobuf classes by schema name, for registering and for reading back.
CLASSES = {cls.DESCRIPTOR.full_name: cls for cls in (CompressedImage, RawImage, CameraCalibration, FrameTransform,
                                                    ImageAnnotations)}
IMAGE_CLASSES = (CompressedImage.DESCRIPTOR.full_name, RawImage.DESCRIPTOR.full_name)


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)


def image_message(t_ns: int, fmt: str, data: bytes, frame_id: str = CAMERA_FRAME) -> CompressedImage:
    return CompressedImage(timestamp=_stamp(t_ns), frame_id=frame_id, data=data, format=fmt)


def raw_image_message(t_ns: int, image, frame_id: str) -> RawImage:
    """A ``foxglove.RawImage`` of an :class:`~gripflow.datasets.frames.Image` of format ``"raw"``."""
    return RawImage(timestamp=_stamp(t_ns), frame_id=frame_id, width=image.width_px, height=image.height_px,
                    encoding=image.encoding, step=2 * image.width_px, data=image.data)


def calibration_message(t_ns: int, cam: CameraModel, frame_id: str = CAMERA_FRAME) -> CameraCalibration:
    k = cam.K
    p = np.hstack([k, np.zeros((3, 1))])
    return CameraCalibration(timestamp=_stamp(t_ns), frame_id=frame_id, width=cam.width_px, height=cam.height_px,
                             distortion_model="plumb_bob", D=list(cam.distortion), K=k.ravel().tolist(),
                             R=np.eye(3).ravel().tolist(), P=p.ravel().tolist())


def gripper_transform(t_ns: int, g: GripperState) -> FrameTransform:
    msg = FrameTransform(timestamp=_stamp(t_ns), parent_frame_id=WORLD_FRAME, child_frame_id=GRIPPER_FRAME)
    msg.translation.x, msg.translation.y, msg.translation.z = g.x_m, g.y_m, g.z_m
    half = g.theta_rad / 2
    msg.rotation.x, msg.rotation.y, msg.rotation.z, msg.rotation.w = 0.0, 0.0, math.sin(half), math.cos(half)
    return msg


@functools.lru_cache(maxsize=16)
def _order_colours(n: int) -> tuple[Color, ...]:
    """Teal (first) to gold (last), as GraphDLO draws node order."""
    t = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(n)
    return tuple(Color(r=0.95 * s, g=0.6 + 0.2 * s, b=0.6 - 0.5 * s, a=1.0) for s in t)


_THICKNESS = {PointsAnnotation.LINE_STRIP: 2.0, PointsAnnotation.POINTS: 6.0}


def annotations_message(t_ns: int, polylines_px: dict[str, np.ndarray]) -> ImageAnnotations:
    """Each named (N, 2) pixel array becomes a line strip plus its points, teal to gold by order."""
    msg = ImageAnnotations()
    for pts in polylines_px.values():
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        colors = _order_colours(len(pts))
        points = [Point2(x=float(u), y=float(v)) for u, v in pts]
        for kind in (PointsAnnotation.LINE_STRIP, PointsAnnotation.POINTS):
            ann = msg.points.add()
            ann.timestamp.CopyFrom(_stamp(t_ns))
            ann.type = kind
            ann.points.extend(points)
            ann.outline_colors.extend(colors)
            ann.thickness = _THICKNESS[kind]
    return msg


# -- the annotations serialised directly (the per-point protobuf objects cost 50 us a frame) -----------
_POINT2 = np.dtype([("tag", "u1"), ("size", "u1"), ("x_tag", "u1"), ("x", "<f8"), ("y_tag", "u1"), ("y", "<f8")])


def _varint(n: int) -> bytes:
    out = bytearray()
    while n > 0x7F:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _length_field(tag: int, payload: bytes) -> bytes:
    return bytes([tag]) + _varint(len(payload)) + payload


@functools.lru_cache(maxsize=32)
def _annotation_tail(n: int, kind: int) -> bytes:
    """A PointsAnnotation's fields after its points (colours by order, thickness), as protobuf writes them."""
    return PointsAnnotation(outline_colors=_order_colours(n), thickness=_THICKNESS[kind]).SerializeToString()


def annotations_bytes(t_ns: int, polylines_px: dict[str, np.ndarray]) -> bytes:
    """The wire bytes of :func:`annotations_message`, written directly.

    They parse to the same message; they are the very bytes protobuf writes, except that a
    coordinate exactly 0.0 is written rather than left out (both are valid protobuf).
    """
    seconds, nanos = divmod(int(t_ns), 1_000_000_000)
    stamp = _length_field(0x0A, (b"\x08" + _varint(seconds) if seconds else b"") +
                          (b"\x10" + _varint(nanos) if nanos else b""))
    out = []
    for pts in polylines_px.values():
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        rec = np.empty(len(pts), _POINT2)
        rec["tag"], rec["size"], rec["x_tag"], rec["y_tag"] = 0x1A, 18, 0x09, 0x11
        rec["x"], rec["y"] = pts[:, 0], pts[:, 1]
        points = rec.tobytes()
        for kind in (PointsAnnotation.LINE_STRIP, PointsAnnotation.POINTS):
            out.append(_length_field(0x12, stamp + b"\x10" + _varint(kind) + points + _annotation_tail(len(pts), kind)))
    return b"".join(out)
