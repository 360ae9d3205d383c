"""Reading episodes back: typed frames, seeking by time, clear errors for bad files."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

from gripflow.datasets import _protobuf as pb
from gripflow.datasets.camera import CameraModel
from gripflow.datasets.episode_writer import PARTIAL_SUFFIX
from gripflow.datasets.frames import (FORMAT_VERSION, META_EPISODE, META_SUMMARY, SIM_PREFIX, TOPIC_CAMERA, TOPIC_COMMAND,
                                      TOPIC_GRIPPER, TOPIC_IMAGE, TOPIC_SIM_ANNOTATIONS, TOPIC_TF, EpisodeHeader, camera_of_topic,
                                      EpisodeSummary, Frame, GripperCommand, GripperState, Image)
from gripflow.errors import EpisodeError, GripflowError

__all__ = ["EpisodeReader", "open_episode", "read_episode"]

_SKIP = {TOPIC_CAMERA, TOPIC_TF, TOPIC_SIM_ANNOTATIONS}


def decode_truth(group: str, data: bytes) -> dict[str, np.ndarray]:
    """Inverse of :func:`gripflow.datasets.episode_writer.encode_truth`, names prefixed ``group/``."""
    return {f"{group}/{name}": np.asarray(d["data"], dtype=np.dtype(d["dtype"])).reshape(d["shape"])
            for name, d in json.loads(data).items()}


class EpisodeReader:
    """An open episode file. Use :func:`open_episode` to make one.

    Attributes
    ----------
    path : Path
    header : EpisodeHeader
    summary : EpisodeSummary
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if self.path.name.endswith(PARTIAL_SUFFIX):
            raise EpisodeError(self.path, "an unfinished partial episode (the recording was interrupted); "
                                          "re-run `gripflow collect` on its directory to record it again")
        try:
            self._file = open(self.path, "rb")
        except OSError as exc:
            raise EpisodeError(self.path, f"cannot open episode ({exc.strerror})") from None
        try:
            self._reader = make_reader(self._file)
            summary = self._reader.get_summary()
            meta = {m.name: m.metadata for m in self._reader.iter_metadata()}
        except (McapError, ValueError, EOFError, OSError, Exception) as exc:  # mcap raises several kinds
            self._file.close()
            raise EpisodeError(self.path, f"not a complete MCAP file ({type(exc).__name__}: {exc}); it may be torn "
                                          "by a crash: re-run `gripflow collect` to record it again",
                               torn=_is_mcap(self.path)) from None
        if summary is None:
            self._file.close()
            raise EpisodeError(self.path, "MCAP file has no summary section (torn or unfinished)", torn=True)
        if META_EPISODE not in meta:
            self._file.close()
            raise EpisodeError(self.path, f"not a gripflow episode: no {META_EPISODE!r} metadata record "
                                          f"(found {sorted(meta) or 'none'})")
        version = meta[META_EPISODE].get("format_version")
        if version != FORMAT_VERSION:
            self._file.close()
            raise EpisodeError(self.path, f"written in episode format version {version!r}; this gripflow reads "
                                          f"version {FORMAT_VERSION!r}: record it again with this version")
        try:
            self.header = _parse_header(meta[META_EPISODE])
            self.summary = _parse_summary(meta.get(META_SUMMARY, {}))
        except (ValueError, TypeError, KeyError, AttributeError, RecursionError, GripflowError) as exc:
            self._file.close()
            raise EpisodeError(self.path, f"malformed gripflow episode metadata ({type(exc).__name__}: {exc}); "
                                          "the file was not written by `gripflow collect` or is damaged") from None
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        topics = {c.id: c.topic for c in summary.channels.values()}
        self._n_frames = sum(n for cid, n in counts.items() if topics.get(cid) == TOPIC_IMAGE)
        self.topics = sorted(topics.values())
        stats = summary.statistics
        self.start_ns = stats.message_start_time if stats else 0
        self.end_ns = stats.message_end_time if stats else 0

    def __len__(self) -> int:
        return self._n_frames

    def frames(self, *, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Frame]:
        """Frames with ``start_ns <= t_ns < end_ns`` in time order (the chunk index does the seeking).

        Reading the whole episode checks that it yields as many frames as the file's statistics
        count: a damaged file whose chunks lost frames raises :class:`EpisodeError` at the end
        rather than passing for whole.
        """
        pending: dict = {}
        t_cur = None
        count = 0
        try:
            for schema, channel, message in self._reader.iter_messages(starting_at=start_ns, ending_before=end_ns,
                                                                       log_time_order=True):
                if channel.topic in _SKIP or channel.topic.endswith("/calibration"):
                    continue
                if t_cur is not None and message.log_time != t_cur:
                    count += 1
                    yield self._make_frame(t_cur, pending)
                    pending = {}
                t_cur = message.log_time
                pending[channel.topic] = (schema, message)
        except EpisodeError:
            raise
        except Exception as exc:  # noqa: BLE001 (mcap and its decompressors raise many kinds for damaged chunks)
            raise EpisodeError(self.path, f"corrupt data while reading messages ({type(exc).__name__}: {exc})") from None
        if t_cur is not None:
            count += 1
            yield self._make_frame(t_cur, pending)
        if start_ns is None and end_ns is None and count != self._n_frames:
            raise EpisodeError(self.path, f"read {count} frames where the file's statistics count {self._n_frames}: "
                                          "the file is damaged; record it again")

    def frame_at(self, t_ns: int) -> Frame:
        """The last frame at or before ``t_ns``."""
        period = 1_000_000_000 // max(self.header.fps, 1)
        for frame in self.frames(start_ns=max(0, int(t_ns) - 2 * period), end_ns=int(t_ns) + 1):
            last = frame
        try:
            return last
        except NameError:
            raise EpisodeError(self.path, f"no frame at or before t_ns={t_ns}") from None

    def _make_frame(self, t_ns: int, msgs: dict) -> Frame:
        if TOPIC_IMAGE not in msgs:
            raise EpisodeError(self.path, f"frame at t_ns={t_ns} has no {TOPIC_IMAGE} message")
        schema, msg = msgs.pop(TOPIC_IMAGE)
        if schema is None or schema.name not in pb.CLASSES:
            raise EpisodeError(self.path, f"{TOPIC_IMAGE} has schema {getattr(schema, 'name', None)!r}, "
                                          "expected foxglove.CompressedImage")
        try:
            img = pb.CLASSES[schema.name].FromString(msg.data)
        except Exception as exc:  # noqa: BLE001 (protobuf's DecodeError and friends)
            raise EpisodeError(self.path, f"frame at t_ns={t_ns}: malformed {TOPIC_IMAGE} message ({exc})") from None
        gripper = command = None
        sim, images = {}, {}
        index = msg.sequence
        for topic, (sch, m) in msgs.items():
            try:
                name = camera_of_topic(topic)
                if name is not None:
                    images[name] = self._image(topic, sch, m.data, t_ns)
                elif topic == TOPIC_GRIPPER:
                    gripper = GripperState(**json.loads(m.data))
                elif topic == TOPIC_COMMAND:
                    command = GripperCommand(**json.loads(m.data))
                elif topic.startswith(SIM_PREFIX):
                    sim.update(decode_truth(topic[len(SIM_PREFIX):], m.data))
            except (ValueError, TypeError, KeyError, AttributeError, RecursionError) as exc:
                raise EpisodeError(self.path, f"frame at t_ns={t_ns}: malformed {topic} message ({exc})") from None
        return Frame(index=index, t_ns=t_ns, image=Image(img.format, bytes(img.data)), gripper=gripper,
                     command=command, sim=sim, images=images)

    def _image(self, topic: str, schema, data: bytes, t_ns: int) -> Image:
        """Another camera's image message as an :class:`Image` (compressed, or raw depth)."""
        if schema is None or schema.name not in pb.IMAGE_CLASSES:
            raise EpisodeError(self.path, f"{topic} has schema {getattr(schema, 'name', None)!r}, expected "
                                          "foxglove.CompressedImage or foxglove.RawImage")
        try:
            msg = pb.CLASSES[schema.name].FromString(data)
        except Exception as exc:  # noqa: BLE001 (protobuf's DecodeError and friends)
            raise EpisodeError(self.path, f"frame at t_ns={t_ns}: malformed {topic} message ({exc})") from None
        if schema.name == pb.IMAGE_CLASSES[1]:
            return Image("raw", bytes(msg.data), msg.encoding, int(msg.width), int(msg.height))
        return Image(msg.format, bytes(msg.data))

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "EpisodeReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_episode(path: str | Path) -> EpisodeReader:
    """Open an episode file, checking that it is complete and a gripflow episode.

    Raises
    ------
    EpisodeError
        For a partial, torn, foreign or unreadable file, naming it.
    """
    return EpisodeReader(path)


def read_episode(path: str | Path, *, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Frame]:
    """Yield the frames of an episode file in time order.

    Parameters
    ----------
    path : str or Path
        A finished ``*.mcap`` episode.
    start_ns, end_ns : int, optional
        Only frames with ``start_ns <= t_ns < end_ns``.

    Examples
    --------
    >>> for frame in read_episode("demo/rope-thin/episodes/episode_000000.mcap"):  # doctest: +SKIP
    ...     nodes_px = frame.sim["rope/nodes_px"]
    """
    with open_episode(path) as reader:
        yield from reader.frames(start_ns=start_ns, end_ns=end_ns)


def _is_mcap(path: Path) -> bool:
    """Whether the file starts with the MCAP magic (so a failure to read it is a torn MCAP, not a stranger)."""
    try:
        with open(path, "rb") as f:
            return f.read(8) == b"\x89MCAP0\r\n"
    except OSError:
        return False


def _parse_header(m: dict) -> EpisodeHeader:
    for name in ("card", "versions"):
        if not isinstance(json.loads(m[name]), dict):
            raise TypeError(f"{name} is not a JSON object")
    if not isinstance(m["workcell"], str) or not isinstance(m["card_name"], str):
        raise TypeError("workcell and card_name must be strings")
    cameras = json.loads(m.get("cameras", "{}"))
    if not isinstance(cameras, dict):
        raise TypeError("cameras is not a JSON object")
    return EpisodeHeader(workcell=m["workcell"], card_name=m["card_name"], card=json.loads(m["card"]),
                         seed=int(m["seed"]), episode_index=int(m["episode_index"]), fps=int(m["fps"]),
                         camera=CameraModel.from_dict(json.loads(m["camera"])), versions=json.loads(m["versions"]),
                         cameras={str(n): CameraModel.from_dict(c) for n, c in cameras.items()})


def _parse_summary(m: dict) -> EpisodeSummary:
    if not m:
        return EpisodeSummary(frames=0, status="unknown", reason="no summary record")
    return EpisodeSummary(frames=int(m["frames"]), status=m["status"], reason=m["reason"],
                          bad_frame=int(m["bad_frame"]), robot_time_s=float(m["robot_time_s"]))
