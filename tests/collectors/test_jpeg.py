"""Tile-by-tile JPEG encoding: the same bytes as encoding the whole frame."""

import cv2
import numpy as np
import pytest

from gripflow.collectors.jpeg import JpegBase, TiledImage, encode_jpeg, jpeg_params, tile_grid, tile_major
from gripflow.collectors.gripper import draw_fingers
from gripflow.collectors.rope.draw import RopePainter
from gripflow.collectors.rope.workcell import RopeWorkcell
from gripflow.collectors.tile_kernels import TILE_H, TILE_W, changed_tiles, fill_tiles, restart_offsets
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
                out.append((f.image_bgr.copy(), f.image))
            if i > 300:
                break
    return out


def test_spliced_frames_are_byte_for_byte_the_whole_frame_encoding(frames):
    shares = []
    for img, tiled in frames:
        assert isinstance(tiled, TiledImage)
        shares.append(tiled.changed.mean())
        assert encode_jpeg(tiled, 90) == _whole(img)
    assert 0.02 < np.mean(shares) < 0.4  # the rope and fingers cover a small part of the frame


def test_restart_markers_do_not_change_the_decoded_pixels(frames):
    img = frames[5][0]
    plain = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90, cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
                                       cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420])[1]
    tiled = np.frombuffer(encode_jpeg(frames[5][1], 90), np.uint8)
    np.testing.assert_array_equal(cv2.imdecode(tiled, cv2.IMREAD_COLOR), cv2.imdecode(plain, cv2.IMREAD_COLOR))


def _tiled(base_img, img, quality):
    """``img`` as a TiledImage over ``base_img``, through the renderer's kernels (no noise)."""
    canvas, marks = img.copy(), np.ones(tile_grid(*img.shape[:2]), bool)
    tiled = TiledImage.from_canvas(JpegBase(base_img, quality), canvas, base_img,
                                   tile_major(np.zeros(img.shape, np.int16)), marks)
    np.testing.assert_array_equal(canvas, base_img)  # the canvas is left clean
    assert not marks.any()
    return tiled


def test_splicing_any_tiles_of_random_images():
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (96, 256, 3), dtype=np.uint8)
    grid = tile_grid(96, 256)
    assert grid == (6, 4)
    for share in (0.0, 0.1, 0.3, 0.45, 0.9, 1.0):
        changed = rng.random(grid) < share
        img = base.copy()
        for i, j in zip(*np.nonzero(changed)):
            img[i * TILE_H + 3, j * TILE_W + 5:j * TILE_W + 40] = rng.integers(0, 256, (35, 3))
        tiled = _tiled(base, img, 75)
        np.testing.assert_array_equal(tiled.changed, changed)
        np.testing.assert_array_equal(tiled.to_array(), img)
        assert encode_jpeg(tiled, 75) == _whole(img, 75), share
    # another quality than the base's: the whole frame is encoded
    assert encode_jpeg(tiled, 60) == _whole(img, 60)


def test_an_image_off_the_tile_grid_is_assembled_and_encoded_whole():
    rng = np.random.default_rng(3)
    base = rng.integers(0, 256, (100, 150, 3), dtype=np.uint8)
    img = base.copy()
    img[96:100, 140:150] = 0  # the partial corner tile
    img[20, 20] = 1
    tiled = _tiled(base, img, 90)
    assert tiled.count == 2
    np.testing.assert_array_equal(tiled.to_array(), img)
    assert tiled.base.splice(tiled.mosaic, tiled.changed, tiled.count) is None
    assert encode_jpeg(tiled, 90) == _whole(img)


def test_restart_offsets_find_every_segment_or_say_too_few():
    img = np.random.default_rng(1).integers(0, 256, (32, 128, 3), dtype=np.uint8)
    data = np.frombuffer(_whole(img), np.uint8)
    sos = int(np.flatnonzero((data[:-1] == 0xFF) & (data[1:] == 0xDA))[0])
    scan = sos + 2 + int(data[sos + 2]) * 256 + int(data[sos + 3])
    starts, ends = restart_offsets(data, scan, 4)
    assert (ends > starts).all() and ends[-1] == len(data) - 2  # the last ends at EOI
    assert [data[e + 1] for e in ends] == [0xD0, 0xD1, 0xD2, 0xD9]
    assert restart_offsets(data, scan, 5)[1][-1] == -1


def test_tile_finishing_adds_noise_only_to_changed_tiles():
    rng = np.random.default_rng(2)
    h, w = 40, 150  # partial tiles at the bottom and right edges
    background = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    noise = rng.integers(-40, 40, (h, w, 3)).astype(np.int16)
    grid = tile_grid(h, w)
    noise_tiles = tile_major(noise)
    assert noise_tiles.shape == grid + (TILE_H, TILE_W * 3)
    np.testing.assert_array_equal(noise_tiles[2, 2, :8, :22 * 3].reshape(8, 22, 3), noise[32:, 128:])
    canvas = background.copy()
    cv2.circle(canvas, (100, 20), 9, (255, 255, 255), -1)
    canvas[38, 149] = 0  # the bottom-right corner tile
    drawn = canvas.copy()
    changed = np.empty(grid, bool)
    marks = np.ones(grid, bool)
    marks[0] = False  # nothing said to be drawn in the first row of tiles
    n = changed_tiles(canvas.reshape(h, -1), background.reshape(h, -1), marks, changed)
    assert not marks.any()  # consumed
    differs = (drawn != background).any(axis=2)
    expect = np.zeros(grid, bool)
    for i in range(1, grid[0]):  # row 0 is not looked at
        for j in range(grid[1]):
            expect[i, j] = differs[i * TILE_H:(i + 1) * TILE_H, j * TILE_W:(j + 1) * TILE_W].any()
    np.testing.assert_array_equal(changed, expect)
    assert n == expect.sum() == 2
    mosaic = np.full((TILE_H, grid[1] * TILE_W, 3), 77, np.uint8)
    fill_tiles(canvas.reshape(h, -1), background.reshape(h, -1), noise_tiles, changed, mosaic.reshape(TILE_H, -1))
    noisy = np.clip(background.astype(int) + noise, 0, 255).astype(np.uint8)
    tiled = TiledImage(JpegBase(noisy, 90), changed, mosaic, n)
    in_changed = np.kron(expect, np.ones((TILE_H, TILE_W), bool))[:h, :w, None]
    np.testing.assert_array_equal(tiled.to_array(), np.where(in_changed, np.clip(drawn.astype(int) + noise, 0, 255),
                                                             noisy))
    assert (mosaic[:, 2 * TILE_W:] == 0).all() and (mosaic[8:, TILE_W:2 * TILE_W] == 0).all()  # padding zeroed
    np.testing.assert_array_equal(canvas[in_changed[..., 0]], background[in_changed[..., 0]])  # cleaned
    np.testing.assert_array_equal(canvas[~in_changed[..., 0]], drawn[~in_changed[..., 0]])  # row 0 left drawn


def test_warm_up_leaves_every_collector_kernel_in_numba_cache():
    from gripflow.collectors.warm import kernels_cached, warm_up

    warm_up()
    assert kernels_cached()


def test_other_decoders_read_the_restart_markers(frames):
    """Pillow (libjpeg) and PyAV (FFmpeg's own JPEG decoder) see the same picture as OpenCV."""
    import io

    import av
    from PIL import Image

    img, tiled = frames[7]
    data = encode_jpeg(tiled, 90)
    ref = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1].astype(int)  # RGB
    pil = np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).astype(int)
    assert np.abs(pil - ref).mean() < 0.5
    with av.open(io.BytesIO(data), format="jpeg_pipe") as container:
        ff = next(container.decode(video=0)).to_ndarray(format="rgb24").astype(int)
    assert ff.shape == ref.shape and np.abs(ff - ref).mean() < 1.5
    assert np.abs(ref - img[..., ::-1]).mean() < 3.0  # and that picture is the frame


def test_a_splice_that_differs_from_the_whole_frame_turns_splicing_off():
    """The first splice on each base is checked; a mismatch (here: a stale cached stream) falls back for good."""
    rng = np.random.default_rng(5)
    base = rng.integers(0, 256, (64, 128, 3), dtype=np.uint8)
    img = base.copy()
    img[5, 5] = 0
    good = _tiled(base, img, 90)
    assert encode_jpeg(good, 90) == _whole(img) and good.base.checked and good.base.usable

    stale = _tiled(base, img, 90)
    stale.base._base()
    stale.base.image = base // 2  # the cached stream no longer encodes the base image
    expect = _whole(stale.to_array())
    assert encode_jpeg(stale, 90) == expect
    assert stale.base.checked and not stale.base.usable
    assert stale.base.splice(stale.mosaic, stale.changed, stale.count) is None


def test_a_camera_off_the_tile_grid_renders_and_encodes_the_same_frames():
    """600 x 452 px: partial tiles at two edges; frames are finished tile by tile and encoded whole."""
    from tests.conftest import SMALL

    card = load_card("rope-thick", overrides={**SMALL, "camera.width_px": 600, "camera.height_px": 452,
                                               "camera.cx_px": 300.0, "camera.cy_px": 226.0})
    with RopeWorkcell(card, 1, 0) as wc, RopeWorkcell(card, 1, 0) as ref:
        r = ref.renderer
        for i, f in enumerate(wc.frames()):
            img = f.image_bgr
            assert img.shape == (452, 600, 3)
            g = f.gripper
            full = r.new_frame()
            draw_fingers(r, full, g.x_m, g.y_m, g.z_m, g.theta_rad, g.opening)
            RopePainter(r).draw(full, f.sim["rope/centreline_m"], card.rope.radius_m, card.rope.tape_length_m)
            r.finish(full, i)
            np.testing.assert_array_equal(img, full, err_msg=f"frame {i}")
            if i % 10 == 0:
                assert encode_jpeg(f.image, 90) == _whole(img)
