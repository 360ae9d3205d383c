"""JPEG encoding of camera frames, re-encoding only the tiles that differ from a cached base image.

Frames are baseline JPEGs (4:2:0, standard Huffman tables) with a restart marker
every ``RESTART_MCUS`` MCUs. At every restart the DC predictors reset and the
bits are byte-aligned, so the bytes of one restart segment (a tile of
``TILE_H`` × ``TILE_W`` px) depend only on that tile's pixels and the quality.
A frame that differs from a base image (the background with the frame's sensor
noise) in a few tiles is therefore the base's stream with those tiles'
segments swapped for the same tiles encoded on their own, packed into a small
mosaic image that OpenCV encodes. The result is byte for byte what
``cv2.imencode`` gives for the whole frame with :func:`jpeg_params`
(``tests/collectors/test_jpeg.py`` checks it), at a fraction of the cost when the
rope and fingers cover a tenth of the frame. Restart markers are part of
baseline JPEG; every decoder reads them.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gripflow.collectors.tile_kernels import TILE_H, TILE_W, pack_tiles, restart_offsets, splice_segments

__all__ = ["JpegBase", "TileChanges", "encode_jpeg", "jpeg_params", "tile_grid"]

RESTART_MCUS = TILE_W // 16  # one restart segment per tile of 4 MCUs (16 x 16 px at 4:2:0)
_FULL_SHARE = 0.5  # above this share of changed tiles, encoding the whole frame is faster


def jpeg_params(quality: int) -> list[int]:
    """OpenCV ``imwrite`` parameters of every frame: quality, 4:2:0 and one restart segment per tile."""
    return [cv2.IMWRITE_JPEG_QUALITY, int(quality), cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
            cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420, cv2.IMWRITE_JPEG_RST_INTERVAL, RESTART_MCUS]


def tile_grid(height_px: int, width_px: int) -> tuple[int, int]:
    """Tile rows and columns covering an image (edge tiles may be partial)."""
    return -(-height_px // TILE_H), -(-width_px // TILE_W)


def _imencode(image_bgr: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", image_bgr, jpeg_params(quality))
    if not ok:
        raise ValueError(f"OpenCV could not JPEG-encode an image of shape {image_bgr.shape}")
    return buf.tobytes()


def _scan_start(stream: bytes) -> int:
    """Offset of the first entropy-coded byte: just past the start-of-scan segment's header."""
    i = 2  # after SOI
    while i + 4 <= len(stream):
        if stream[i] != 0xFF:
            break
        marker, length = stream[i + 1], int.from_bytes(stream[i + 2:i + 4], "big")
        if marker == 0xDA:
            return i + 2 + length
        i += 2 + length
    raise ValueError("not a baseline JPEG stream (no start-of-scan marker)")


def _segments(stream: bytes, count: int) -> tuple[np.ndarray, int, np.ndarray, np.ndarray] | None:
    """The stream as bytes, its scan's start, and its ``count`` restart segments' (starts, ends); None if it has fewer."""
    data = np.frombuffer(stream, np.uint8)
    start = _scan_start(stream)
    starts, ends = restart_offsets(data, start, count)
    if ends[-1] < 0:
        return None
    return data, start, starts, ends


def encode_jpeg(image_bgr: np.ndarray, quality: int, changes: "TileChanges | None" = None) -> bytes:
    """A frame as JPEG bytes; with ``changes``, only the changed tiles are encoded (same bytes either way).

    Parameters
    ----------
    image_bgr : (H, W, 3) uint8 ndarray
    quality : int
        JPEG quality, 1-100.
    changes : TileChanges, optional
        Where the frame differs from a base image whose encoding is cached.
    """
    if changes is not None and changes.base.quality == int(quality):
        data = changes.base.encode(image_bgr, changes.changed)
        if data is not None:
            return data
    return _imencode(image_bgr, quality)


class JpegBase:
    """One image's JPEG encoding, split at its restart markers, for frames that differ from it in a few tiles.

    Parameters
    ----------
    image_bgr : (H, W, 3) uint8 ndarray
        The base image; it must not change while this object is used. H must be a multiple of
        ``TILE_H`` and W of ``TILE_W``, or :meth:`encode` always declines.
    quality : int
    """

    def __init__(self, image_bgr: np.ndarray, quality: int):
        self.image = image_bgr
        self.quality = int(quality)
        self.grid = tile_grid(*image_bgr.shape[:2])
        self._split = None  # (data, scan start, starts, ends), encoded on first use
        self._usable = image_bgr.shape[0] % TILE_H == 0 and image_bgr.shape[1] % TILE_W == 0

    def _base(self):
        if self._split is None and self._usable:
            self._stream = _imencode(self.image, self.quality)
            self._split = _segments(self._stream, self.grid[0] * self.grid[1])
            self._usable = self._split is not None  # an OpenCV that ignores the restart interval
        return self._split

    def encode(self, image_bgr: np.ndarray, changed: np.ndarray) -> bytes | None:
        """The JPEG of ``image_bgr``, which equals the base image outside the tiles ``changed`` marks.

        Parameters
        ----------
        image_bgr : (H, W, 3) uint8 ndarray
        changed : (rows, cols) bool ndarray
            The tiles (``TILE_H`` × ``TILE_W`` px, raster order) where the image may differ.

        Returns
        -------
        bytes or None
            None when this base cannot splice (an image size off the tile grid, or an OpenCV
            without restart markers): encode the whole image instead.
        """
        split = self._base()
        if split is None or image_bgr.shape != self.image.shape:
            return None
        base, scan, base_starts, base_ends = split
        n = int(np.count_nonzero(changed))
        if n == 0:
            return self._stream
        if n > _FULL_SHARE * changed.size:
            return _imencode(image_bgr, self.quality)
        per_row = self.grid[1]
        rows = -(-n // per_row)
        mosaic = np.zeros((rows * TILE_H, per_row * TILE_W, 3), np.uint8)
        pack_tiles(image_bgr, changed, mosaic)
        tiles = _segments(_imencode(mosaic, self.quality), rows * per_row)
        if tiles is None:
            return None
        tile_data, _, tile_starts, tile_ends = tiles
        out = np.empty(len(base) + len(tile_data), np.uint8)
        size = splice_segments(base[:scan], base, base_starts, base_ends, tile_data, tile_starts, tile_ends,
                               changed, out)
        return out[:size].tobytes()


@dataclass(frozen=True)
class TileChanges:
    """Where a frame differs from a base image: the tiles ``changed`` marks (``TILE_H`` × ``TILE_W`` px each)."""

    base: JpegBase
    changed: np.ndarray
