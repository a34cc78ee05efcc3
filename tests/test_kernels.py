"""The compiled per-tick kernels against their numpy / Python oracles: the same numbers where the operations are
the same, within a stated rounding bound where they are not (a sum in another order, libm against CPython).

Vision: core/sensing/vision/frame_pipeline.py against tests/vision_reference.py (render_stack + stack_moments, the numpy
path the 1 kHz loop ran before it was compiled), with pixel noise and quantisation as in a trial. Estimators:
core/sensing/filter_updates.py against tests/estimation_reference.py. The trial's statistics
(core/experiments/tick_statistics.py) against their plain-Python version, kept below. The planner's polynomial path
(core/planning/polynomial_tick.py) against the numpy lines it replaced (the hand's IK against tests/ik_reference.py is
in tests/test_robot_ik.py).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from vision_reference import render_stack, stack_moments

from batbot.core.experiments import stepping, trial, trial_stats
from batbot.core.planning.generators import TICK
from batbot.core.planning.planner import Phase
from batbot.core.sensing.vision.config import VisionConfig
from batbot.core.sensing.vision.frame_pipeline import (
    BLOB_COLUMNS,
    HEAD_COLUMNS,
    LAYOUT_COLUMNS,
    PAN,
    TILT,
    expose_layout,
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


@settings(max_examples=200, deadline=None)
@given(ball=st.tuples(st.floats(-1.0, 4.0), st.floats(-1.5, 1.5), st.floats(-1.0, 1.5)),
       heads=st.lists(st.floats(-3.2, 3.2), min_size=4, max_size=4), hidden=st.booleans(),
       blind=st.tuples(st.booleans(), st.booleans()))
def test_the_compiled_exposure_layout_is_the_camera_transform_then_the_layout_bit_for_bit(ball, heads, hidden,
                                                                                          blind):
    """expose_layout (StereoVision.expose's one call) against geometry.world_to_camera per head that sees the ball,
    then layout_windows: the same camera-frame points, the same layout, the same common window size."""
    from batbot.core.sensing.vision.geometry import world_to_camera

    cfg = VisionConfig()
    n, f, c, bg, contrast = cfg.image_size, cfg.focal_px, cfg.principal_point, cfg.background_level, \
        cfg.ball_level - cfg.background_level
    mounts = np.array([cam.position for cam in cfg.cameras], float)
    head_rows = np.zeros((2, HEAD_COLUMNS))
    head_rows[:, PAN], head_rows[:, TILT] = heads[0::2], heads[1::2]
    cams, sees, layout = np.zeros((2, 3)), np.zeros(2, bool), np.zeros((2, LAYOUT_COLUMNS))
    got = expose_layout(*ball, hidden, *blind, head_rows, mounts, f, c, n, cfg.ball_radius, bg, contrast, cams, sees,
                        layout)
    ref_cams, ref_sees, ref_layout = np.zeros((2, 3)), np.zeros(2, bool), np.zeros((2, LAYOUT_COLUMNS))
    for i in range(2):
        ref_sees[i] = not (hidden or blind[i])
        if ref_sees[i]:
            ref_cams[i] = world_to_camera(tuple(mounts[i]), heads[2 * i], heads[2 * i + 1], ball)
    assert got == layout_windows(ref_cams, ref_sees, f, c, n, cfg.ball_radius, bg, contrast, ref_layout)
    assert cams.tobytes() == ref_cams.tobytes() and sees.tolist() == ref_sees.tolist()
    assert layout.tobytes() == ref_layout.tobytes()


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
    """Every update's gate decision and every prediction (point, time, time sigma, confidence) equal to the last bit;
    the point's sigmas within 1 ulp: the kernel squares by x * x where the reference's x ** 2 is libm's pow(x, 2),
    and the two round apart now and then (found by this test: seed 5145, n 151)."""
    from estimation_reference import PaperRLS as ReferenceRLS

    from batbot.core.sensing.estimation import PaperRLS
    from batbot.core.sensing.estimator_config import EstimatorConfig

    cfg = EstimatorConfig(kind="rls")
    est, ref = PaperRLS(cfg), ReferenceRLS(cfg)
    for t, p in measurement_stream(seed, n, outlier_rate, gap_rate):
        assert est.update(t, p) == ref.update(t, p)
        a, b = est.predict_crossing(t, plane), ref.predict_crossing(t, plane)
        assert (a is None) == (b is None)
        if a is not None:
            assert np.array_equal(a.point, b.point)
            np.testing.assert_array_max_ulp(a.sigma, b.sigma, maxulp=1)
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

    from batbot.core.sensing.estimation import DragKalman
    from batbot.core.sensing.estimator_config import EstimatorConfig
    from batbot.core.world.ball_config import BallConfig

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
            np.testing.assert_allclose(a.time_to_hit, b.time_to_hit, rtol=1e-9)  # (NaN equal to NaN: a diverged filter)
            assert (a.samples, a.confident) == (b.samples, b.confident)


@settings(max_examples=200, deadline=None)
@given(dt=st.floats(1e-6, 0.1), accel_sigma=st.floats(0.0, 100.0), bias_sigma=st.floats(0.0, 100.0))
def test_the_compiled_process_noise_is_the_numpy_one_bit_for_bit(dt, accel_sigma, bias_sigma):
    """Q built in place by the kernel, entry for entry the numpy build it replaced (the reference's), zeros included:
    the filter's predict then gets the same Q whatever the step (a frame drop makes a 2 ms one)."""
    from estimation_reference import process_noise

    from batbot.core.sensing.estimator_config import EstimatorConfig
    from batbot.core.sensing.filter_updates import ekf_process_noise

    cfg = EstimatorConfig(kind="kalman", process_accel_sigma=accel_sigma, bias_accel_sigma=bias_sigma)
    q = np.full((9, 9), np.nan)  # stale contents must not survive
    ekf_process_noise(dt, accel_sigma**2, bias_sigma**2, q)
    expected = process_noise(dt, cfg)
    assert np.array_equal(q, expected) and np.array_equal(np.signbit(q), np.signbit(expected))


@settings(max_examples=200, deadline=None)
@given(t0=st.floats(0.0, 1.0), gap=st.floats(0.0, 0.05), sigma=st.floats(1e-4, 1.0),
       p0=arrays(np.float64, 3, elements=st.floats(-5.0, 5.0)), p1=arrays(np.float64, 3, elements=st.floats(-5.0, 5.0)))
def test_the_compiled_kalman_start_is_the_numpy_one_bit_for_bit(t0, gap, sigma, p0, p1):
    """The first (x, P) from two measurements (a gap below 1 ms counts as 1 ms), as the numpy build it replaced."""
    from estimation_reference import start_state

    from batbot.core.sensing.estimation import DragKalman
    from batbot.core.sensing.estimator_config import EstimatorConfig
    from batbot.core.world.ball_config import BallConfig

    cfg = EstimatorConfig(kind="kalman", measurement_sigma=sigma)
    kf = DragKalman(cfg, BallConfig())
    kf.x[:], kf.P[:] = np.nan, np.nan  # stale contents must not survive
    kf.update(t0, p0)
    kf.update(t0 + gap, p1)
    x, p = start_state(t0, p0, t0 + gap, p1, cfg)
    assert kf.started and np.array_equal(kf.x, x) and np.array_equal(kf.P, p)
    assert np.array_equal(kf.R, np.eye(3) * sigma**2)


# ---- the trial's running statistics ---------------------------------------------------------------------------

class ReferenceStats:
    """The trial's running figures in plain Python (trial_stats.TrialStats before it was compiled)."""

    def __init__(self, robot):
        self.tau_max = robot.limits.torque_max
        self._peak_tau_ratio = [0.0] * 4
        self.peak_tau_rate = 0.0  # N m/s, max over joints of |d tau / dt| of the applied torque before contact
        self.prev_tau: list[float] | None = None
        self.prev_qdd: list[float] | None = None
        self.jerk_sq = 0.0
        self.track_sq = 0.0
        self.swing_ticks = 0
        self.min_gap = math.inf
        self.peak_bat_speed = 0.0  # m/s during the swing
        self.bat_speed_at_impact = math.nan  # m/s of the planned contact point at the planned impact
        self._commands: deque = deque(maxlen=3)  # (t, q_d, qd_d, qdd_d) of the last three ticks
        self.torque_rate_jump = {"start": math.nan, "impact": math.nan}  # N m/s, see _torque_rate_jump

    @property
    def peak_tau_ratio(self) -> np.ndarray:
        """(4,) peak |tau| / tau_max per joint."""
        return np.array(self._peak_tau_ratio)

    def update(self, t, cmd, state, gap, planner, robot, touched: bool = False) -> None:
        """One tick's figures; `touched`: the ball has hit the bat (its knock is not the controller's torque
        rate, which is taken until then)."""
        self.min_gap = min(self.min_gap, gap)
        if planner.phase in (Phase.WAITING, Phase.SWING) or t <= planner.planned_impact + 1.5 * TICK:
            self._commands.append((t, cmd.q.copy(), cmd.qd.copy(), cmd.qdd.copy()))
        if planner.swing_start is not None:
            for name, at in (("start", planner.swing_start), ("impact", planner.planned_impact)):
                if abs(t - at - TICK) < TICK / 2 and len(self._commands) == 3:
                    self.torque_rate_jump[name] = trial_stats.torque_rate_jump(robot, self._commands)
        tau = state.tau.tolist()
        peak = self._peak_tau_ratio
        for j in range(4):
            peak[j] = max(peak[j], abs(tau[j]) / self.tau_max[j])
        if self.prev_tau is not None and not touched:
            rate = max(abs(a - b) for a, b in zip(tau, self.prev_tau, strict=True)) / TICK
            self.peak_tau_rate = max(self.peak_tau_rate, rate)
        self.prev_tau = tau
        phase = planner.phase
        at_impact = phase is Phase.FOLLOW_THROUGH and math.isnan(self.bat_speed_at_impact)
        if phase is Phase.SWING or at_impact:  # speed of the planned contact point on the bat, measured state
            v = robot.bat_jacobian(state.q, cmd.q5)[:, :4] @ state.qd
            speed = math.sqrt(float(v @ v))
            if at_impact:
                self.bat_speed_at_impact = speed
                return
            self.peak_bat_speed = max(self.peak_bat_speed, speed)
            qdd = cmd.qdd.tolist()
            if self.prev_qdd is not None:
                self.jerk_sq += sum(((a - b) / TICK) ** 2 for a, b in zip(qdd, self.prev_qdd, strict=True))
            self.prev_qdd = qdd
            self.track_sq += sum((a - b) ** 2 for a, b in zip(cmd.q.tolist(), state.q.tolist(), strict=True))
            self.swing_ticks += 1


COMPILED_STATS = trial.TrialStats


class _BothStats:
    """The compiled statistics and the reference fed the same ticks of a real trial."""

    instances: list = []

    def __init__(self, robot):
        self.compiled, self.reference = COMPILED_STATS(robot), ReferenceStats(robot)
        _BothStats.instances.append(self)

    def update(self, *args, **kwargs):
        self.compiled.update(*args, **kwargs)
        self.reference.update(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self.compiled, name)


@pytest.mark.parametrize(("variant", "estimator"), [("quintic", "rls"), ("septic", "kalman"), ("ruckig", "rls")])
def test_the_compiled_trial_statistics_are_the_plain_python_ones_bit_for_bit(monkeypatch, variant, estimator):
    """Real trials (a batted ball and others) with both bookkeepings side by side: every figure equal (the bat speed,
    from Robot.bat_point_speed's compiled product against the reference's numpy Jacobian, to rounding)."""
    from batbot.core.config import load_config
    from batbot.core.throws.aiming import generate_throws
    from batbot.core.world.robot import Robot

    config = load_config().with_fields({"planner.variant": variant, "estimator.kind": estimator})
    robot = Robot(config.robot_profile)
    monkeypatch.setattr(_BothStats, "instances", [])
    monkeypatch.setattr(stepping, "TrialStats", _BothStats)
    for row in generate_throws(config.throws, config.ball, 3, 11).to_dict("records"):
        trial.run_trial(config, robot, trial.Throw.from_row(row), 11)
    assert len(_BothStats.instances) == 3
    for both in _BothStats.instances:
        c, r = both.compiled, both.reference
        assert c.swing_ticks == r.swing_ticks > 0
        for name in ("min_gap", "peak_tau_rate", "jerk_sq", "track_sq"):
            assert getattr(c, name) == getattr(r, name), name
        # the bat speed comes from the compiled Jacobian product (Robot.bat_point_speed): equal to rounding
        assert c.peak_bat_speed == pytest.approx(r.peak_bat_speed, rel=1e-13)
        np.testing.assert_allclose(c.bat_speed_at_impact, r.bat_speed_at_impact, rtol=1e-13)
        assert np.array_equal(c.peak_tau_ratio, r.peak_tau_ratio)
        assert c.torque_rate_jump == r.torque_rate_jump


# ---- the planner's per-tick dynamics check ----------------------------------------------------------------------

def _check_limits(scale, weights, q_min, q_max, v_step, fraction, peaks, mins, gravity):
    """A check's limits record (dynamics_check.limits_dtype) of these numbers."""
    from batbot.core.planning.dynamics_check import limits_dtype

    limits = np.zeros(1, limits_dtype(4))
    rec = limits[0]
    rec["scale"], rec["j23"], rec["q_min"], rec["q_max"], rec["v_step"] = scale, weights, q_min, q_max, v_step
    rec["fraction"], rec["peak_rows"], rec["min_margin"], rec["gravity"] = fraction, peaks, mins, gravity
    return limits


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 12), spread=st.sampled_from([0.1, 1.0, 3.0]),
       with_step=st.booleans(), record=st.booleans())
def test_the_compiled_check_is_the_numpy_lines(robot, seed, k, spread, with_step, record):
    """DynamicsChecker.check_many's common case (dynamics_check.check_samples), against pin.rnea and the numpy lines
    it replaced (|qd| / omega_max, |tau| / tau_max, rows @ J2/J3 weights, np.minimum margins, the running peaks and
    the verdict): the torques pin.rnea's to rounding (1e-12 of the sample's largest), the usage rows of those torques
    bit for bit but for the J2/J3 share within 1 ulp (numpy's matrix product may fuse the multiply-add; the loop
    rounds the product). A check not recorded leaves the peaks alone; nothing is written beyond the samples."""
    import pinocchio as pin

    from batbot.core.planning.dynamics_check import check_samples, rnea_model, rnea_work

    rng = np.random.default_rng(seed)
    q_min, q_max = np.array([-2.6, -2.0, -2.8, -0.9]), np.array([2.6, 2.0, 2.8, 3.1])
    values = np.full((k, 16), np.nan)  # the q, qd, qdd and jerk blocks, as the planner passes them
    values[:, :4], values[:, 4:8] = rng.normal(0, spread, (k, 4)), rng.normal(0, 4 * spread, (k, 4))
    values[:, 8:12] = rng.normal(0, 30 * spread, (k, 4))
    q, qd, qdd = values[:, :4], values[:, 4:8], values[:, 8:12]
    scale = 1.0 / np.array([2.0, 2.0, 4.0, 4.0, 60.0, 60.0, 45.0, 30.0])
    weights = np.zeros(8)
    weights[5:7] = (0.9, 1.1)
    q_prev = q[0] + rng.normal(0, 0.004, 4) if with_step else q[0].copy()
    v_step, dt, fraction = 0.9 * np.array([2.0, 2.0, 4.0, 4.0]), 0.001, 0.9
    peaks, mins = rng.uniform(0, 1, 9), rng.uniform(0, 1, 4)
    joints, gravity = rnea_model(robot.model)
    limits = _check_limits(scale, weights, q_min, q_max, v_step, fraction, peaks, mins, gravity)
    scratch = np.full((k + 2, 17), np.nan)
    fine = check_samples(joints, limits, values, k, q_prev, dt, record, scratch, rnea_work(4))
    tau, rows, margin = scratch[:, :4], scratch[:, 4:13], scratch[:, 13:17]
    pin_tau = np.array([pin.rnea(robot.model, robot.data, q[i].copy(), qd[i].copy(), qdd[i].copy()) for i in range(k)])
    np.testing.assert_allclose(tau[:k], pin_tau, rtol=0, atol=1e-12 * max(1.0, np.abs(pin_tau).max()))
    ref = np.empty((k, 9))
    ref[:, :4], ref[:, 4:8] = qd, tau[:k]
    np.abs(ref[:, :8], out=ref[:, :8])
    ref[:, :8] *= scale
    ref[:, 8] = ref[:, :8] @ weights
    ref_margin = np.minimum(q - q_min, q_max - q)
    step_fine = all(abs(a - b) <= 0.9 * v * dt for a, b, v in zip(q[0], q_prev, [2.0, 2.0, 4.0, 4.0], strict=True))
    assert np.array_equal(rows[:k, :8], ref[:, :8]) and np.array_equal(margin[:k], ref_margin)
    np.testing.assert_array_max_ulp(rows[:k, 8], ref[:, 8], maxulp=1)
    assert np.isnan(scratch[k:]).all()  # nothing written beyond the samples
    new_peaks, new_mins = limits[0]["peak_rows"], limits[0]["min_margin"]
    if record:
        np.testing.assert_array_max_ulp(new_peaks, np.maximum(peaks, ref.max(axis=0)), maxulp=1)
        assert np.array_equal(new_mins, np.minimum(mins, ref_margin.min(axis=0)))
    else:
        assert np.array_equal(new_peaks, peaks) and np.array_equal(new_mins, mins)
    assert fine == (step_fine and ref.max() <= fraction and ref_margin.min() >= 0.0)


def test_the_compiled_check_refuses_buffers_without_room(robot):
    """Scratch with fewer rows than samples, or values without the q, qd, qdd columns, are refused, not overrun."""
    from batbot.core.planning.dynamics_check import check_samples, rnea_model, rnea_work

    joints, gravity = rnea_model(robot.model)
    ones = np.ones(8)
    limits = _check_limits(ones, ones, -ones[:4], ones[:4], ones[:4], 0.9, np.zeros(9), np.zeros(4), gravity)
    values = np.zeros((3, 12))
    with pytest.raises(ValueError, match="room for every sample"):
        check_samples(joints, limits, values, 3, values[0, :4], 0.001, True, np.zeros((2, 17)), rnea_work(4))
    with pytest.raises(ValueError, match="room for every sample"):
        check_samples(joints, limits, values[:, :8], 3, values[0, :4], 0.001, True, np.zeros((3, 17)), rnea_work(4))


# ---- the planner's polynomial path ------------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), septic=st.booleans(), k=st.integers(1, 12), n=st.integers(1, 5))
def test_the_compiled_polynomial_evaluation_is_numpys_power_product_to_rounding(seed, septic, k, n):
    """Polynomial.evaluate and .jerk (core/planning/polynomial_tick.py, power_values) against the numpy line they ran
    before, the powers of t times the (m, 4n) stack in BLAS: within the rounding bound 4 m eps sum |c_i t^i| per entry
    (each sum rounds within m eps of it, and the loop's t^i by repeated products within m eps of numpy's pow); a scalar
    time gives the array path's first row exactly."""
    from batbot.core.planning.polynomials import Quintic, Septic

    rng = np.random.default_rng(seed)
    m = 8 if septic else 6
    tb = float(rng.uniform(0.05, 1.0))
    coeffs = rng.normal(0.0, 1.0, (m, n)) * 10.0 ** rng.uniform(-2.0, 4.0, (m, 1))
    poly = (Septic if septic else Quintic)(coeffs, tb)
    times = rng.uniform(-0.1, 1.5 * tb, k)
    powers = times[:, None] ** np.arange(float(m))
    ref = powers @ poly._stack
    bound = 4 * m * np.finfo(float).eps * (np.abs(powers) @ np.abs(poly._stack))
    q, qd, qdd = poly.evaluate(times)
    got = np.concatenate((q, qd, qdd, poly.jerk(times)), axis=1)
    assert np.all(np.abs(got - ref) <= bound)
    for a, b in zip(poly.evaluate(float(times[0])), (q[0], qd[0], qdd[0]), strict=True):
        assert np.array_equal(a, b)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), septic=st.booleans(), n=st.integers(1, 5))
def test_the_compiled_retarget_is_the_numpy_shift_bit_for_bit(seed, septic, n):
    """Polynomial.retarget's new stack (shifted_stack) against the numpy line it ran before, stack + end_stack x shift:
    the same numbers; a shift with a non-finite value is refused as before."""
    from batbot.core.errors import TrajectoryError
    from batbot.core.planning.polynomials import Quintic, Septic

    rng = np.random.default_rng(seed)
    m = 8 if septic else 6
    poly = (Septic if septic else Quintic)(rng.normal(0.0, 3.0, (m, n)), float(rng.uniform(0.05, 1.0)))
    shift = rng.normal(0.0, 0.5, n)
    moved = poly.retarget(shift)
    ref = poly._stack + (poly._end_stack[:, :, None] * shift).reshape(m, 4 * n)
    assert np.array_equal(moved._stack, ref) and np.array_equal(moved.coeffs, ref[:, :n])
    assert not moved._stack.flags.writeable
    shift[rng.integers(n)] = rng.choice([np.nan, np.inf, -np.inf])
    with pytest.raises(TrajectoryError, match="finite"):
        poly.retarget(shift)


@settings(max_examples=300, deadline=None)
@given(s=st.floats(0.0, 0.3), left=st.integers(0, 300), n=st.integers(1, 8), turn=st.integers(0, 10**6))
def test_the_compiled_check_grid_is_the_python_generators_times(s, left, n, turn):
    """The swing times one tick's dynamics check samples (check_times) against the Python generator the planner ran
    before: s, then s + TICK (1 + offset + stride k) while <= the swing's end: the same floats, the same count."""
    from batbot.core.planning.polynomial_tick import check_times

    duration = s + left * TICK
    stride = max(left // n, 1)
    offset = turn % stride
    end = duration + 1e-12
    ahead = (s + TICK * (1 + offset + stride * k) for k in map(float, range(n)))
    ref = [s, *(x for x in ahead if x <= end)]
    out = np.empty(n + 1)
    count = check_times(s, end, TICK, offset, stride, n, out)
    assert out[:count].tolist() == ref


# ---- the host's vision step ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("faults", [{}, {"outlier_probability": 0.05, "frame_drop_probability": 0.05,
                                         "latency_ms": 3, "calibration_position_sd": 0.002,
                                         "latency_spike_probability": 0.01}])
def test_the_compiled_host_step_measures_what_the_plain_python_one_does(faults):
    """Two StereoVision, the compiled and tests/stereo_reference.py's (servo, rays, outliers, stereo in Python),
    with the same generator on a 7 m/s ball: the same status every frame, the same measurements (the servo's
    hypot may round differently in the last bit: positions within 1e-12 m), the same head angles."""
    from stereo_reference import StereoVision as ReferenceVision

    from batbot.core.sensing.vision.stereo import StereoVision

    cfg = VisionConfig(**faults)
    a, b = StereoVision(cfg, np.random.default_rng(7)), ReferenceVision(cfg, np.random.default_rng(7))
    start = np.array([2.6, -0.9, 0.4])
    a.reset(start)
    b.reset(start)
    measured = 0
    for k in range(400):
        t = k * 0.001
        ball = start + np.array([-7.0, 0.1, 1.0]) * t + np.array([0.0, 0.0, -4.9]) * t * t
        ma, mb = a.tick(t, ball), b.tick(t, ball)
        assert a.last_status == b.last_status
        assert (ma is None) == (mb is None)
        np.testing.assert_allclose(a.pan_tilt(), b.pan_tilt(), rtol=0.0, atol=1e-12)
        if ma is not None:
            measured += 1
            assert (ma.t_capture, ma.t_available, ma.partial, ma.outlier) == (mb.t_capture, mb.t_available,
                                                                              mb.partial, mb.outlier)
            np.testing.assert_allclose(ma.position, mb.position, rtol=0.0, atol=1e-12)
            for ca, cb in zip(ma.cameras, mb.cameras, strict=True):
                assert (ca.pixel_count, ca.partial, ca.outlier) == (cb.pixel_count, cb.partial, cb.outlier)
                np.testing.assert_allclose([ca.u, ca.v, ca.pan, ca.tilt], [cb.u, cb.v, cb.pan, cb.tilt], atol=1e-9)
    assert measured > 150


# ---- the world's PD law -------------------------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), gravity=st.booleans())
def test_the_compiled_pd_law_and_rotor_share_are_the_numpy_lines_bit_for_bit(seed, gravity):
    from batbot.core.world.servo_law import minus_rotor_share, pd_law

    rng = np.random.default_rng(seed)
    q, qd, q_d, qd_d, g, qdd = (rng.normal(0, 2, 4) for _ in range(6))
    kp, kd = rng.uniform(10, 900, 4), rng.uniform(1, 30, 4)
    tau_max, armature = rng.uniform(5, 60, 4), rng.uniform(0, 2, 4)
    g = g if gravity else np.zeros(4)
    tau = np.zeros(4)
    pd_law(q, qd, q_d, qd_d, kp, kd, g, -tau_max, tau_max, tau)
    ref = (q_d - q) * kp
    ref += (qd_d - qd) * kd
    if gravity:
        ref += g
    ref = np.minimum(np.maximum(ref, -tau_max), tau_max)
    assert np.array_equal(tau, ref)
    applied = np.zeros(4)
    minus_rotor_share(tau, armature, qdd, applied)
    assert np.array_equal(applied, tau - armature * qdd)


@settings(max_examples=200, deadline=None)
@given(v=st.lists(st.floats(-60.0, 60.0), min_size=3, max_size=3), w=st.lists(st.floats(-400.0, 400.0), min_size=3,
                                                                             max_size=3),
       drag=st.booleans(), magnus=st.booleans(), slope=st.floats(0.0, 3.0), lift_max=st.floats(0.0, 1.0))
def test_the_force_law_is_gravity_quadratic_drag_and_magnus_and_the_simulator_applies_it_less_gravity(
        v, w, drag, magnus, slope, lift_max):
    """The compiled force law (ForceModel.accel, the flight's and the simulated ball's) against its formula in numpy
    vectors, for any velocity and spin, drag and Magnus each on or off (zero vectors included): g down, -k_d |v| v,
    and k_l C_L |v|^2 along w x v with C_L = min(S r |w| / |v|, C_L,max); and the force the simulator applies to the
    ball (world.aerodynamics.air_force) is the mass times that acceleration, less gravity, bit for bit."""
    from batbot.core.world.aerodynamics import air_force
    from batbot.core.world.ball import GRAVITY, ForceModel
    from batbot.core.world.ball_config import BallConfig

    ball = BallConfig(drag=drag, magnus=magnus, lift_slope=slope, lift_max=lift_max)
    f = ForceModel.of(ball)
    vv, ww = np.array(v), np.array(w)
    speed, axis = np.linalg.norm(vv), np.cross(ww, vv)
    expected = np.array([0.0, 0.0, -GRAVITY]) - f.k_drag * speed * vv
    if f.k_lift and speed > 1e-9 and np.linalg.norm(axis) > 1e-12:
        c_lift = min(f.lift_slope * f.radius * np.linalg.norm(ww) / speed, f.lift_max)
        expected += f.k_lift * c_lift * speed**2 * axis / np.linalg.norm(axis)
    got = np.array(f.accel(*v, *w))
    scale = GRAVITY + f.k_drag * speed**2 + f.k_lift * f.lift_max * speed**2  # m/s^2, the terms' sizes
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-12 * scale)
    m = ball.mass
    force = air_force(f.k_drag, f.k_lift, f.radius, f.lift_slope, f.lift_max, m, GRAVITY, *v, *w)
    assert [x.hex() for x in force] == [x.hex() for x in (m * got[0], m * got[1], m * (got[2] + GRAVITY))]


def test_the_compiled_bat_point_speed_is_the_jacobians_to_rounding(robot):
    """Robot.bat_point_speed (Pinocchio's frame Jacobian, then the compiled product) against |bat_jacobian[:, :4] qd|
    (numpy) over random postures and rates."""
    rng = np.random.default_rng(4)
    for _ in range(200):
        q, qd, q5 = rng.uniform(-1.5, 1.5, 4), rng.normal(0, 5, 4), rng.uniform(0.3, 0.9)
        v = robot.bat_jacobian(q, q5)[:, :4] @ qd
        assert robot.bat_point_speed(q, qd, q5) == pytest.approx(math.sqrt(float(v @ v)), rel=1e-13)
