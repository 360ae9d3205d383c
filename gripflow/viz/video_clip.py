"""Cutting one episode out of a LeRobot video file without re-encoding (packet copy with PyAV)."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

__all__ = ["VideoClip", "clip_episode"]


@dataclass(frozen=True)
class VideoClip:
    """An MP4 holding one episode's frames.

    ``lead_frames`` frames before the episode's first one are included so the
    clip starts on a keyframe: the episode's frame f is at ``(f + lead_frames) / fps``
    seconds into the clip.
    """

    mp4: bytes
    lead_frames: int
    fps: float


def clip_episode(path: str | Path, from_s: float, to_s: float, fps: float) -> VideoClip:
    """Copy the packets of [from_s, to_s) (from the keyframe at or before ``from_s``) into a new MP4."""
    import av

    eps = 0.25 / fps
    with av.open(str(path)) as inp:
        s = inp.streams.video[0]
        tb = s.time_base
        inp.seek(max(0, int(from_s / tb)), stream=s, backward=True, any_frame=False)
        buf = io.BytesIO()
        out = av.open(buf, "w", format="mp4")
        o = out.add_stream_from_template(s, opaque=True)
        first_pts, lead = None, 0
        for pkt in inp.demux(s):
            if pkt.pts is None:
                continue
            t = float(pkt.pts * tb)
            if t >= to_s - eps:
                break
            if first_pts is None:
                if t > from_s + eps or not pkt.is_keyframe:
                    continue  # wait for a keyframe at or before the episode's start
                first_pts = pkt.pts
                lead = int(round((from_s - t) * fps))
            pkt.pts -= first_pts
            pkt.dts = pkt.pts if pkt.dts is None else pkt.dts - first_pts
            pkt.stream = o
            out.mux(pkt)
        out.close()
    if first_pts is None:
        raise ValueError(f"{path}: no keyframe at or before {from_s:.3f} s")
    return VideoClip(buf.getvalue(), lead, fps)
