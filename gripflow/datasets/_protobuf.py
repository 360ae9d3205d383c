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
from google.protobuf.timestamp_pb2 import Timestamp

from gripflow.datasets.camera import CameraModel
from gripflow.datasets.frames import GripperState

CAMERA_FRAME = "base_camera"
WORLD_FRAME = "workspace"
GRIPPER_FRAME = "gripper"

#: The protobuf classes by schema name, for registering and for reading back.
CLASSES = {cls.DESCRIPTOR.full_name: cls for cls in (CompressedImage, CameraCalibration, FrameTransform, ImageAnnotations)}


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)


def image_message(t_ns: int, fmt: str, data: bytes) -> CompressedImage:
    return CompressedImage(timestamp=_stamp(t_ns), frame_id=CAMERA_FRAME, data=data, format=fmt)


def calibration_message(t_ns: int, cam: CameraModel) -> CameraCalibration:
    k = cam.K
    p = np.hstack([k, np.zeros((3, 1))])
    return CameraCalibration(timestamp=_stamp(t_ns), frame_id=CAMERA_FRAME, width=cam.width_px, height=cam.height_px,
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
            ann.thickness = 2.0 if kind == PointsAnnotation.LINE_STRIP else 6.0
    return msg
