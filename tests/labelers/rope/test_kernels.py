"""The compiled loops agree with their NumPy definitions."""

import numpy as np
import pytest

from gripflow.datasets.geometry import resample_polyline
from gripflow.labelers.rope import pixel_kernels
from gripflow.labelers.rope import kernels as K

from .shapes import wave


def _wave(n=40):
    return wave(n, 100, 300, 200, 50, 6)


@pytest.mark.parametrize("n", [2, 16, 333])
def test_resample_and_arc_lengths_match_numpy(n):
    path = _wave()
    np.testing.assert_allclose(K.resample(path, n), resample_polyline(path, n), atol=1e-9)
    d = np.linalg.norm(np.diff(path, axis=0), axis=1)
    np.testing.assert_allclose(K.arc_lengths(path), np.r_[0, np.cumsum(d)], atol=1e-9)


def test_bilinear_is_exact_and_zero_outside():
    rng = np.random.default_rng(0)
    img = rng.random((30, 40)).astype(np.float32)
    pts = np.array([[3.25, 4.5], [0.0, 0.0], [39.0, 29.0], [-5.0, 3.0], [10.7, 80.0]])
    r, c = 4, 3
    want = (img[r, c] * 0.75 * 0.5 + img[r, c + 1] * 0.25 * 0.5 + img[r + 1, c] * 0.75 * 0.5
            + img[r + 1, c + 1] * 0.25 * 0.5)
    got = K.bilinear(img, pts)
    assert got[0] == pytest.approx(want, rel=1e-6)
    assert got[1] == pytest.approx(img[0, 0]) and got[2] == pytest.approx(img[29, 39])
    assert got[3] == 0 and got[4] == 0


def test_cross_sections_find_a_bands_edges_to_a_fraction_of_a_pixel():
    inside = np.zeros((60, 80), np.float32)
    inside[20:31, :] = 1.0  # rows 20..30: edges half a pixel out, at 19.5 and 30.5
    inside[19, :] = 0.5  # a half-covered row: the 0.5 crossing moves to row 19
    uv = np.array([[40.0, 25.0], [40.0, 22.0], [40.0, 5.0]])
    normal = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    lo, hi = K.cross_sections(inside, uv, normal, 12)
    assert 25 + lo[0] == pytest.approx(19.0, abs=1e-6) and 25 + hi[0] == pytest.approx(30.5, abs=1e-6)
    assert 22 + lo[1] == pytest.approx(19.0, abs=1e-6)
    assert np.isnan(lo[2]) and np.isnan(hi[2])  # off the mask


def test_march_to_edge_and_fit_cap():
    inside = np.zeros((100, 100), np.float32)
    v, u = np.mgrid[:100, :100]
    inside[np.hypot(u - 50, v - 50) <= 20] = 1.0
    t = K.march_to_edge(inside, 50.0, 50.0, 1.0, 0.0, 40.0, 0.25)
    assert 19.5 < t < 21.0
    assert K.march_to_edge(inside, 5.0, 5.0, 1.0, 0.0, 40.0, 0.25) == -1.0
    ang = np.linspace(-1.2, 1.2, 60)  # an arc of a circle of radius 12 about (30, 40), facing +u
    boundary = np.column_stack([30 + 12 * np.cos(ang), 40 + 12 * np.sin(ang)])
    ok, cu, cv, r, au, av = K.fit_cap(boundary, 31.0, 40.5, 1.0, 0.0, 12.0)
    assert ok and cu == pytest.approx(30) and cv == pytest.approx(40) and r == pytest.approx(12)
    assert av == pytest.approx(0, abs=1e-9) and au > 0
    mid = K.circle_span_middle(boundary, cu, cv, r, 0.3, 0.5)
    assert mid == pytest.approx(0.0, abs=1e-9)


def test_end_distances_match_numpy():
    path = _wave(300)
    tip = np.array([105.0, 210.0])
    head, tail = K.end_distances(path, *tip, 30.0)
    arc = K.arc_lengths(path)
    d = np.linalg.norm(path - tip, axis=1)
    assert head == pytest.approx(d[arc <= 30].min()) and tail == pytest.approx(d[arc >= arc[-1] - 30].min())


def test_rope_scores_and_pixels_match_their_formula():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    b, g, r = (img[..., i].astype(int) for i in range(3))
    want = np.maximum(np.maximum(b, g), r) + 3 * np.minimum(r - b, 60)
    np.testing.assert_array_equal(pixel_kernels.rope_scores(img, 60.7), want)
    np.testing.assert_array_equal(pixel_kernels.rope_pixels(img, 60.7, 200.5), (want >= 200.5).astype(np.uint8))
    np.testing.assert_array_equal(pixel_kernels.rope_pixels(img, 60.7, 150.2), (want >= 150.2).astype(np.uint8))
    n_grid, n_pass = pixel_kernels.grid_pass_count(img, 60.7, 150.2, 8)
    assert (n_grid, n_pass) == (want[::8, ::8].size, int((want[::8, ::8] >= 150.2).sum()))


def test_grid_kernels_match_numpys_percentile_and_count_on_the_strided_grid():
    """The warm-background threshold reads percentiles of every 4th pixel's score: the histogram gives
    ``np.percentile``'s value bit for bit (its linear method), on noise, on near-constant images (every
    percentile a tie) and on sparse bright pixels; the 8-px count and the box mask are the full pass's."""
    rng = np.random.default_rng(3)
    for trial in range(300):
        h, w = (int(x) for x in rng.integers(1, 50, 2))
        img = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8), rng.integers(100, 103, (h, w, 3), dtype=np.uint8),
               np.where(rng.random((h, w, 1)) < 0.05, np.uint8(250), np.uint8(70)).repeat(3, 2)][trial % 3]
        max_warm, every = float(rng.choice([0.0, 40.0, 60.7, 255.0])), int(rng.integers(1, 6))
        pcts = [(50, 99.5), (0, 100), (12.3, 87.6, 99.9)][trial % 3]
        scores = pixel_kernels.rope_scores(np.ascontiguousarray(img[::every, ::every]), max_warm)
        got = pixel_kernels.grid_score_percentiles(img, max_warm, every, pcts)
        np.testing.assert_array_equal(got.view(np.int64), np.percentile(scores, pcts).view(np.int64))
        thr = float(rng.uniform(50, 400))
        assert pixel_kernels.grid_pass_count(img, max_warm, thr, every) == (scores.size, int((scores >= thr).sum()))
        y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
        y1, x1 = int(rng.integers(y0, h + 1)), int(rng.integers(x0, w + 1))
        np.testing.assert_array_equal(pixel_kernels.rope_pixels_box(img, max_warm, thr, y0, y1, x0, x1),
                                      pixel_kernels.rope_pixels(img, max_warm, thr)[y0:y1, x0:x1])


def test_a_warm_backgrounds_threshold_is_numpys_on_every_4th_pixel():
    """``segment``'s colour pass on a bright, warm background (a tenth of it passes the card's threshold)
    takes the threshold halfway between the median and the 99.5th percentile of every 4th pixel's score,
    as its NumPy definition does, and scores the image once with it."""
    from gripflow.datasets import load_card
    from gripflow.labelers.rope.nodes import RopeParams
    from gripflow.labelers.rope.segmentation import _rope_pixels

    params = RopeParams.from_card(load_card("rope-thin"))
    rng = np.random.default_rng(5)
    img = rng.integers(0, 40, (120, 160, 3), dtype=np.uint8) + np.array([60, 110, 150], np.uint8)  # warm, light
    img[40:60, 20:140] = (120, 180, 235)  # the rope
    scores = pixel_kernels.rope_scores(img, params.max_warm)
    assert (scores[::8, ::8] >= params.min_ropeness).mean() >= 0.1  # the case this is about
    p50, p99 = np.percentile(scores[::4, ::4], (50, 99.5))
    want = float((p50 + max(params.rope_ropeness, p99)) / 2)
    raw, core = _rope_pixels(img, params)
    np.testing.assert_array_equal(raw, (scores >= want).astype(np.uint8))
    assert core == (None if want >= params.core_ropeness else params.core_ropeness)
    cool = np.full_like(img, 30)
    raw, core = _rope_pixels(cool, params)  # a dark background keeps the card's threshold and its core
    assert not raw.any() and core == params.core_ropeness


def test_end_profile_averages_three_lines_of_the_score():
    img = np.zeros((40, 50, 3), np.uint8)
    img[..., 1] = np.arange(50, dtype=np.uint8)  # green rises along u: the score is its value
    prof = pixel_kernels.end_profile(img, 255.0, 10.0, 20.0, 1.0, 0.0, -2.0, 0.5, 9)
    np.testing.assert_allclose(prof, 10.0 + np.arange(-2.0, 2.5, 0.5))
    off = pixel_kernels.end_profile(img, 255.0, 1.0, 20.0, -1.0, 0.0, 0.0, 1.0, 5)  # runs off the left edge
    np.testing.assert_allclose(off, [1.0, 0.0, 0.0, 0.0, 0.0])


def test_red_pixels_match_opencvs_hsv_test_on_the_colour_cube():
    import cv2

    b, g, r = np.meshgrid(*(np.arange(0, 256, 5),) * 3, indexing="ij")
    colours = np.stack([b, g, r], -1).reshape(-1, 1, 3).astype(np.uint8)
    hsv = cv2.cvtColor(colours, cv2.COLOR_BGR2HSV)
    tol, s_min, v_min = 12, 120, 60
    want = cv2.bitwise_or(cv2.inRange(hsv, (0, s_min, v_min), (tol, 255, 255)),
                          cv2.inRange(hsv, (180 - tol, s_min, v_min), (180, 255, 255))) > 0
    got = pixel_kernels.red_pixels(colours, np.ones(colours.shape[:2], np.uint8), 0, 0, tol, s_min, v_min) > 0
    assert want.sum() > 1000
    np.testing.assert_array_equal(got, want)
    assert not pixel_kernels.red_pixels(colours, np.zeros(colours.shape[:2], np.uint8), 0, 0, tol, s_min, v_min).any()


def test_gaussian_smoothing_and_a_centring_pass_match_scipy():
    from scipy import ndimage

    x = np.random.default_rng(2).random((50, 2))
    np.testing.assert_allclose(K.gaussian_smooth2(x, 3.2), ndimage.gaussian_filter1d(x, 3.2, axis=0, mode="nearest"))
    np.testing.assert_allclose(K.gaussian_smooth(x[:, 0], 1.5), ndimage.gaussian_filter1d(x[:, 0], 1.5, mode="nearest"))
    inside = np.zeros((60, 120), np.float32)
    inside[20:32, :] = 1.0  # a straight band whose middle is row 25.5
    uv = np.column_stack([np.arange(10.0, 110.0, 2.0), np.full(50, 23.0)])
    moved, width, ok = K.centre_step(inside, uv, 12.0)
    assert ok and width == pytest.approx(12.0, abs=1e-6)
    np.testing.assert_allclose(moved[:, 1], 25.5, atol=1e-6)


def test_warm_up_leaves_every_kernel_cached():
    from gripflow.labelers.rope.warm import kernels_cached, warm_up

    assert warm_up() < 60.0
    assert kernels_cached()


def test_cross_sections_walk_agrees_with_sampling_every_step():
    # the walk out from each point stops at the first sample off the mask; sampling the whole reach
    # and searching it (the definition) must give the same edges, bit for bit
    import cv2

    rng = np.random.default_rng(3)
    inside = np.zeros((80, 120), np.uint8)
    cv2.polylines(inside, [np.round(_wave(60) * [0.3, 0.3] - [10, 40]).astype(np.int32)], False, 1, 9)
    inside = cv2.GaussianBlur(inside.astype(np.float32), (3, 3), 0)  # soft edges, fractional crossings
    on = np.argwhere(inside > 0.9)[:, ::-1]  # (u, v) of pixels well inside the band
    uv = np.vstack([on[rng.integers(0, len(on), 300)] + rng.uniform(-0.5, 0.5, (300, 2)),
                    np.column_stack([rng.uniform(0, 120, 100), rng.uniform(0, 80, 100)])])
    ang = rng.uniform(0, 2 * np.pi, 400)
    normal = np.column_stack([np.cos(ang), np.sin(ang)])
    reach = 9
    lo, hi = K.cross_sections(inside, uv, normal, reach)
    want_lo, want_hi = np.full(400, np.nan), np.full(400, np.nan)
    for k in range(400):
        vals = K.bilinear(inside, uv[k] + np.arange(-reach, reach + 1)[:, None] * normal[k])
        if vals[reach] < 0.5:
            continue
        j = reach
        while j > 0 and vals[j - 1] >= 0.5:
            j -= 1
        if j > 0:
            want_lo[k] = (j - 1 - reach) + (0.5 - vals[j - 1]) / max(vals[j] - vals[j - 1], 1e-6)
        j = reach
        while j < 2 * reach and vals[j + 1] >= 0.5:
            j += 1
        if j < 2 * reach:
            want_hi[k] = (j - reach) + (vals[j] - 0.5) / max(vals[j] - vals[j + 1], 1e-6)
    assert np.isfinite(lo).sum() > 50 and np.isnan(lo).sum() > 50  # both cases are exercised
    np.testing.assert_array_equal(lo, want_lo)
    np.testing.assert_array_equal(hi, want_hi)


def test_select_components_matches_opencvs_dilate_resize_and_pad():
    import cv2

    rng = np.random.default_rng(5)
    blocks = np.kron(rng.random((25, 33)) < 0.3, np.ones((4, 4), np.uint8))[:97, :130]  # many small pieces
    raw = (blocks & (rng.random((97, 130)) < 0.9)).astype(np.uint8)  # with specks missing
    small = cv2.resize(raw, (130 // 4, 97 // 4), interpolation=cv2.INTER_AREA)
    n, labels, _, _ = cv2.connectedComponentsWithStats(small, connectivity=8)
    assert n > 3
    for ids, right_edge in (([1], False), ([1, 3], True), (list(range(1, n)), False), (list(range(1, n)), True)):
        ys0, ys1, xs0 = 2, small.shape[0], 1
        xs1 = small.shape[1] if right_edge else small.shape[1] - 3
        y0, x0 = ys0 * 4, xs0 * 4
        # the last small row (and column, at the right edge) carries on to the image's edge (97 x 130 px)
        y1, x1 = raw.shape[0], raw.shape[1] if right_edge else xs1 * 4
        sel = cv2.dilate(np.isin(labels[ys0:ys1, xs0:xs1], ids).astype(np.uint8), np.ones((3, 3), np.uint8))
        up = cv2.resize(sel, ((xs1 - xs0) * 4, (ys1 - ys0) * 4), interpolation=cv2.INTER_NEAREST)
        up = np.pad(up, ((0, max(y1 - y0 - up.shape[0], 0)), (0, max(x1 - x0 - up.shape[1], 0))), mode="edge")
        want = (raw[y0:y1, x0:x1] > 0) & (up[:y1 - y0, :x1 - x0] > 0)
        got = pixel_kernels.select_components(raw, labels, np.array(ids, labels.dtype), ys0, ys1, xs0, xs1,
                                              y0, y1, x0, x1)
        np.testing.assert_array_equal(got, want)


def test_end_edge_offset_finds_a_blurred_ends_half_contrast():
    import cv2

    from gripflow.labelers.rope.centreline import _INSIDE_AT, _LAST_AT, _OUTSIDE_AT, _STEPS

    img = np.full((40, 80, 3), 40, np.uint8)
    img[:, :50] = (120, 170, 210)  # the rope up to column 49.5, the background after it
    img = cv2.GaussianBlur(img, (5, 5), 1.0)
    # from a guess 1.5 px inside the end, looking along +u: the edge is 1.5 px on
    t = pixel_kernels.end_edge_offset(img, 255.0, 48.0, 20.0, 1.0, 0.0, _STEPS, _INSIDE_AT, _OUTSIDE_AT, _LAST_AT)
    assert t == pytest.approx(1.0, abs=0.05)  # bounded to +1 px: the mask never ends that short of the rope
    t = pixel_kernels.end_edge_offset(img, 255.0, 50.5, 20.0, 1.0, 0.0, _STEPS, _INSIDE_AT, _OUTSIDE_AT, _LAST_AT)
    assert t == pytest.approx(-1.0, abs=0.1)
    # bit for bit the NumPy definition (refine_ends as it was written), from many starts and directions
    rng = np.random.default_rng(6)
    for _ in range(200):
        u, v = rng.uniform(44, 56), rng.uniform(15, 25)
        ang = rng.uniform(-0.6, 0.6)
        du, dv = np.cos(ang), np.sin(ang)
        got = pixel_kernels.end_edge_offset(img, 120.0, u, v, du, dv, _STEPS, _INSIDE_AT, _OUTSIDE_AT, _LAST_AT)
        s = np.arange(-4.0, 5.0 + 1e-9, 0.1)
        prof = pixel_kernels.end_profile(img, 120.0, u, v, du, dv, s[0], 0.1, len(s))
        inside = float(np.median(prof[(s >= -3.5) & (s <= -2.5)]))
        outside = float(np.median(prof[s >= 3.5]))
        want = np.nan
        if inside - outside >= 0.25 * max(abs(inside), 1.0):
            half = 0.5 * (inside + outside)
            above = np.flatnonzero((prof >= half) & (s <= 1.0))
            if len(above) and above.max() + 1 < len(s):
                k = int(above.max())
                want = min(max(s[k] + 0.1 * (prof[k] - half) / max(prof[k] - prof[k + 1], 1e-6), -2.5), 1.0)
        assert got == want or (np.isnan(got) and np.isnan(want))
    flat = np.full((40, 80, 3), 120, np.uint8)  # no contrast: no edge to move to
    assert np.isnan(pixel_kernels.end_edge_offset(flat, 255.0, 48.0, 20.0, 1.0, 0.0, _STEPS, _INSIDE_AT,
                                                  _OUTSIDE_AT, _LAST_AT))


def test_respace_kernel_matches_its_numpy_definition():
    # a path whose first and last looked-up points lie outside the calibration (NaN): their steps take
    # the nearest calibrated step's scale
    dense = resample_polyline(_wave(), 203)
    sub = np.r_[np.arange(0, 203, 4), 202]
    rng = np.random.default_rng(2)
    world = dense[sub] * 0.0005 * (1 + 0.05 * rng.random((len(sub), 1)))
    world[:2] = np.nan
    world[-1] = np.nan
    nodes, length, calibrated = K.respace_kernel(dense, sub, world, 16)
    dense_arc = K.arc_lengths(dense)
    step_px = np.linalg.norm(np.diff(dense[sub], axis=0), axis=1)
    step_m = np.linalg.norm(np.diff(world, axis=0), axis=1)
    good = np.isfinite(step_m) & (step_px > 0)
    idx = np.arange(len(step_px))
    scale = np.interp(idx, idx[good], step_m[good] / step_px[good])
    arc = np.interp(dense_arc, dense_arc[sub], np.concatenate([[0.0], np.cumsum(step_px * scale)]))
    targets = np.linspace(0.0, arc[-1], 16)
    want = np.column_stack([np.interp(targets, arc, dense[:, d]) for d in range(2)])
    np.testing.assert_array_equal(nodes, want)
    assert length == arc[-1] and calibrated
    _, none, calibrated = K.respace_kernel(dense, sub, np.full_like(world, np.nan), 16)
    assert np.isnan(none) and not calibrated  # nothing calibrated: no length


def _extend_end_definition(path, inside, reach):
    """extend_end as it was written in NumPy (math.hypot's correctly rounded norm): the definition."""
    import math

    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T))]
    j = min(max(int(np.searchsorted(arc, arc[-1] - reach)), 0), len(path) - 2)
    d = path[-1] - path[j]
    n = math.hypot(*d)
    if n == 0:
        return path
    d = d / n
    end = K.march_to_edge(inside, path[-1, 0], path[-1, 1], d[0], d[1], 4.0 * reach, 0.25)
    return np.vstack([path, path[-1] + d * end]) if end > 0.25 else path


def test_extend_end_and_close_ends_match_the_numpy_definition():
    import cv2

    from gripflow.labelers.rope.centreline import close_ends, extend_end

    inside8 = np.zeros((300, 440), np.uint8)
    path = _wave()  # u 100..400, v 150..250
    cv2.polylines(inside8, [np.round(path).astype(np.int32)], False, 1, 11)
    inside = cv2.GaussianBlur(inside8.astype(np.float32), (3, 3), 0)
    rng = np.random.default_rng(4)
    moved = 0
    for _ in range(300):  # both ends short of the mask's by random amounts, jittered off the centreline
        a, b = rng.integers(1, 4), rng.integers(1, 4)
        short = np.ascontiguousarray(resample_polyline(path[a:-b], 60) + rng.normal(0, 0.7, (60, 2)))
        reach = float(rng.uniform(3.0, 12.0))
        want = _extend_end_definition(short, inside, reach)
        np.testing.assert_array_equal(extend_end(short, inside, reach), want)
        moved += len(want) > len(short)
        # close_ends at a 1 px width (reach 3 px, no cap fits): the first end as the reversed path's last,
        # then the last end
        first = _extend_end_definition(np.ascontiguousarray(short[::-1]), inside, 3.0)[::-1]
        both = _extend_end_definition(np.ascontiguousarray(first), inside, 3.0)
        np.testing.assert_array_equal(close_ends(short.copy(), inside, inside8, 1.0), both)
    assert moved > 150  # the ends do move (the others reach no edge within 4 reaches)
    # a direction whose norm numba's hypot (the C library's) and Python's correctly rounded one give 1 ulp
    # apart: the new end must be the definition's, bit for bit
    disc = np.zeros((64, 64), np.uint8)
    cv2.circle(disc, (32, 32), 20, 1, -1)
    disc = cv2.GaussianBlur(disc.astype(np.float32), (5, 5), 0)
    p = np.array([[35.61929996847522, 32.367566915406925], [23.936474620020533, 28.212352308905462]])
    np.testing.assert_array_equal(extend_end(p, disc, 3.0), _extend_end_definition(p, disc, 3.0))
    assert extend_end(short, np.zeros_like(inside), 8.0) is short  # no mask ahead: the path itself
    one = np.array([[120.0, 200.0]])
    assert extend_end(one, inside, 8.0) is one  # a single point has no direction


def test_shrink4_is_inter_area_on_a_0_1_mask():
    import cv2

    rng = np.random.default_rng(8)
    # every 4x4 pattern of 0/1 once (2^16 blocks side by side), then masks of several densities
    codes = np.arange(1 << 16)
    blocks = ((codes[:, None] >> np.arange(16)) & 1).astype(np.uint8).reshape(-1, 4, 4)
    every = blocks.reshape(256, 256, 4, 4).transpose(0, 2, 1, 3).reshape(1024, 1024)
    for raw in [every] + [(rng.random((120, 160)) < p).astype(np.uint8) for p in (0.1, 0.5, 0.9)]:
        want = cv2.resize(raw, (raw.shape[1] // 4, raw.shape[0] // 4), interpolation=cv2.INTER_AREA)
        np.testing.assert_array_equal(pixel_kernels.shrink4(raw), want)


def test_components_are_opencvs_default_and_centroids_the_pixels_means():
    import cv2

    from gripflow.labelers.rope.cleanup import components

    rng = np.random.default_rng(9)
    for trial in range(60):
        h, w = rng.integers(1, 120, 2)
        mask = (rng.random((h, w)) < rng.uniform(0.05, 0.7)).astype(np.uint8)
        n, labels, stats, centroids = components(mask)
        d_n, d_labels, d_stats, d_centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        assert n == d_n
        np.testing.assert_array_equal(labels, d_labels)
        np.testing.assert_array_equal(stats, d_stats)
        np.testing.assert_array_equal(centroids[1:], d_centroids[1:])
        for k in range(1, min(n, 6)):  # find_tip's tape centre: exactly the mean of the pixels' coordinates
            rc = np.argwhere(labels == k)
            assert (centroids[k, 0], centroids[k, 1]) == (rc[:, 1].mean(), rc[:, 0].mean())


def test_float32_percentile_and_median_are_numpys_value_for_value():
    """The half-width and width read from the distance transform: the compiled selection and float32
    arithmetic give ``np.percentile`` and ``np.median``'s float32 bit for bit, on many repeated values (as a
    distance transform has), on random ones, on one value and on the ends of the range."""
    import cv2

    from gripflow.labelers.rope.order_stats import median_f32, percentile_f32

    rng = np.random.default_rng(7)
    mask = np.zeros((120, 160), np.uint8)
    cv2.polylines(mask, [np.array([[10, 10], [80, 110], [150, 20]], np.int32)], False, 1, 11)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
    cases = [dist[mask > 0], np.float32([3.5])]
    cases += [rng.random(int(rng.integers(1, 300))).astype(np.float32) for _ in range(200)]
    cases += [(rng.integers(0, 6, int(rng.integers(1, 300))) * np.float32(1.4)).astype(np.float32) for _ in range(200)]
    for v in cases:
        for q in (90, 50, 0, 100, 99.5, 33.3):
            want = np.percentile(v, q)
            got = percentile_f32(v, q)
            assert type(got) is type(want) and got.tobytes() == want.tobytes(), (q, len(v))
        want = np.median(v)
        got = median_f32(v)
        assert type(got) is type(want) and got.tobytes() == want.tobytes(), len(v)


def test_the_border_list_thinning_is_skimages_skeleton_pixel_for_pixel():
    """The labeller's skeleton (:mod:`gripflow.labelers.rope.thin_kernel`) visits only the pixels that can
    still go, with a table found by search: on random masks (other than the search's), on ragged rope-like
    drawings with pin holes, on blobs and on solid blocks, it is skimage's skeleton exactly."""
    import cv2
    from skimage.morphology import skeletonize as skimage_skeletonize

    from gripflow.labelers.rope.thin_kernel import skeletonize

    rng = np.random.default_rng(2027)
    for trial in range(400):
        h, w = (int(x) for x in rng.integers(3, 70, 2))
        kind = trial % 4
        if kind == 0:
            mask = rng.random((h, w)) < rng.uniform(0.2, 0.95)
        elif kind == 1:
            draw = np.zeros((h, w), np.uint8)
            pts = rng.integers(0, [w, h], (int(rng.integers(2, 6)), 2)).astype(np.int32)
            cv2.polylines(draw, [pts], False, 1, int(rng.integers(1, 14)))
            mask = (draw > 0) & (rng.random((h, w)) > rng.uniform(0.0, 0.05))
        elif kind == 2:
            seeds = (rng.random((h, w)) < 0.05).astype(np.uint8)
            mask = cv2.dilate(seeds, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))) > 0
        else:
            mask = np.ones((h, w), bool)
        np.testing.assert_array_equal(skeletonize(mask), skimage_skeletonize(mask), err_msg=f"trial {trial}")
    assert skeletonize(np.zeros((4, 5), np.uint8)).shape == (4, 5) and not skeletonize(np.zeros((4, 5))).any()
    with pytest.raises(ValueError, match="must be"):
        skeletonize(np.zeros((2, 2, 2)))


def test_a_rope_image_that_is_not_8_bit_is_refused_with_the_fix():
    from gripflow.datasets import load_card
    from gripflow.labelers.rope.nodes import RopeParams, label_frame

    params = RopeParams.from_card(load_card("rope-standard"))
    with pytest.raises(ValueError, match="uint8.*uint16.*convert"):
        label_frame(np.zeros((48, 64, 3), np.uint16), params)
    assert not label_frame(np.zeros((48, 64, 3), np.uint8), params).ok  # an empty 8-bit frame is only flagged
