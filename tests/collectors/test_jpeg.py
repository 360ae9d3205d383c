"""Tile-by-tile JPEG encoding: the same bytes as encoding the whole frame."""

import cv2
import numpy as np
import pytest

from gripflow.collectors.jpeg import JpegBase, TileChanges, encode_jpeg, jpeg_params, tile_grid
from gripflow.collectors.rope import RopeWorkcell
from gripflow.collectors.tile_kernels import TILE_H, TILE_W, finish_tiles, restart_offsets
from gripflow.datasets import load_card


def _whole(img, quality=90):
    return cv2.imencode(".jpg", img, jpeg_params(quality))[1].tobytes()


@pytest.fixture(scope="module")
def frames():
    card = load_card("rope-thick")
    out = []
    with RopeWorkcell(card, 2, 0) as wc:
        for i, f in enumerate(wc.frames()):
            if i % 9 == 0:
                out.append((f.image_bgr.copy(), f.image_changes))
            if i > 300:
                break
    return out


def test_spliced_frames_are_byte_for_byte_the_whole_frame_encoding(frames):
    shares = []
    for img, changes in frames:
        assert changes is not None
        shares.append(changes.changed.mean())
        assert encode_jpeg(img, 90, changes) == _whole(img)
    assert 0.02 < np.mean(shares) < 0.4  # the rope and fingers cover a small part of the frame


def test_restart_markers_do_not_change_the_decoded_pixels(frames):
    img = frames[5][0]
    plain = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90, cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
                                       cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420])[1]
    tiled = np.frombuffer(encode_jpeg(img, 90, frames[5][1]), np.uint8)
    np.testing.assert_array_equal(cv2.imdecode(tiled, cv2.IMREAD_COLOR), cv2.imdecode(plain, cv2.IMREAD_COLOR))


def test_splicing_any_tiles_of_random_images():
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (96, 256, 3), dtype=np.uint8)
    jb = JpegBase(base, 75)
    grid = tile_grid(96, 256)
    assert grid == (6, 4)
    for share in (0.0, 0.1, 0.3, 0.45, 0.9, 1.0):
        changed = rng.random(grid) < share
        img = base.copy()
        for i, j in zip(*np.nonzero(changed)):
            img[i * TILE_H:(i + 1) * TILE_H, j * TILE_W:(j + 1) * TILE_W] = rng.integers(0, 256, (TILE_H, TILE_W, 3))
        assert encode_jpeg(img, 75, TileChanges(jb, changed)) == _whole(img, 75), share
    # another quality than the base's: the whole frame is encoded
    assert encode_jpeg(img, 60, TileChanges(jb, changed)) == _whole(img, 60)


def test_an_image_off_the_tile_grid_is_encoded_whole():
    img = np.full((100, 150, 3), 90, np.uint8)
    jb = JpegBase(img, 90)
    changed = np.zeros(tile_grid(100, 150), bool)
    assert jb.encode(img, changed) is None
    assert encode_jpeg(img, 90, TileChanges(jb, changed)) == _whole(img)


def test_restart_offsets_find_every_segment_or_say_too_few():
    img = np.random.default_rng(1).integers(0, 256, (32, 128, 3), dtype=np.uint8)
    data = np.frombuffer(_whole(img), np.uint8)
    sos = int(np.flatnonzero((data[:-1] == 0xFF) & (data[1:] == 0xDA))[0])
    scan = sos + 2 + int(data[sos + 2]) * 256 + int(data[sos + 3])
    starts, ends = restart_offsets(data, scan, 4)
    assert (ends > starts).all() and ends[-1] == len(data) - 2  # the last ends at EOI
    assert [data[e + 1] for e in ends] == [0xD0, 0xD1, 0xD2, 0xD9]
    assert restart_offsets(data, scan, 5)[1][-1] == -1


def test_finish_tiles_matches_its_definition():
    rng = np.random.default_rng(2)
    h, w = 40, 150  # partial tiles at the bottom and right edges
    background = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    noise = rng.integers(-40, 40, (h, w, 3)).astype(np.int16)
    noisy = np.clip(background.astype(int) + noise, 0, 255).astype(np.uint8)
    grid = tile_grid(h, w)
    prev = np.zeros(grid, bool)
    prev[0, 0] = prev[2, 2] = True
    out = noisy.copy()
    out[:TILE_H, :TILE_W] = 7  # what the last frame drew into tile (0, 0)
    out[2 * TILE_H:, 2 * TILE_W:] = 9
    canvas = background.copy()
    cv2.circle(canvas, (100, 20), 9, (255, 255, 255), -1)
    drawn = canvas.copy()
    changed = np.empty(grid, bool)
    n = finish_tiles(canvas.reshape(h, -1), background.reshape(h, -1), noise.reshape(h, -1), out.reshape(h, -1),
                     noisy.reshape(h, -1), 0, grid[0], 0, grid[1], prev, changed)
    differs = (drawn != background).any(axis=2)
    expect = np.zeros(grid, bool)
    for i in range(grid[0]):
        for j in range(grid[1]):
            expect[i, j] = differs[i * TILE_H:(i + 1) * TILE_H, j * TILE_W:(j + 1) * TILE_W].any()
    np.testing.assert_array_equal(changed, expect)
    assert n == expect.sum() and not changed[0, 0] and not changed[2, 2]
    in_changed = np.kron(expect, np.ones((TILE_H, TILE_W), bool))[:h, :w, None]
    np.testing.assert_array_equal(out, np.where(in_changed, np.clip(drawn.astype(int) + noise, 0, 255), noisy))
    np.testing.assert_array_equal(canvas, background)  # clean again


def test_warm_up_leaves_every_collector_kernel_in_numba_cache():
    from gripflow.collectors.warm import kernels_cached, warm_up

    warm_up()
    assert kernels_cached()
