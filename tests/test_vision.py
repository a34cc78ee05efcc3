"""Stereo active vision: projection, rendering + moments, triangulation, tracking, faults, determinism.

Each check is against a fact that does not come from the module: the geometry of a pinhole, the exact
image of a sphere (an ellipse with closed-form centre and axes), a known 3-D point, binomial statistics.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from vision_reference import blob_moments, render_stack, render_window, stack_moments

from batbot.core.errors import InputError
from batbot.core.sensing.vision.config import CameraLoss, ServoConfig, VisionConfig, aim_angles
from batbot.core.sensing.vision.geometry import back_project, camera_rotation, project, triangulate
from batbot.core.sensing.vision.stereo import Status, StereoVision

GRAVITY = np.array([0.0, 0.0, -9.81])
RELEASE = np.array([2.5, -0.8, 0.1])  # m, world
HIT = np.array([0.33, -0.93, -0.10])  # m, the nominal hitting point
CLEAN = {"pixel_noise_sd": 0.0, "encoder_noise_sd": 0.0, "latency_ms": 0, "calibration_position_sd": 0.0,
         "calibration_angle_sd": 0.0}
CALIBRATED = {"calibration_position_sd": 0.0, "calibration_angle_sd": 0.0}  # pixel/encoder noise only
FAULTS = {"frame_drop_probability": 0.15, "frame_drop_mean_burst": 3.0, "outlier_probability": 0.05, "latency_ms": 3,
          "latency_spike_probability": 0.01, "latency_spike_ms": 7,
          "camera_loss": {"camera": 1, "t_start": 0.10, "t_end": 0.13}}  # every fault at once
SEE_ALL = {"visible_from_x": 10.0}  # the ball in view from its release (the default starts at x = 2.1 m)

angles = st.floats(-1.2, 1.2)
pixels = st.floats(-5.0, 132.0)  # px: image positions from beyond one border to beyond the other
distances = st.floats(0.6, 3.5)  # m, camera to ball


def optical_axis(pan: float, tilt: float) -> np.ndarray:
    """Azimuth/elevation unit vector: the documented convention, written independently."""
    return np.array([math.cos(tilt) * math.cos(pan), math.cos(tilt) * math.sin(pan), math.sin(tilt)])


def sphere_image(cfg: VisionConfig, p_cam) -> tuple[float, float, float]:
    """Exact image of a sphere (camera frame centre p_cam): its ellipse's centre (u, v) px and area (px²).

    The silhouette is the cone of half-angle rho = asin(R/d) about the centre direction at angle alpha
    from the optical axis; on the image plane its edges along the radial line are at f tan(alpha -+ rho),
    and its semi-axes are a = f sin(rho) cos(rho) / (cos²alpha - sin²rho), b = f sin(rho) / sqrt(cos²alpha - sin²rho).
    """
    x, y, z = p_cam
    d = math.sqrt(x * x + y * y + z * z)
    rho = math.asin(cfg.ball_radius / d)
    alpha = math.atan2(math.hypot(x, y), z)
    phi = math.atan2(y, x)
    f, c = cfg.focal_px, cfg.principal_point
    r = 0.5 * f * (math.tan(alpha + rho) + math.tan(alpha - rho))
    den = math.cos(alpha) ** 2 - math.sin(rho) ** 2
    a, b = f * math.sin(rho) * math.cos(rho) / den, f * math.sin(rho) / math.sqrt(den)
    return c + r * math.cos(phi), c + r * math.sin(phi), math.pi * a * b


def ballistic_path(speed: float = 7.0):
    """A no-drag throw from the release point through the nominal hitting point, |v_x| = speed."""
    duration = (RELEASE[0] - HIT[0]) / speed
    v0 = (HIT - RELEASE - 0.5 * GRAVITY * duration**2) / duration
    return (lambda t: RELEASE + v0 * t + 0.5 * GRAVITY * t * t), duration


def run_static(cfg: VisionConfig, n: int, seed: int = 7, point=(1.5, -0.82, -0.1)):
    """n ticks of a ball at rest in front of both cameras; returns (measurements, statuses)."""
    vision = StereoVision(cfg, np.random.default_rng(seed))
    vision.reset(np.array(point))
    out, status = [], []
    for k in range(n):
        out.append(vision.tick(k * cfg.dt, np.array(point)))
        status.append(vision.last_status)
    return out, status


# --- geometry -------------------------------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(pan=angles, tilt=angles, u=st.floats(-50, 180), v=st.floats(-50, 180), depth=st.floats(0.2, 5.0),
       mount=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)))
def test_back_projected_ray_reprojects_and_contains_the_point(pan, tilt, u, v, depth, mount):
    cfg = VisionConfig()
    origin, direction = back_project(cfg, mount, pan, tilt, u, v)
    assert np.isclose(np.linalg.norm(direction), 1.0)
    point = origin + depth * direction
    u2, v2 = project(cfg, mount, pan, tilt, point)
    assert (u2, v2) == pytest.approx((u, v), abs=1e-7)
    # and a world point, projected and back-projected, lies on its ray
    rel = point - origin
    assert np.linalg.norm(rel - (rel @ direction) * direction) < 1e-9


@settings(max_examples=100, deadline=None)
@given(pan=angles, tilt=angles, dist=st.floats(0.1, 10.0))
def test_a_point_on_the_optical_axis_lands_on_the_image_centre(pan, tilt, dist):
    cfg = VisionConfig()
    mount = np.array([-0.6, -0.35, 0.3])
    u, v = project(cfg, mount, pan, tilt, mount + dist * optical_axis(pan, tilt))
    assert (u, v) == pytest.approx((63.5, 63.5), abs=1e-9)
    rot = camera_rotation(pan, tilt)
    assert np.allclose(rot.T @ rot, np.eye(3)) and np.isclose(np.linalg.det(rot), 1.0)
    assert np.allclose(rot[:, 2], optical_axis(pan, tilt))
    assert aim_angles(mount, mount + dist * optical_axis(pan, tilt)) == pytest.approx((pan, tilt))


def test_image_axes_follow_the_convention():
    cfg = VisionConfig()
    mount = np.zeros(3)
    u_left, _ = project(cfg, mount, 0.0, 0.0, [2.0, 0.1, 0.0])  # +y is left of a camera looking along +x
    _, v_up = project(cfg, mount, 0.0, 0.0, [2.0, 0.0, 0.1])  # +z is up
    assert u_left < 63.5 and v_up < 63.5
    assert project(cfg, mount, 0.0, 0.0, [-1.0, 0.0, 0.0]) is None  # behind the camera
    # the focal length: a point at the edge of the field of view lands on the image border (u = -0.5)
    half = math.radians(cfg.fov_deg) / 2
    u_edge, _ = project(cfg, mount, 0.0, 0.0, [1.0, math.tan(half), 0.0])
    assert u_edge == pytest.approx(63.5 - 64.0)


def test_triangulation_of_exact_and_skew_rays():
    target = np.array([1.2, -0.8, -0.2])
    o1, o2 = np.array([-0.6, -0.35, 0.3]), np.array([-0.6, -1.35, 0.3])
    d1, d2 = (target - o1) / np.linalg.norm(target - o1), (target - o2) / np.linalg.norm(target - o2)
    p, gap = triangulate(o1, d1, o2, d2)
    assert np.allclose(p, target, atol=1e-12) and gap < 1e-12
    # two skew lines 0.2 m apart along z: the midpoint is halfway, the gap is 0.2
    p, gap = triangulate(np.array([0.0, 0.0, 0.1]), np.array([1.0, 0.0, 0.0]),
                         np.array([0.5, -1.0, -0.1]), np.array([0.0, 1.0, 0.0]))
    assert np.allclose(p, [0.5, 0.0, 0.0]) and gap == pytest.approx(0.2)


# --- rendering and moments -----------------------------------------------------------------------------------

@settings(max_examples=150, deadline=None)
@given(u=st.integers(40, 88), v=st.integers(40, 88), du=st.floats(-0.5, 0.5), dv=st.floats(-0.5, 0.5),
       dist=st.floats(1.0, 3.2))
def test_blob_centroid_is_the_sphere_images_centre_to_a_fraction_of_a_pixel(u, v, du, dv, dist):
    cfg = VisionConfig(pixel_noise_sd=0.0)
    f, c = cfg.focal_px, cfg.principal_point
    ray = np.array([(u + du - c) / f, (v + dv - c) / f, 1.0])
    p_cam = tuple(dist * ray / np.linalg.norm(ray))  # the ball centre projects to (u + du, v + dv)
    ue, ve, area = sphere_image(cfg, p_cam)
    window, u0, v0 = render_window(cfg, p_cam, None, quantise=False)
    blob = blob_moments(cfg, window, u0, v0)
    assert math.hypot(blob.u - ue, blob.v - ve) < 0.05
    assert math.hypot(blob.u - (u + du), blob.v - (v + dv)) < 0.15  # the projected centre (perspective shift)
    assert not blob.partial
    coverage = (window - cfg.background_level) / (cfg.ball_level - cfg.background_level)
    assert coverage.sum() == pytest.approx(area, rel=0.01)  # anti-aliased area = the ellipse's area
    window8, u0, v0 = render_window(cfg, p_cam, None, quantise=True)  # 8-bit, still no noise
    assert np.array_equal(window8, np.rint(window8)) and window8.max() <= 255
    blob8 = blob_moments(cfg, window8, u0, v0)
    assert math.hypot(blob8.u - ue, blob8.v - ve) < 0.1


def test_binary_moments_are_coarser_but_close():
    cfg = VisionConfig(pixel_noise_sd=0.0, moments="binary")
    rng = np.random.default_rng(3)
    errors = []
    for _ in range(200):
        ray = np.array([*rng.uniform(-0.05, 0.05, 2), 1.0])
        p_cam = tuple(rng.uniform(1.0, 3.2) * ray / np.linalg.norm(ray))
        ue, ve, _ = sphere_image(cfg, p_cam)
        blob = blob_moments(cfg, *render_window(cfg, p_cam, None))
        errors.append(math.hypot(blob.u - ue, blob.v - ve))
    assert max(errors) < 0.3 and np.mean(errors) < 0.1


def test_a_blob_cut_by_the_border_is_partial_and_one_outside_is_nothing():
    cfg = VisionConfig(pixel_noise_sd=0.0)
    f, c = cfg.focal_px, cfg.principal_point
    at_edge = ((127.0 - c) / f * 2.0, 0.0, 2.0)  # centre on the right border
    blob = blob_moments(cfg, *render_window(cfg, at_edge, None))
    assert blob.partial and blob.u < 127.0
    assert render_window(cfg, ((200.0 - c) / f * 2.0, 0.0, 2.0), None) is None  # far outside the image
    assert render_window(cfg, (0.0, 0.0, -2.0), None) is None  # behind


def camera_point(cfg: VisionConfig, u: float, v: float, dist: float) -> tuple[float, float, float]:
    """Camera-frame point at `dist` m whose projection is (u, v) px."""
    f, c = cfg.focal_px, cfg.principal_point
    ray = np.array([(u - c) / f, (v - c) / f, 1.0])
    return tuple(dist * ray / np.linalg.norm(ray))


@settings(max_examples=120, deadline=None)
@given(u=st.tuples(pixels, pixels), v=st.tuples(pixels, pixels), dist=st.tuples(distances, distances),
       quantise=st.booleans(), moments=st.sampled_from(["grey", "binary"]))
def test_the_stacked_path_renders_and_centroids_like_the_single_camera_reference(u, v, dist, quantise, moments):
    """render_stack + stack_moments (both cameras at once, padded to a common window) against render_window +
    blob_moments per camera, noise-free: the same pixels where the windows overlap, background elsewhere,
    and the same blob. Centres from well inside to off the image border (partial blobs, other window sizes)."""
    cfg = VisionConfig(pixel_noise_sd=0.0, moments=moments)
    points = [camera_point(cfg, u[i], v[i], dist[i]) for i in range(2)]
    stack, origins = render_stack(cfg, points, None, quantise=quantise)
    refs = [render_window(cfg, p, None, quantise=quantise) for p in points]
    assert [o is None for o in origins] == [r is None for r in refs]
    if stack is None:
        return
    blobs = stack_moments(cfg, stack, origins)
    layers = iter(stack)
    for origin, ref, blob in zip(origins, refs, blobs, strict=True):
        if ref is None:
            assert origin is None and blob is None
            continue
        window, (u0, v0) = next(layers), origin
        ref_window, ru0, rv0 = ref
        h, w = ref_window.shape
        assert u0 <= ru0 and v0 <= rv0 and ru0 + w <= u0 + window.shape[1] and rv0 + h <= v0 + window.shape[0]
        inner = window[rv0 - v0:rv0 - v0 + h, ru0 - u0:ru0 - u0 + w]
        # float64 rounding only: arccos near 1 turns one ulp of cos(gamma) into ~1e-9 grey levels on the rim
        assert np.allclose(inner, ref_window, rtol=0.0, atol=1e-7)
        outside = np.ones(window.shape, bool)
        outside[rv0 - v0:rv0 - v0 + h, ru0 - u0:ru0 - u0 + w] = False
        assert np.all(window[outside] == cfg.background_level)  # the padding is background
        ref_blob = blob_moments(cfg, ref_window, ru0, rv0)
        if ref_blob is None:
            assert blob is None
            continue
        count, bu, bv, partial = blob
        assert (count, partial) == (ref_blob.pixel_count, ref_blob.partial)
        assert (bu, bv) == pytest.approx((ref_blob.u, ref_blob.v), abs=1e-9)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), h=st.integers(1, 12), w=st.integers(1, 12), density=st.floats(0.0, 0.6),
       clear_border=st.booleans())
def test_stack_moments_match_blob_moments_on_arbitrary_images(seed, h, w, density, clear_border):
    """Speckled images (blobs touching window borders or not, tiny windows): the stacked moments, whose mask
    growth has a fast path for blobs clear of the window border, equal the reference per window."""
    cfg = VisionConfig(min_pixels=1)
    rng = np.random.default_rng(seed)
    stack = np.where(rng.random((2, h, w)) < density, rng.uniform(116.0, 255.0, (2, h, w)),
                     rng.uniform(0.0, 115.0, (2, h, w)))
    if clear_border:
        stack[:, [0, -1], :] = stack[:, :, [0, -1]] = 30.0
    origins = [(int(rng.integers(0, 128 - w + 1)), int(rng.integers(0, 128 - h + 1))) for _ in range(2)]
    for (u0, v0), layer, blob in zip(origins, stack, stack_moments(cfg, stack, origins), strict=True):
        ref = blob_moments(cfg, layer, u0, v0)
        if ref is None:
            assert blob is None
        else:
            assert blob[0] == ref.pixel_count and blob[3] == ref.partial
            assert blob[1:3] == pytest.approx((ref.u, ref.v), abs=1e-9)


# --- stereo ---------------------------------------------------------------------------------------------------

@settings(max_examples=80, deadline=None)
@given(s=st.floats(0.0, 1.0), dy=st.floats(-0.1, 0.1), dz=st.floats(-0.1, 0.1),
       aim=st.tuples(st.floats(-0.03, 0.03), st.floats(-0.03, 0.03), st.floats(-0.03, 0.03)))
def test_noise_free_triangulation_is_within_a_millimetre_along_the_ball_path(s, dy, dz, aim):
    cfg = VisionConfig(**CLEAN)
    start, end = np.array([2.1, -0.8, 0.0]), HIT  # where vision sees the ball: x = 2.1 m to the hitting plane
    truth = start + s * (end - start) + np.array([0.0, dy, dz])
    vision = StereoVision(cfg, np.random.default_rng(0))
    vision.reset(truth + np.array(aim))  # the ball somewhat off the image centres
    m = vision.tick(0.0, truth)
    assert m is not None and vision.last_status is Status.OK
    assert np.linalg.norm(m.position - truth) < 1e-3
    assert m.ray_gap < 1e-3 and not m.partial and not m.outlier


def track(cfg: VisionConfig, seed: int = 11, speed: float = 7.0):
    """Run one throw; per tick (truth at capture, measurement or None, status)."""
    path, duration = ballistic_path(speed)
    vision = StereoVision(cfg, np.random.default_rng(seed))
    vision.reset(RELEASE)
    rows = []
    for k in range(int(duration / cfg.dt) + 1):
        m = vision.tick(k * cfg.dt, path(k * cfg.dt))
        truth = path(m.t_capture) if m is not None else None
        rows.append((truth, m, vision.last_status))
    return rows, vision


def test_the_servo_keeps_a_7_m_s_ball_near_the_image_centres():
    rows, vision = track(VisionConfig(**CALIBRATED, **SEE_ALL))  # default pixel and encoder noise
    assert rows[0][2] is Status.PENDING  # 1 ms latency
    delivered = [(truth, m) for truth, m, _ in rows[1:]]
    assert all(m is not None for _, m in delivered)
    seen = [(truth, m) for truth, m in delivered if truth[0] <= 2.1]
    assert len(seen) > 200
    for truth, m in seen:
        assert not m.partial
        for cam in m.cameras:
            assert math.hypot(cam.u - 63.5, cam.v - 63.5) < 10.0
        assert np.linalg.norm(m.position - truth) < 3e-3
    assert np.all(np.abs(vision.pan_tilt()[:, 0] - np.array([c.pan for c in vision.config.cameras])) > 0.2)


def test_too_slow_heads_lose_the_ball():
    rows, _ = track(VisionConfig(servo=ServoConfig(max_speed=0.5), **SEE_ALL))
    statuses = [s for _, _, s in rows]
    assert Status.NOT_IN_VIEW in statuses  # a fact, not a crash
    first_lost = statuses.index(Status.NOT_IN_VIEW)
    assert any(m is not None and m.partial for _, m, _ in rows[:first_lost])  # it left through the border
    assert rows[-1][1] is None


# --- faults ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("p", "burst"), [(0.2, 1.0), (0.1, 5.0)])
def test_frame_drops_happen_at_their_rate_and_burst_length(p, burst):
    n = 4000
    out, status = run_static(VisionConfig(frame_drop_probability=p, frame_drop_mean_burst=burst, latency_ms=0), n)
    dropped = np.array([m is None for m in out])
    assert all(s is Status.DROPPED for s, d in zip(status, dropped, strict=True) if d)
    # binomial tolerance; runs of mean length B inflate the variance by at most ~(2B - 1)
    sd = math.sqrt(p * (1 - p) / n * (2 * burst - 1))
    assert abs(dropped.mean() - p) < 4 * sd
    edges = np.flatnonzero(np.diff(np.r_[0, dropped.astype(int), 0]))
    runs = edges[1::2] - edges[::2]
    assert runs.mean() == pytest.approx(burst, rel=0.3)


def test_latency_delivers_what_was_captured_that_many_frames_earlier():
    lag = 5
    base, _ = run_static(VisionConfig(latency_ms=0), 60, seed=3)
    late, status = run_static(VisionConfig(latency_ms=lag), 60, seed=3)
    assert all(m is None for m in late[:lag]) and all(s is Status.PENDING for s in status[:lag])
    for k in range(lag, 60):
        m, ref = late[k], base[k - lag]
        assert m.t_capture == pytest.approx((k - lag) * 1e-3) and m.t_available == pytest.approx(k * 1e-3)
        assert np.array_equal(m.position, ref.position) and m.cameras == ref.cameras


def test_outliers_appear_at_their_rate_and_are_wrong():
    p, n = 0.1, 3000
    out, _ = run_static(VisionConfig(outlier_probability=p, latency_ms=0, **CALIBRATED), n)
    flags = np.array([[c.outlier for c in m.cameras] for m in out])
    for cam in range(2):
        assert abs(flags[:, cam].mean() - p) < 4 * math.sqrt(p * (1 - p) / n)
    truth = np.array([1.5, -0.82, -0.1])
    errors = np.array([np.linalg.norm(m.position - truth) for m in out])
    outlier = flags.any(axis=1)
    assert np.array_equal(outlier, [m.outlier for m in out])
    assert np.median(errors[outlier]) > 0.05 and errors[~outlier].max() < 3e-3


def test_a_lost_camera_yields_nothing_during_its_interval():
    loss = CameraLoss(camera=1, t_start=0.050, t_end=0.100)
    out, status = run_static(VisionConfig(camera_loss=loss, latency_ms=0), 150)
    for k, (m, s) in enumerate(zip(out, status, strict=True)):
        if 50 <= k < 100:
            assert m is None and s is Status.CAMERA_LOST
        else:
            assert m is not None and s is Status.OK


def test_calibration_error_biases_the_position():
    truth = np.array([1.5, -0.82, -0.1])
    clean, _ = run_static(VisionConfig(**CLEAN), 1, point=truth)
    biased, _ = run_static(VisionConfig(**{**CLEAN, "calibration_angle_sd": 1e-3}), 1, point=truth)
    assert np.linalg.norm(clean[0].position - truth) < 1e-3 < np.linalg.norm(biased[0].position - truth)


# --- determinism, config, debug images ------------------------------------------------------------------------

def test_same_seed_same_measurements():
    cfg = VisionConfig(frame_drop_probability=0.1, outlier_probability=0.05)
    a, _ = track(cfg, seed=5)
    b, _ = track(cfg, seed=5)
    c, _ = track(cfg, seed=6)

    def key(rows):
        return [None if m is None else (m.t_capture, m.position.tobytes(), m.cameras) for _, m, _ in rows]

    assert key(a) == key(b) != key(c)


def throw_records(vision: StereoVision, split: bool = False) -> list:
    """One throw through `vision` (tick, or expose then process); per tick everything observable."""
    path, duration = ballistic_path()
    vision.reset(RELEASE)
    rows = []
    for k in range(int(duration / 1e-3) + 1):
        t = k * 1e-3
        if split:
            vision.expose(t, path(t))
            m = vision.process(t)
        else:
            m = vision.tick(t, path(t))
        rows.append((vision.last_status, vision.pan_tilt().tobytes(),
                     None if m is None else (m.t_capture, m.t_available, m.position.tobytes(), m.ray_gap, m.cameras,
                                             m.partial, m.outlier)))
    return rows


def test_tick_is_expose_then_process():
    cfg = VisionConfig(**FAULTS, **SEE_ALL)
    ticked = throw_records(StereoVision(cfg, np.random.default_rng(4)))
    split = throw_records(StereoVision(cfg, np.random.default_rng(4)), split=True)
    assert ticked == split
    assert {status for status, *_ in ticked} >= {Status.OK, Status.PENDING, Status.DROPPED, Status.CAMERA_LOST}


def test_process_needs_the_exposure_of_its_instant():
    vision = StereoVision(VisionConfig(), np.random.default_rng(0))
    with pytest.raises(InputError, match="expose"):
        vision.process(0.0)
    vision.expose(0.0, RELEASE)
    with pytest.raises(InputError, match="expose"):
        vision.process(0.001)  # another instant
    vision.process(0.0)
    with pytest.raises(InputError, match="expose"):
        vision.process(0.0)  # once per exposure


def test_same_seed_same_measurements_bit_for_bit_with_every_fault():
    cfg = VisionConfig(**FAULTS, **SEE_ALL)
    a = StereoVision(cfg, np.random.default_rng(9))
    b = StereoVision(cfg, np.random.default_rng(9))
    assert throw_records(a) == throw_records(b)
    assert all(np.array_equal(x, y) for x, y in zip(a.last_images(), b.last_images(), strict=True))
    assert throw_records(StereoVision(cfg, np.random.default_rng(10))) != throw_records(a)


def test_a_fault_switched_on_leaves_the_other_streams_draws_alone():
    """Outliers on: the encoder readings, the servo and the pixel noise (the other streams) stay as they were,
    and so does every measurement where neither centroid was replaced."""
    base = throw_records(StereoVision(VisionConfig(**SEE_ALL), np.random.default_rng(3)))
    faulty = throw_records(StereoVision(VisionConfig(outlier_probability=0.2, **SEE_ALL), np.random.default_rng(3)))
    replaced = 0
    for (status, pan_tilt, m), (status_f, pan_tilt_f, m_f) in zip(base, faulty, strict=True):
        assert (status, pan_tilt) == (status_f, pan_tilt_f)
        if m is None:
            continue
        if m_f[6]:  # an outlier: the centroid is random, the encoders are not
            replaced += 1
            assert [(c.pan, c.tilt) for c in m[4]] == [(c.pan, c.tilt) for c in m_f[4]]
        else:
            assert m == m_f
    assert replaced > 50


def _frame_records(vision: StereoVision, ticks: range, path, duration: float) -> list:
    """`throw_records` over the ticks given (the ball held where the throw ends after `duration`)."""
    rows = []
    for k in ticks:
        t = k * 1e-3
        vision.expose(t, path(min(t, duration)))
        m = vision.process(t)
        rows.append((vision.last_status, vision.pan_tilt().tobytes(),
                     None if m is None else (m.t_capture, m.t_available, m.position.tobytes(), m.ray_gap, m.cameras,
                                             m.partial, m.outlier)))
    return rows


@pytest.mark.parametrize("at", [-1, 0, 117, 600])
def test_cameras_restored_to_a_snapshot_go_on_exactly_as_the_ones_that_took_it(at):
    """Cameras of the same config and seed, restored to another's snapshot after frame `at` (-1: before any), deliver
    the same frames from there on, bit for bit, with every fault on and across the refill of the pre-drawn numbers
    (512 frames): the snapshot holds all the state a frame depends on (what a replayed trial of a sweep relies on)."""
    cfg = VisionConfig(**FAULTS, **SEE_ALL)
    path, duration = ballistic_path()
    first = StereoVision(cfg, np.random.default_rng(11))
    first.reset(RELEASE)
    _frame_records(first, range(at + 1), path, duration)
    state = first.snapshot()
    after = _frame_records(first, range(at + 1, 800), path, duration)
    second = StereoVision(cfg, np.random.default_rng(11))
    second.reset(RELEASE)
    second.restore(state)
    assert _frame_records(second, range(at + 1, 800), path, duration) == after
    assert {status for status, *_ in after} >= {Status.OK, Status.PENDING}
    if at >= 0:  # not restored: its frames from there on are others
        fresh = StereoVision(cfg, np.random.default_rng(11))
        fresh.reset(RELEASE)
        assert _frame_records(fresh, range(at + 1, 800), path, duration) != after


def test_a_snapshot_between_expose_and_process_is_refused():
    vision = StereoVision(VisionConfig(), np.random.default_rng(0))
    vision.expose(0.0, RELEASE)
    with pytest.raises(InputError, match="process"):
        vision.snapshot()


def test_bad_config_is_one_input_error_naming_the_field():
    with pytest.raises(ValidationError):
        VisionConfig(fov_deg=-3)
    for raw, fragment in [({"threshold": 10.0}, "background_level < threshold"),
                          ({"fov_deg": 200}, "fov_deg"),
                          ({"frame_rate_hz": 1500.0, "latency_ms": 1}, "whole number of frames"),
                          ({"servo": {"max_speed": 0}}, "servo.max_speed"),
                          ({"cameras": [{"position": [0, 0]}, {}]}, "cameras.0.position"),
                          ({"frame_drop_probability": 0.9, "frame_drop_mean_burst": 1.0}, "frame_drop_mean_burst"),
                          ({"camera_loss": {"t_start": 0.2, "t_end": 0.1}}, "t_end"),
                          ({"lens": 3}, "lens")]:
        with pytest.raises(InputError) as err:
            VisionConfig.parse(raw)
        assert fragment in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(InputError, match="aim_at"):
        StereoVision(VisionConfig(), np.random.default_rng(0)).reset(np.array([1.0, np.nan, 0.0]))


def test_last_images_show_the_ball_where_the_centroid_is():
    cfg = VisionConfig(latency_ms=0)
    vision = StereoVision(cfg, np.random.default_rng(2))
    vision.reset(np.array([1.5, -0.8, 0.0]))
    m = vision.tick(0.0, np.array([1.52, -0.8, 0.01]))
    images = vision.last_images()
    for img, cam in zip(images, m.cameras, strict=True):
        assert img.shape == (128, 128) and img.dtype == np.uint8
        rows, cols = np.nonzero(img > cfg.threshold)
        assert rows.size == cam.pixel_count
        assert (cols.mean(), rows.mean()) == pytest.approx((cam.u, cam.v), abs=0.3)


def test_the_ball_is_seen_only_from_x_2_1_m():
    """The paper's vision recognises the ball from x = 2.1 m on (section 3.3)."""
    rows, _ = track(VisionConfig())
    first = next(truth for truth, m, _ in rows if m is not None)
    assert 2.09 <= first[0] <= 2.1
    assert all(status is Status.NOT_IN_VIEW or status is Status.PENDING for _, m, status in rows[:30])


def test_latency_spikes_stall_delivery_then_resume_with_the_newest_frame():
    cfg = VisionConfig(latency_ms=0, latency_spike_probability=0.02, latency_spike_ms=15, **CALIBRATED)
    out, status = run_static(cfg, 2000)
    missing = np.array([m is None for m in out])
    assert 0.1 < missing.mean() < 0.4  # ~ p * 15 ms of stall per spike
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, missing.astype(int), 0])))[::2]
    assert runs.max() == 15
    delivered = [m for m in out if m is not None]
    assert all(b.t_capture > a.t_capture for a, b in zip(delivered, delivered[1:], strict=False))
    same = run_static(cfg, 2000)[0]
    assert [None if m is None else m.t_capture for m in same] == [None if m is None else m.t_capture for m in out]
