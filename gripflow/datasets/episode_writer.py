"""Writing one episode to an MCAP file, atomically.

The file is written as ``NAME.mcap.partial`` and renamed to ``NAME.mcap`` only
when :meth:`EpisodeWriter.finish` has written the summary and footer, so a
finished name always holds a complete episode. An exception inside the
``with`` block removes the partial; a killed process leaves it, and readers
and the collector refuse or clean it.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema

from gripflow.datasets import _protobuf as pb
from gripflow.datasets._lifecycle import FinishOrAbort
from gripflow.datasets.frames import (BASE_CAMERA, FORMAT_VERSION, META_EPISODE, META_SUMMARY, SIM_PREFIX,
                                      TOPIC_CAMERA, TOPIC_COMMAND, TOPIC_GRIPPER, TOPIC_IMAGE, TOPIC_SIM_ANNOTATIONS,
                                      TOPIC_TF, EpisodeHeader, EpisodeSummary, GripperCommand, GripperState, Image,
                                      calibration_topic, image_topic)
from gripflow.errors import OutputError

__all__ = ["EpisodeWriter", "PARTIAL_SUFFIX"]

PARTIAL_SUFFIX = ".partial"

_JSON_SCHEMAS = {
    TOPIC_GRIPPER: ("gripflow.GripperState", ("x_m", "y_m", "z_m", "theta_rad", "opening")),
    TOPIC_COMMAND: ("gripflow.GripperCommand", ("x_m", "y_m", "z_m", "theta_rad", "opening", "waypoint_index", "mode")),
}
_ARRAY = {"type": "object", "properties": {"dtype": {"type": "string"},
                                          "shape": {"type": "array", "items": {"type": "integer"}},
                                          "data": {"type": "array"}}}
#: One ``/sim/<group>`` message holds that group's named arrays, e.g. ``/sim/rope`` → ``{"nodes_m": array, ...}``.
_TRUTH_SCHEMA = json.dumps({"type": "object", "title": "gripflow.Truth", "additionalProperties": _ARRAY}).encode()


@functools.lru_cache(maxsize=None)
def _json_schema(title: str, keys: tuple[str, ...]) -> bytes:
    props = {k: {"type": "string" if k == "mode" else "number"} for k in keys}
    return json.dumps({"type": "object", "title": title, "properties": props}).encode()


def encode_truth(arrays: Mapping[str, object]) -> bytes:
    """Exact JSON for named scalars or arrays: ``{name: {"dtype", "shape", "data"}}``.

    Floats are written as their shortest round-tripping decimal (orjson), so
    ``np.asarray(data, dtype)`` gives back exactly the values written.
    """
    out = {}
    for name, value in arrays.items():
        arr = np.asarray(value)
        out[name] = {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": np.ascontiguousarray(arr).ravel()}
    return orjson.dumps(out, option=orjson.OPT_SERIALIZE_NUMPY)


def group_truth(sim: Mapping[str, object]) -> dict[str, dict[str, object]]:
    """``{"rope/nodes_m": a, "rope/nodes_px": b}`` → ``{"rope": {"nodes_m": a, "nodes_px": b}}``."""
    groups: dict[str, dict[str, object]] = {}
    for key, value in sim.items():
        group, sep, name = key.partition("/")
        if not sep or not name:
            raise ValueError(f"sim truth names are 'group/name', got {key!r}")
        groups.setdefault(group, {})[name] = value
    return groups


class EpisodeWriter(FinishOrAbort):
    """Write one episode; use as a context manager.

    Parameters
    ----------
    path : str or Path
        The finished file's name (``*.mcap``); the writer works on ``path + ".partial"``.
    header : EpisodeHeader
        Stored as the ``gripflow.episode`` metadata record and as the camera calibration.
    chunk_size : int
        MCAP chunk size in bytes (zstd-compressed).

    Examples
    --------
    >>> with EpisodeWriter(path, header) as w:                      # doctest: +SKIP
    ...     w.write_frame(0, jpeg_bytes, gripper=state)
    ...     w.summary = EpisodeSummary(frames=1)
    """

    def __init__(self, path: str | Path, header: EpisodeHeader, *, chunk_size: int = 2 * 1024 * 1024):
        self.path = Path(path)
        self.partial_path = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self.header = header
        self.summary: EpisodeSummary | None = None
        self._frames = 0
        try:
            self._file = open(self.partial_path, "wb")
        except OSError as exc:
            raise OutputError(f"{self.partial_path}: cannot create episode file ({exc.strerror}); "
                              "check that the output directory exists and is writable") from None
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library=f"gripflow/{header.versions.get('gripflow', '?')}")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._mcap.add_metadata(META_EPISODE, {
            "format_version": FORMAT_VERSION, "workcell": header.workcell, "card_name": header.card_name,
            "card": json.dumps(header.card, sort_keys=True), "seed": str(header.seed),
            "episode_index": str(header.episode_index), "fps": str(header.fps),
            "camera": json.dumps(header.camera.to_dict()), "versions": json.dumps(dict(header.versions)),
            **({"cameras": json.dumps({n: c.to_dict() for n, c in header.cameras.items()})} if header.cameras else {})})

    # -- channels -------------------------------------------------------------------------
    def _channel(self, topic: str, encoding: str, schema_name: str, schema: bytes | type) -> int:
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        sid = self._schemas.get(schema_name)
        if sid is None:
            if encoding == "protobuf":
                sid = register_schema(self._mcap, schema)
            else:
                sid = self._mcap.register_schema(name=schema_name, encoding="jsonschema", data=schema)
            self._schemas[schema_name] = sid
        cid = self._mcap.register_channel(topic=topic, message_encoding=encoding, schema_id=sid)
        self._channels[topic] = cid
        return cid

    def _proto(self, topic: str, t_ns: int, msg, data: bytes | None = None) -> None:
        """Write a protobuf message, or ``data`` already serialised as one of ``msg``'s class."""
        cls = msg if isinstance(msg, type) else type(msg)
        cid = self._channel(topic, "protobuf", cls.DESCRIPTOR.full_name, cls)
        self._mcap.add_message(channel_id=cid, log_time=t_ns, publish_time=t_ns,
                               data=msg.SerializeToString() if data is None else data, sequence=self._frames)

    def _json(self, topic: str, t_ns: int, schema_name: str, schema: bytes, data: bytes) -> None:
        cid = self._channel(topic, "json", schema_name, schema)
        self._mcap.add_message(channel_id=cid, log_time=t_ns, publish_time=t_ns, data=data, sequence=self._frames)

    # -- frames ---------------------------------------------------------------------------
    def write_frame(self, t_ns: int, image: bytes, *, image_format: str = "jpeg", gripper: GripperState | None = None,
                    command: GripperCommand | None = None, sim: Mapping[str, object] | None = None,
                    annotations_px: Mapping[str, np.ndarray] | None = None,
                    images: Mapping[str, Image] | None = None) -> None:
        """Append one frame; every message of the frame shares the log time ``t_ns``.

        Parameters
        ----------
        t_ns : int
            Episode time in integer nanoseconds; must not decrease.
        image : bytes
            The encoded base-camera image.
        gripper, command : optional
            The gripper's state and the waypoint it is commanded to.
        sim : mapping of str to array_like, optional
            Simulator truth named ``group/name``, written with exact values, one
            ``/sim/<group>`` message per group.
        annotations_px : mapping of str to (N, 2) array, optional
            Truth point sets also written as ``foxglove.ImageAnnotations`` to overlay the image.
        images : mapping of str to Image, optional
            The other cameras' images by name, each a camera of the header's ``cameras``, on
            ``/camera/<name>/image`` (compressed as ``foxglove.CompressedImage``, depth as ``foxglove.RawImage``).
        """
        t_ns = int(t_ns)
        images = images or {}
        unknown = sorted(set(images) - set(self.header.cameras))
        if unknown or BASE_CAMERA in images:
            raise OutputError(f"{self.path}: images of cameras {unknown or [BASE_CAMERA]} that the header does not "
                              f"list as other cameras (it lists {sorted(self.header.cameras)})")
        if self._frames == 0:
            self._proto(TOPIC_CAMERA, t_ns, pb.calibration_message(t_ns, self.header.camera))
            for name, cam in self.header.cameras.items():
                self._proto(calibration_topic(name), t_ns, pb.calibration_message(t_ns, cam, f"{name}_camera"))
        self._proto(TOPIC_IMAGE, t_ns, pb.image_message(t_ns, image_format, image))
        for name, im in images.items():
            msg = (pb.raw_image_message(t_ns, im, f"{name}_camera") if im.format == "raw"
                   else pb.image_message(t_ns, im.format, im.data, f"{name}_camera"))
            self._proto(image_topic(name), t_ns, msg)
        if gripper is not None:
            self._proto(TOPIC_TF, t_ns, pb.gripper_transform(t_ns, gripper))
            self._record(TOPIC_GRIPPER, t_ns, gripper)
        if command is not None:
            self._record(TOPIC_COMMAND, t_ns, command)
        for group, arrays in group_truth(sim or {}).items():
            self._json(SIM_PREFIX + group, t_ns, "gripflow.Truth", _TRUTH_SCHEMA, encode_truth(arrays))
        if annotations_px:
            self._proto(TOPIC_SIM_ANNOTATIONS, t_ns, pb.ImageAnnotations, pb.annotations_bytes(t_ns, annotations_px))
        self._frames += 1

    def _record(self, topic: str, t_ns: int, record) -> None:
        title, keys = _JSON_SCHEMAS[topic]
        data = orjson.dumps({k: getattr(record, k) for k in keys}, option=orjson.OPT_SERIALIZE_NUMPY)
        self._json(topic, t_ns, title, _json_schema(title, keys), data)

    @property
    def frames_written(self) -> int:
        return self._frames

    # -- lifecycle ------------------------------------------------------------------------
    def finish(self) -> Path:
        """Write the summary record, index and footer, then rename the partial to the final name."""
        summary = self.summary or EpisodeSummary(frames=self._frames)
        self._mcap.add_metadata(META_SUMMARY, {k: str(v) for k, v in vars(summary).items()})
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self.partial_path, self.path)
        return self.path

    def abort(self) -> None:
        """Close and delete the partial file (nothing is left under the final name)."""
        try:
            self._file.close()
        finally:
            self.partial_path.unlink(missing_ok=True)

