"""The compiled per-tick kernels against their numpy / Python oracles: the same numbers, not merely close ones.

Vision: core/sensing/vision/kernels.py against tests/vision_reference.py (render_stack + stack_moments, the numpy
path the 1 kHz loop ran before it was compiled), with pixel noise and quantisation as in a trial.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from vision_reference import render_stack, stack_moments

from batbot.core.sensing.vision.config import VisionConfig
from batbot.core.sensing.vision.kernels import (
    BLOB_COLUMNS,
    LAYOUT_COLUMNS,
    layout_windows,
    render_windows,
    unit_rays,
    window_moments,
)


def camera_point(cfg: VisionConfig, u: float, v: float, dist: float) -> tuple[float, float, float]:
    """Camera-frame point at `dist` m whose projection is (u, v) px."""
    f, c = cfg.focal_px, cfg.principal_point
    ray = np.array([(u - c) / f, (v - c) / f, 1.0])
    return tuple(dist * ray / np.linalg.norm(ray))


def compiled_frame(cfg: VisionConfig, points, noise_seed: int, quantise: bool = True):
    """Both cameras through the compiled kernels as StereoVision runs them: (stack or None, origins, blobs)."""
    n, f, c = cfg.image_size, cfg.focal_px, cfg.principal_point
    bg, ball = cfg.background_level, cfg.ball_level
    cams = np.array([p if p is not None else (0.0, 0.0, 1.0) for p in points], float)
    sees = np.array([p is not None for p in points])
    layout = np.zeros((2, LAYOUT_COLUMNS))
    k, h, w = layout_windows(cams, sees, f, c, n, cfg.ball_radius, bg, ball - bg, layout)
    if k == 0:
        return None, [None, None], [None, None]
    noise = np.zeros(k * h * w)
    if cfg.pixel_noise_sd > 0:
        np.random.default_rng(noise_seed).standard_normal(out=noise)
    stack = np.zeros((k, h, w))
    render_windows(layout, h, w, unit_rays(n, f), noise.reshape(k, h, w), cfg.pixel_noise_sd, bg, ball,
                   float(2**cfg.bit_depth - 1), quantise, stack)
    blobs = np.zeros((2, BLOB_COLUMNS))
    window_moments(layout, h, w, stack, cfg.threshold, cfg.moments == "grey", bg, n, np.zeros((h, w), bool),
                   np.zeros((h, w), bool), blobs)
    origins = [(int(layout[i, 0]), int(layout[i, 2])) if layout[i, -1] else None for i in range(2)]
    out = []
    for i, origin in enumerate(origins):
        count, m00, m10, m01, partial, found = blobs[i].tolist()
        if origin is None or not found or count < cfg.min_pixels or m00 <= 0.0:
            out.append(None)
        else:
            out.append((int(count), origin[0] + m10 / m00, origin[1] + m01 / m00, bool(partial)))
    return stack, origins, out


pixels = st.floats(-60.0, 190.0)
distances = st.floats(0.25, 6.0)


@settings(max_examples=300, deadline=None)
@given(u=st.tuples(pixels, pixels), v=st.tuples(pixels, pixels), dist=st.tuples(distances, distances),
       hidden=st.sampled_from([(False, False), (True, False), (False, True), (True, True)]),
       noise_sd=st.sampled_from([0.0, 2.0, 8.0]), moments=st.sampled_from(["grey", "binary"]),
       seed=st.integers(0, 2**32 - 1))
def test_the_compiled_vision_gives_the_numpy_oracles_pixels_and_blobs_bit_for_bit(u, v, dist, hidden, noise_sd,
                                                                                  moments, seed):
    """Centres from the image centre to far off it (partial and missing blobs, other window sizes), one camera
    or both or none, with the trial's noise and quantisation: the same window origins, the same 8-bit pixels
    and the same blobs (count, partial, and the centroid to the last bit)."""
    cfg = VisionConfig(pixel_noise_sd=noise_sd, moments=moments)
    points = [None if hidden[i] else camera_point(cfg, u[i], v[i], dist[i]) for i in range(2)]
    ref_stack, ref_origins = render_stack(cfg, points, np.random.default_rng(seed) if noise_sd else None)
    stack, origins, blobs = compiled_frame(cfg, points, seed)
    assert origins == ref_origins
    if ref_stack is None:
        assert stack is None
        return
    assert np.array_equal(stack, ref_stack)
    assert blobs == stack_moments(cfg, ref_stack, ref_origins)


@settings(max_examples=100, deadline=None)
@given(u=st.tuples(pixels, pixels), v=st.tuples(pixels, pixels), dist=st.tuples(distances, distances))
def test_without_quantisation_the_compiled_pixels_agree_to_float_rounding(u, v, dist):
    """Unquantised grey levels (no rint to hide a rounding): equal to ~1e-9 grey levels (acos near 1 turns one
    ulp of cos gamma into that much), and the rim skipped by the clip shortcut is the same as computed."""
    cfg = VisionConfig(pixel_noise_sd=0.0)
    points = [camera_point(cfg, u[i], v[i], dist[i]) for i in range(2)]
    ref_stack, ref_origins = render_stack(cfg, points, None, quantise=False)
    stack, origins, _ = compiled_frame(cfg, points, 0, quantise=False)
    assert origins == ref_origins
    if ref_stack is not None:
        assert np.allclose(stack, ref_stack, rtol=0.0, atol=1e-7)


def test_a_ball_behind_or_beside_both_cameras_renders_nothing():
    cfg = VisionConfig()
    assert compiled_frame(cfg, [(0.0, 0.0, -2.0), camera_point(cfg, 400.0, 63.5, 2.0)], 1)[0] is None


@pytest.mark.parametrize("moments", ["grey", "binary"])
def test_a_blob_on_the_image_border_is_partial_in_both_paths(moments):
    cfg = VisionConfig(pixel_noise_sd=0.0, moments=moments)
    points = [camera_point(cfg, 127.0, 63.5, 2.0), camera_point(cfg, 63.5, 0.0, 2.0)]
    _, _, blobs = compiled_frame(cfg, points, 0)
    assert all(b is not None and b[3] for b in blobs)
    assert blobs == stack_moments(cfg, *render_stack(cfg, points, None))


# ---- estimators ------------------------------------------------------------------------------------------------

def measurement_stream(seed: int, n: int, outlier_rate: float, gap_rate: float):
    """(t, position) of a noisy 7 m/s throw at 1 kHz with dropped frames and outliers (some in a row: the gate's
    reacquisition)."""
    rng = np.random.default_rng(seed)
    t, out = 0.0, []
    p0, v0 = np.array([2.1, -0.9, 0.4]), np.array([-7.0, 0.1, 1.0])
    for _ in range(n):
        t += 0.001 * (1 + int(rng.random() < gap_rate) * int(rng.integers(1, 6)))
        p = p0 + v0 * t + np.array([0.0, 0.0, -4.9]) * t * t + rng.normal(0.0, 0.002, 3)
        if rng.random() < outlier_rate:
            p = p + rng.normal(0.0, 0.3, 3)
        out.append((round(t, 6), p))
    return out


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 250), outlier_rate=st.sampled_from([0.0, 0.05, 0.4]),
       gap_rate=st.sampled_from([0.0, 0.2]), plane=st.sampled_from([0.33, 0.5]))
def test_the_compiled_rls_is_the_plain_python_rls_bit_for_bit(seed, n, outlier_rate, gap_rate, plane):
    """Every update's gate decision and every prediction (point, time, sigmas, confidence) equal to the last bit."""
    from estimation_reference import PaperRLS as ReferenceRLS

    from batbot.core.sensing.estimation import EstimatorConfig, PaperRLS

    cfg = EstimatorConfig(kind="rls")
    est, ref = PaperRLS(cfg), ReferenceRLS(cfg)
    for t, p in measurement_stream(seed, n, outlier_rate, gap_rate):
        assert est.update(t, p) == ref.update(t, p)
        a, b = est.predict_crossing(t, plane), ref.predict_crossing(t, plane)
        assert (a is None) == (b is None)
        if a is not None:
            assert np.array_equal(a.point, b.point) and np.array_equal(a.sigma, b.sigma)
            assert (a.time_to_hit, a.sigma_time, a.samples, a.confident) == (b.time_to_hit, b.sigma_time, b.samples,
                                                                             b.confident)
    assert (est.rejected, est.reacquired) == (ref.rejected, ref.reacquired)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 250), outlier_rate=st.sampled_from([0.0, 0.05, 0.4]),
       gap_rate=st.sampled_from([0.0, 0.2]))
def test_the_compiled_kalman_is_the_filterpy_kalman_to_rounding(seed, n, outlier_rate, gap_rate):
    """The same gate decisions; states, covariances and predictions within 1e-9 relative (the matrix products
    summed in another order than BLAS's)."""
    from estimation_reference import DragKalman as ReferenceKalman

    from batbot.core.sensing.estimation import DragKalman, EstimatorConfig
    from batbot.core.world.ball import BallConfig

    cfg, ball = EstimatorConfig(kind="kalman"), BallConfig()
    est, ref = DragKalman(cfg, ball), ReferenceKalman(cfg, ball)
    for t, p in measurement_stream(seed, n, outlier_rate, gap_rate):
        assert est.update(t, p) == ref.update(t, p)
        if ref.started:
            np.testing.assert_allclose(est.x, ref.ekf.x, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(est.P, ref.ekf.P, rtol=1e-9, atol=1e-15)
        a, b = est.predict_crossing(t, 0.33), ref.predict_crossing(t, 0.33)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_allclose(a.point, b.point, rtol=1e-9)
            np.testing.assert_allclose(a.sigma, b.sigma, rtol=1e-9, atol=1e-15)
            assert a.time_to_hit == pytest.approx(b.time_to_hit, rel=1e-9)
            assert (a.samples, a.confident) == (b.samples, b.confident)
