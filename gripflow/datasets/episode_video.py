"""One camera's video: encoded per episode where the frames are labelled, remuxed into a dataset's files.

A label worker (local or on Ray) feeds each decoded frame of its episode to an
:class:`EpisodeVideoEncoder`, which streams them through the codec into an MP4 of
that episode alone: the worker holds one frame at a time, never the episode. The
dataset writer then appends the episode's packets to the camera's current file
with a :class:`VideoFileAppender` (a remux: no decode, no re-encode), its
timestamps offset by the frames already there, and starts the next file when the
size limit would be passed.

Codec settings are those of LeRobot's own writer: AV1 (libsvtav1, preset 12,
CRF 30, a keyframe every 2 frames) by default, or H.264 for speed (libx264,
preset ultrafast, CRF 23, the same keyframes, no B-frames, so that packets are in
presentation order). Every episode starts on a keyframe, so its frames decode
without the episode before it. Label workers encode on one thread each, so the
bytes never depend on how many there are.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, replace
from fractions import Fraction
from pathlib import Path

import numpy as np

from gripflow.datasets.digest import file_sha256
from gripflow.errors import DatasetError

__all__ = ["CODECS", "EncodedVideo", "EpisodeVideoEncoder", "VideoCodec", "VideoFileAppender", "codec_named",
           "pixel_sample_stride"]


@dataclass(frozen=True)
class VideoCodec:
    """A codec as a dataset names it (``name``, LeRobot's ``video.codec``) and as FFmpeg encodes it."""

    name: str
    encoder: str
    options: tuple[tuple[str, str], ...]

    def encoder_options(self, threads: int | None) -> dict[str, str]:
        """FFmpeg options; ``threads`` = 1 keeps the encoder on one core (a worker's), None lets it choose."""
        opts = dict(self.options)
        if threads is not None:
            if self.encoder == "libsvtav1":
                opts["svtav1-params"] = f"lp={int(threads)}"
            else:
                opts["threads"] = str(int(threads))
        return opts


CODECS = {
    "av1": VideoCodec("av1", "libsvtav1", (("g", "2"), ("crf", "30"), ("preset", "12"))),
    # the fast choice: a quarter of AV1's encoding time per frame, about 5x its size
    "h264": VideoCodec("h264", "libx264", (("g", "2"), ("crf", "23"), ("bf", "0"), ("preset", "ultrafast"))),
}
_ALIASES = {"libsvtav1": "av1", "libx264": "h264"}


def codec_named(name: str) -> VideoCodec:
    """The codec ``name`` ("av1" or "h264"; FFmpeg's "libsvtav1" and "libx264" also do).

    Raises
    ------
    ValueError
        For any other name, listing the choices.
    """
    key = _ALIASES.get(name, name)
    if key not in CODECS:
        raise ValueError(f"unknown video codec {name!r}; choose one of {', '.join(CODECS)}")
    return CODECS[key]


def pixel_sample_stride(frames: int) -> int:
    """Every how many frames a camera's pixel statistics take a sample (about 20 per episode)."""
    return max(1, frames // 20)


@dataclass(frozen=True)
class EncodedVideo:
    """One episode's camera stream, encoded: an MP4 of ``frames`` frames at ``fps``, timestamps from 0.

    ``stats`` are LeRobot's per-channel statistics of a pixel sample (RGB in [0, 1]): min, max,
    mean, std, count and quantiles, each a list of 3. ``size_bytes`` and ``sha256`` identify the
    file, so that a cached stream is reused only when it is the one written.
    """

    path: str
    frames: int
    fps: int
    codec: str
    width_px: int
    height_px: int
    size_bytes: int
    sha256: str
    stats: dict

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "EncodedVideo":
        return cls(**d)

    def save(self, path: str | Path, *, key: str) -> None:
        """Write as JSON in the stream's folder (via a temporary file, then renamed), with the cache ``key``.

        The stream is named by its file name only: the folder can move.
        """
        p = Path(path)
        if p.parent.resolve() != Path(self.path).parent.resolve():
            raise ValueError(f"{p}: a stream's description goes in the stream's folder ({Path(self.path).parent})")
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_text(json.dumps({"key": key, "video": {**self.to_json(), "path": Path(self.path).name}}))
        os.replace(tmp, p)

    @classmethod
    def load(cls, path: str | Path, *, key: str, stream: str | Path | None = None) -> "EncodedVideo | None":
        """The stream described at ``path``; None when missing, damaged, of another key, not ``stream`` (when
        given), or its MP4 changed since it was described."""
        try:
            p = Path(path)
            d = json.loads(p.read_text())
            if d.get("key") != key:
                return None
            video = cls.from_json(d["video"])
            mp4 = p.parent / Path(video.path).name
            if stream is not None and mp4.resolve() != Path(stream).resolve():
                return None
            if mp4.stat().st_size != video.size_bytes or file_sha256(mp4) != video.sha256:
                return None
            return replace(video, path=str(mp4))
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return None


class EpisodeVideoEncoder:
    """Encode one episode's frames, as they come, into ``path`` (an MP4 written under a partial name).

    Parameters
    ----------
    path : str or Path
        The episode's MP4; it appears only when :meth:`close` succeeds.
    fps : int
    width_px, height_px : int
    frames : int or None
        How many frames the episode has (it sets the pixel-statistics sample; :meth:`close` checks it);
        None where that is known only at the end (a grasp scene's rows, one per grasp).
    codec : str
        "av1" (default) or "h264".
    threads : int, optional
        1 (default) in a worker that owns one core; None lets the encoder use what it finds (SVT-AV1's
        bytes are the same either way; x264's need not be).
    """

    def __init__(self, path: str | Path, *, fps: int, width_px: int, height_px: int, frames: int | None,
                 codec: str = "av1", threads: int | None = 1):
        import av

        os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its banner to stderr unless told not to
        self.path = Path(path)
        self.part = self.path.with_name(self.path.name + ".partial")
        self.codec = codec_named(codec)
        self.fps, self.width_px, self.height_px = int(fps), int(width_px), int(height_px)
        self.expected = None if frames is None else int(frames)
        self._stride = pixel_sample_stride(self.expected if self.expected is not None else 400)
        self._samples: list[np.ndarray] = []
        self.frames = 0
        self.container = av.open(str(self.part), mode="w", format="mp4")
        try:
            self.stream = self.container.add_stream(self.codec.encoder, rate=self.fps,
                                                    options=self.codec.encoder_options(threads))
            self.stream.width, self.stream.height, self.stream.pix_fmt = self.width_px, self.height_px, "yuv420p"
            self.stream.time_base = Fraction(1, self.fps)
        except BaseException:
            self.abort()
            raise
        # OpenCV converts to planar 4:2:0 (BT.601, limited range: swscale's default) at a fraction of the cost
        self._planar = self.width_px % 2 == 0 and self.height_px % 2 == 0

    def add_bgr(self, image: np.ndarray | None) -> None:
        """Append one frame, (H, W, 3) uint8 BGR as OpenCV decodes it; None (an unreadable image) is black."""
        import cv2

        if image is None:
            image = np.zeros((self.height_px, self.width_px, 3), np.uint8)
        image = self._fit(image)
        if self.frames % self._stride == 0:
            self._samples.append(image.reshape(-1, 3)[::97, ::-1].astype(np.float64) / 255.0)
        if self._planar:
            self._encode(cv2.cvtColor(image, cv2.COLOR_BGR2YUV_I420), "yuv420p")
        else:
            self._encode(cv2.cvtColor(image, cv2.COLOR_BGR2RGB), "rgb24")

    def add_rgb(self, image: np.ndarray) -> None:
        """Append one frame, (H, W, 3) uint8 RGB."""
        import cv2

        image = self._fit(np.ascontiguousarray(image, dtype=np.uint8))
        if self.frames % self._stride == 0:
            self._samples.append(image.reshape(-1, 3)[::97].astype(np.float64) / 255.0)
        if self._planar:
            self._encode(cv2.cvtColor(image, cv2.COLOR_RGB2YUV_I420), "yuv420p")
        else:
            self._encode(image, "rgb24")

    def _fit(self, image: np.ndarray) -> np.ndarray:
        """A colour frame of another size is scaled to the video's (as FFmpeg would); anything else is refused."""
        import cv2

        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"frame {self.frames} is {image.shape}, not a colour image (H, W, 3)")
        if image.shape[:2] != (self.height_px, self.width_px):
            image = cv2.resize(image, (self.width_px, self.height_px), interpolation=cv2.INTER_AREA)
        return image

    def _encode(self, array: np.ndarray, fmt: str) -> None:
        import av

        frame = av.VideoFrame.from_ndarray(array, format=fmt)
        frame.pts = self.frames
        for packet in self.stream.encode(frame):
            self.container.mux(packet)
        self.frames += 1

    def close(self) -> EncodedVideo:
        """Flush the encoder and put the MP4 in place.

        Raises
        ------
        ValueError
            When the episode got another number of frames than it was opened for.
        """
        from gripflow.datasets.lerobot import feature_stats

        if self.expected is not None and self.frames != self.expected:
            self.abort()
            raise ValueError(f"{self.frames} video frames for an episode of {self.expected}")
        try:
            for packet in self.stream.encode():
                self.container.mux(packet)
            self.container.close()
        except BaseException:
            self.abort()
            raise
        os.replace(self.part, self.path)
        pix = np.vstack(self._samples) if self._samples else np.zeros((1, 3))
        return EncodedVideo(str(self.path), self.frames, self.fps, self.codec.name, self.width_px, self.height_px,
                            self.path.stat().st_size, file_sha256(self.path), feature_stats(pix))

    def abort(self) -> None:
        """Drop the unfinished stream."""
        try:
            self.container.close()
        except Exception:  # noqa: BLE001 (closing a broken encoder must not hide the real error)
            pass
        self.part.unlink(missing_ok=True)


@dataclass(frozen=True)
class Placement:
    """Where an appended episode landed: its file's chunk and file index, and its time span in it (s)."""

    chunk_index: int
    file_index: int
    from_timestamp: float
    to_timestamp: float


class VideoFileAppender:
    """One camera's files of a dataset: episodes' streams appended back to back, a new file at the size limit.

    Parameters
    ----------
    path_of : callable(chunk_index, file_index) -> Path
        Where each file goes.
    fps : int
    limit_bytes : int
        A file that holds an episode is not made to grow past this; the next episode starts a new one.
    files_per_chunk : int
        LeRobot's ``chunks_size``: after this many files the chunk index goes up.
    """

    def __init__(self, path_of, *, fps: int, limit_bytes: int, files_per_chunk: int = 1000):
        self.path_of, self.fps, self.limit_bytes, self.files_per_chunk = path_of, int(fps), int(limit_bytes), \
            int(files_per_chunk)
        self.chunk_index, self.file_index = 0, -1
        self._out = self._stream = None
        self._template = None
        self._frames = 0
        self._bytes = 0
        self.codec: str | None = None
        self.width_px = self.height_px = 0

    def append(self, video: EncodedVideo) -> Placement:
        """Copy the packets of ``video`` to the end of the current file (or a new one).

        Raises
        ------
        DatasetError
            When the episode's MP4 cannot be read, holds no video, or has another codec, size or rate.
        """
        import av

        try:
            return self._append(video)
        except av.error.FFmpegError as exc:
            raise DatasetError(f"{video.path}: cannot copy the episode's video ({exc})") from None

    def _append(self, video: EncodedVideo) -> Placement:
        import av

        if video.fps != self.fps:
            raise DatasetError(f"{video.path}: {video.fps} fps, the dataset is {self.fps}")
        if self.codec is not None and (video.codec, video.width_px, video.height_px) != \
                (self.codec, self.width_px, self.height_px):
            raise DatasetError(f"{video.path}: {video.codec} {video.width_px}x{video.height_px}, the dataset's "
                               f"video is {self.codec} {self.width_px}x{self.height_px}")
        try:
            inp = av.open(video.path)
        except (OSError, av.error.FFmpegError, ValueError) as exc:
            raise DatasetError(f"{video.path}: cannot open the episode's video ({exc})") from None
        with inp:
            if not inp.streams.video:
                raise DatasetError(f"{video.path}: holds no video stream")
            s = inp.streams.video[0]
            extradata = bytes(s.codec_context.extradata or b"")
            if self._out is None or (self._frames and self._bytes + video.size_bytes > self.limit_bytes) \
                    or extradata != self._template:
                self._next_file(s, extradata)
            self.codec, self.width_px, self.height_px = video.codec, video.width_px, video.height_px
            start, tb, out_tb = self._frames, s.time_base, Fraction(1, self.fps)
            n = 0
            for pkt in inp.demux(s):
                if pkt.size == 0 or pkt.pts is None:
                    continue  # the demuxer's end-of-stream marker
                frame_no = int(round(pkt.pts * tb * self.fps))
                dts_no = frame_no if pkt.dts is None else int(round(pkt.dts * tb * self.fps))
                pkt.stream = self._stream
                pkt.time_base = out_tb
                pkt.pts, pkt.dts, pkt.duration = start + frame_no, start + dts_no, 1
                self._out.mux(pkt)
                n += 1
        if n != video.frames:
            raise DatasetError(f"{video.path}: {n} packets for an episode of {video.frames} frames (damaged)")
        self._frames += n
        self._bytes += video.size_bytes  # the episode's file, headers and all: a file ends a little under the limit
        return Placement(self.chunk_index, self.file_index, start / self.fps, (start + n) / self.fps)

    def _next_file(self, template_stream, extradata: bytes) -> None:
        import av

        self.close()
        self.file_index += 1
        if self.file_index >= self.files_per_chunk:
            self.chunk_index, self.file_index = self.chunk_index + 1, 0
        path = Path(self.path_of(self.chunk_index, self.file_index))
        path.parent.mkdir(parents=True, exist_ok=True)
        self._out = av.open(str(path), mode="w", format="mp4")
        self._stream = self._out.add_stream_from_template(template_stream, opaque=True)
        self._stream.time_base = Fraction(1, self.fps)
        self._template = extradata
        self._frames = self._bytes = 0

    def close(self) -> None:
        """Finish the current file."""
        if self._out is not None:
            self._out.close()
            self._out = None

    def abort(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 (a broken muxer must not hide the real error)
            self._out = None
