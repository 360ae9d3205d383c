"""Typed records of one episode: its header, its frames and the gripper's state.

These are what :func:`gripflow.datasets.read_episode` yields and what
:class:`gripflow.datasets.EpisodeWriter` takes. A real robot's recording uses
the same records with no ``sim`` truth.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from gripflow.datasets.camera import CameraModel

__all__ = ["BASE_CAMERA", "DEPTH_ENCODING", "EpisodeHeader", "EpisodeSummary", "FORMAT_VERSION", "Frame",
           "GripperCommand", "GripperState", "Image", "META_EPISODE", "META_SUMMARY", "SIM_PREFIX", "TOPIC_CAMERA",
           "TOPIC_COMMAND", "TOPIC_GRIPPER", "TOPIC_IMAGE", "TOPIC_SIM_ANNOTATIONS", "TOPIC_TF", "calibration_topic",
           "camera_of_topic", "image_topic"]

BASE_CAMERA = "base"
DEPTH_ENCODING = "16UC1"  # a depth image: uint16 millimetres along the optical axis, 0 where there is no reading


def image_topic(camera: str) -> str:
    """The topic of a camera's images: ``/camera/<name>/image``."""
    return f"/camera/{camera}/image"


def calibration_topic(camera: str) -> str:
    """The topic of a camera's calibration (once, with its first image): ``/camera/<name>/calibration``."""
    return f"/camera/{camera}/calibration"


def camera_of_topic(topic: str) -> str | None:
    """The camera name of an image topic, or None for any other topic."""
    parts = topic.split("/")
    return parts[2] if len(parts) == 4 and parts[1] == "camera" and parts[3] == "image" and parts[2] else None


#: Topic names of the episode format (see README, "Episode format").
TOPIC_IMAGE = image_topic(BASE_CAMERA)
TOPIC_CAMERA = calibration_topic(BASE_CAMERA)
TOPIC_TF = "/tf"
TOPIC_GRIPPER = "/gripper/state"
TOPIC_COMMAND = "/gripper/command"
TOPIC_SIM_ANNOTATIONS = "/sim/annotations"
SIM_PREFIX = "/sim/"
META_EPISODE = "gripflow.episode"
META_SUMMARY = "gripflow.summary"
FORMAT_VERSION = "2"


@dataclass(frozen=True)
class GripperState:
    """Where the gripper is: planar pose, height and opening.

    Attributes
    ----------
    x_m, y_m : float
        Position on the plate, metres.
    z_m : float
        Finger-tip height above the plate, metres (0 = touching).
    theta_rad : float
        Rotation about +z in ``[0, pi)``; the fingers close along the gripper's y-axis.
    opening : float
        0 closed, 1 fully open (CloudGripper's ``claw_norm``).
    """

    x_m: float
    y_m: float
    z_m: float
    theta_rad: float
    opening: float


@dataclass(frozen=True)
class GripperCommand:
    """The commanded waypoint the gripper is moving to.

    ``mode`` is what the motion is for: ``"approach"``, ``"rotate"``, ``"close"``,
    ``"grasp"`` (moving while holding), ``"release"``, ``"push"``, ``"lift"``, ``"calibrate"``.
    """

    x_m: float
    y_m: float
    z_m: float
    theta_rad: float
    opening: float
    waypoint_index: int
    mode: str


@dataclass(frozen=True)
class Image:
    """A camera image as recorded: ``format`` is ``"jpeg"`` or ``"png"`` (compressed colour), or ``"raw"``
    (a ``foxglove.RawImage``: ``encoding`` :data:`DEPTH_ENCODING`, ``width_px`` by ``height_px``, little-endian)."""

    format: str
    data: bytes
    encoding: str = ""
    width_px: int = 0
    height_px: int = 0

    @classmethod
    def depth(cls, depth_mm: np.ndarray) -> "Image":
        """A depth image from an (H, W) uint16 array of millimetres (0: no reading).

        Examples
        --------
        >>> d = np.array([[500, 0], [501, 502]], np.uint16)
        >>> Image.depth(d).decode().tolist()
        [[500, 0], [501, 502]]
        """
        d = np.asarray(depth_mm)
        if d.ndim != 2 or d.dtype != np.uint16:
            raise ValueError(f"a depth image is an (H, W) uint16 array of millimetres, got {d.dtype} {d.shape}")
        return cls("raw", d.astype("<u2").tobytes(), DEPTH_ENCODING, int(d.shape[1]), int(d.shape[0]))

    def decode(self) -> np.ndarray:
        """The image as an (H, W, 3) uint8 BGR array, or a depth image as (H, W) uint16 millimetres."""
        if self.format == "raw":
            if self.encoding != DEPTH_ENCODING:
                raise ValueError(f"raw image encoding {self.encoding!r}; gripflow reads {DEPTH_ENCODING!r} (depth)")
            n = self.width_px * self.height_px
            if self.width_px <= 0 or self.height_px <= 0 or len(self.data) != 2 * n:
                raise ValueError(f"raw {self.width_px} x {self.height_px} depth image holds {len(self.data)} bytes, "
                                 f"not {2 * n}")
            return np.frombuffer(self.data, "<u2").reshape(self.height_px, self.width_px).astype(np.uint16)
        import cv2

        img = cv2.imdecode(np.frombuffer(self.data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"cannot decode {self.format} image of {len(self.data)} bytes")
        return img


@dataclass(frozen=True)
class Frame:
    """One recorded frame.

    Attributes
    ----------
    index : int
        Frame number in the episode, from 0.
    t_ns : int
        Episode time, integer nanoseconds from the episode's start.
    image : Image
        The base camera's encoded image.
    gripper : GripperState or None
    command : GripperCommand or None
    sim : mapping of str to ndarray
        Simulator truth, by name without the ``/sim/`` prefix
        (``"rope/nodes_m"`` (N, 3), ``"rope/nodes_px"`` (N, 2), ...). Empty for real recordings.
    images : mapping of str to Image
        The other cameras' images this frame, by camera name (``"top"``, ``"depth"``).
    """

    index: int
    t_ns: int
    image: Image
    gripper: GripperState | None = None
    command: GripperCommand | None = None
    sim: Mapping[str, np.ndarray] = field(default_factory=dict)
    images: Mapping[str, Image] = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeHeader:
    """What is known when an episode starts; stored as the ``gripflow.episode`` metadata record.

    ``workcell`` is the cell that recorded it (a simulated task's kind, or ``"real"``);
    :attr:`kind` is the task, from its card. ``camera`` is the base camera; ``cameras``
    the others by name (each on ``/camera/<name>/image``).
    """

    workcell: str
    card_name: str
    card: Mapping
    seed: int
    episode_index: int
    fps: int
    camera: CameraModel
    versions: Mapping[str, str]
    cameras: Mapping[str, CameraModel] = field(default_factory=dict)

    @property
    def kind(self) -> str:
        """The episode's task kind: its card's ``kind`` (the workcell's name for a card without one)."""
        kind = self.card.get("kind") if isinstance(self.card, Mapping) else None
        return kind if isinstance(kind, str) else self.workcell


@dataclass(frozen=True)
class EpisodeSummary:
    """What is known when an episode ends; stored as the ``gripflow.summary`` metadata record.

    ``status`` is ``"ok"`` or ``"unphysical"`` (the simulation broke a validity
    check at frame ``bad_frame``; ``reason`` says which); ``gripflow record`` also writes
    ``"interrupted"``, ``"failed"`` and ``"unseen"`` (see :mod:`gripflow.robots.record`).
    """

    frames: int
    status: str = "ok"
    reason: str = ""
    bad_frame: int = -1
    robot_time_s: float = 0.0
