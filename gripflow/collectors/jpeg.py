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

import cv2
import numpy as np

from gripflow.collectors.tile_kernels import (TILE_H, TILE_W, changed_tiles, fill_tiles, restart_offsets, splice_segments,
                                             unpack_tiles)

__all__ = ["JpegBase", "TiledImage", "encode_jpeg", "jpeg_params", "tile_grid", "tile_major"]

RESTART_MCUS = TILE_W // 16  # one restart segment per tile of 4 MCUs (16 x 16 px at 4:2:0)
_FULL_SHARE = 0.5  # above this share of changed tiles, encoding the whole frame is faster


def jpeg_params(quality: int) -> list[int]:
    """OpenCV ``imwrite`` parameters of every frame: quality, 4:2:0 and one restart segment per tile."""
    return [cv2.IMWRITE_JPEG_QUALITY, int(quality), cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
            cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420, cv2.IMWRITE_JPEG_RST_INTERVAL, RESTART_MCUS]


def tile_grid(height_px: int, width_px: int) -> tuple[int, int]:
    """Tile rows and columns covering an image (edge tiles may be partial)."""
    return -(-height_px // TILE_H), -(-width_px // TILE_W)


def tile_major(image: np.ndarray) -> np.ndarray:
    """An (H, W, C) array tile by tile, (rows, cols, TILE_H, TILE_W * C), zero-padded at the edges."""
    h, w, c = image.shape
    rows, cols = tile_grid(h, w)
    padded = np.zeros((rows * TILE_H, cols * TILE_W, c), image.dtype)
    padded[:h, :w] = image
    return np.ascontiguousarray(padded.reshape(rows, TILE_H, cols, TILE_W * c).transpose(0, 2, 1, 3))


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


def encode_jpeg(image: "np.ndarray | TiledImage", quality: int) -> bytes:
    """A frame as JPEG bytes (:func:`jpeg_params`); a :class:`TiledImage` encodes only its changed tiles.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray or TiledImage
    quality : int
        JPEG quality, 1-100. The bytes are the same whichever form the image comes in.
    """
    if isinstance(image, TiledImage):
        base = image.base
        if base.quality == int(quality) and image.count <= _FULL_SHARE * image.changed.size:
            data = base.splice(image.mosaic, image.changed, image.count)
            if data is not None and base.checked:
                return data
            if data is not None and image.count > 0:
                # the first splice on each base is checked against the whole frame's encoding: an
                # OpenCV whose encoder does not code tiles independently is found here, not by a viewer
                whole = _imencode(image.to_array(), quality)
                base.checked, base.usable = True, data == whole
                return whole
        image = image.to_array()
    return _imencode(image, quality)


class JpegBase:
    """One image's JPEG encoding, split at its restart markers, for frames that differ from it in a few tiles.

    Parameters
    ----------
    image_bgr : (H, W, 3) uint8 ndarray
        The base image; it must not change while this object is used. H must be a multiple of
        ``TILE_H`` and W of ``TILE_W``, or :meth:`splice` always declines.
    quality : int
    """

    def __init__(self, image_bgr: np.ndarray, quality: int):
        self.image = image_bgr
        self.quality = int(quality)
        self.grid = tile_grid(*image_bgr.shape[:2])
        self._split = None  # (data, scan start, starts, ends), encoded on first use
        self.usable = image_bgr.shape[0] % TILE_H == 0 and image_bgr.shape[1] % TILE_W == 0
        self.checked = False  # whether a splice has been compared with a whole-frame encoding

    def _base(self):
        if not self.usable:
            return None
        if self._split is None:
            self._stream = _imencode(self.image, self.quality)
            self._split = _segments(self._stream, self.grid[0] * self.grid[1])
            self.usable = self._split is not None  # an OpenCV that ignores the restart interval
        return self._split

    def splice(self, mosaic: np.ndarray, changed: np.ndarray, count: int) -> bytes | None:
        """The JPEG of this image with the tiles ``changed`` marks replaced by those packed in ``mosaic``.

        Parameters
        ----------
        mosaic : (R * TILE_H, C * TILE_W, 3) uint8 ndarray
            The replacement tiles in raster order, ``C`` (the image's tile columns) to a row.
        changed : (rows, cols) bool ndarray
        count : int
            How many tiles ``changed`` marks.

        Returns
        -------
        bytes or None
            None when this base cannot splice (an image size off the tile grid, an OpenCV
            without restart markers, or one whose splice differed from its whole-frame
            encoding): encode the whole image instead.
        """
        split = self._base()
        if split is None:
            return None
        if count == 0:
            return self._stream
        base, scan, base_starts, base_ends = split
        tiles = _segments(_imencode(mosaic, self.quality), (mosaic.shape[0] // TILE_H) * (mosaic.shape[1] // TILE_W))
        if tiles is None:
            return None
        tile_data, _, tile_starts, tile_ends = tiles
        out = np.empty(len(base) + len(tile_data), np.uint8)
        size = splice_segments(base[:scan], base, base_starts, base_ends, tile_data, tile_starts, tile_ends,
                               changed, out)
        return out[:size].tobytes()


class TiledImage:
    """A frame held as a base image plus the tiles where it differs, packed; :meth:`to_array` assembles it.

    Parameters
    ----------
    base : JpegBase
        The image the frame equals outside the changed tiles (with its cached encoding).
    changed : (rows, cols) bool ndarray
        The tiles (``TILE_H`` × ``TILE_W`` px, raster order) that differ.
    mosaic : (R * TILE_H, cols * TILE_W, 3) uint8 ndarray
        The changed tiles' pixels in raster order, ``cols`` to a row.
    """

    __slots__ = ("base", "changed", "mosaic", "count", "_array")

    def __init__(self, base: JpegBase, changed: np.ndarray, mosaic: np.ndarray, count: int):
        self.base, self.changed, self.mosaic, self.count = base, changed, mosaic, int(count)
        self._array = None

    @classmethod
    def from_canvas(cls, base: JpegBase, canvas: np.ndarray, background: np.ndarray, noise_tiles: np.ndarray,
                    marks: np.ndarray) -> "TiledImage":
        """Finish a frame drawn on ``canvas``: the marked tiles that differ from ``background`` get the
        noise and are packed; ``canvas`` is cleaned and ``marks`` cleared.

        Parameters
        ----------
        base : JpegBase
            The background with this frame's noise (what the frame is outside the changed tiles).
        canvas, background : (H, W, 3) uint8 ndarray
        noise_tiles : (rows, cols, TILE_H, TILE_W * 3) int16 ndarray
            The frame's noise, :func:`tile_major`.
        marks : (rows, cols) bool ndarray
            The tiles something may have been drawn on.
        """
        h = canvas.shape[0]
        flat, flat_background = canvas.reshape(h, -1), background.reshape(h, -1)
        changed = np.empty(marks.shape, bool)
        n = changed_tiles(flat, flat_background, marks, changed)
        per_row = marks.shape[1]
        mosaic = np.empty((-(-n // per_row) * TILE_H, per_row * TILE_W, 3), np.uint8)
        fill_tiles(flat, flat_background, noise_tiles, changed, mosaic.reshape(mosaic.shape[0], per_row * TILE_W * 3))
        return cls(base, changed, mosaic, n)

    def to_array(self) -> np.ndarray:
        """The frame as a new (H, W, 3) uint8 array (made once, then returned again)."""
        if self._array is None:
            img = self.base.image.copy()
            h = img.shape[0]
            unpack_tiles(self.mosaic.reshape(self.mosaic.shape[0], self.mosaic.shape[1] * 3), self.changed,
                         img.reshape(h, -1))
            self._array = img
        return self._array
