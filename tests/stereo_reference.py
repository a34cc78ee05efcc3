"""StereoVision with the host's step (servo, rays, outliers, stereo) in plain Python, as it ran before that step was
compiled (batbot.core.sensing.vision.kernels.host_step): the tests' oracle for it. The measurement types are
batbot's own."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from batbot.core.errors import InputError
from batbot.core.sensing.vision.config import VisionConfig, aim_angles
from batbot.core.sensing.vision.geometry import (
    camera_to_world_dir,
    midpoint,
    world_to_camera,
)
from batbot.core.sensing.vision.kernels import (
    BLOB_COLUMNS,
    LAYOUT_COLUMNS,
    SEES,
    U0,
    V0,
    layout_windows,
    render_windows,
    unit_rays,
    window_moments,
)
from batbot.core.sensing.vision.stereo import CameraMeasurement, Status, StereoMeasurement

TWO_PI = 2.0 * math.pi

# --- state ----------------------------------------------------------------------------------------------------

@dataclass(slots=True)
class _Head:
    """Mutable state of one camera head."""

    mount: tuple[float, float, float]
    pan: float = 0.0  # rad, true
    tilt: float = 0.0
    pan_rate: float = 0.0  # rad/s, true
    tilt_rate: float = 0.0
    target_pan: float | None = None  # rad, last theta* seen in an image
    target_tilt: float = 0.0
    target_rate_pan: float = 0.0  # rad/s, omega_hat
    target_rate_tilt: float = 0.0
    frames_since_target: int = 0


@dataclass(slots=True)
class _Exposure:
    """What `expose` hands to `process`: the frame pair of one instant."""

    t: float  # s, exposure time
    blind: tuple[bool, bool]  # per camera: no image at all (camera loss)
    stack: np.ndarray | None  # (k, H, W) grey levels of the k windows that see the ball (a view of the buffer)
    origins: list[tuple[int, int] | None]  # per camera: its window's (u0, v0) px in the stack, or None


class _Draws:
    """The per-tick random numbers of the encoder, outlier, drop and spike streams, drawn `ticks` frames ahead.

    A Generator's draws are sequential, so a block of B rows is exactly the next B per-tick draws of each
    stream (same values as drawing them tick by tick): every stream is still drawn a fixed number of times
    per tick, the streams stay independent and aligned, and the 1 kHz loop reads plain floats instead of
    making four small Generator calls (~0.5 us each) per tick.
    """

    def __init__(self, encoder: np.random.Generator, outlier: np.random.Generator, drop: np.random.Generator,
                 spike: np.random.Generator, encoder_sd: float, encoder_offsets: np.ndarray, ticks: int = 512):
        self._streams = encoder, outlier, drop, spike
        self._encoder_sd, self._encoder_offsets = encoder_sd, encoder_offsets.ravel()  # rad
        self._ticks = ticks
        self._rows: list[tuple[list[float], list[float], float, float]] = []
        self._next = 0

    def refill(self) -> None:
        """Draw the next block (when the current one is used up; a no-op otherwise)."""
        if self._next < len(self._rows):
            return
        encoder, outlier, drop, spike = self._streams
        b = self._ticks
        readings = self._encoder_sd * encoder.standard_normal((b, 4)) + self._encoder_offsets
        self._rows = list(zip(readings.tolist(), outlier.random((b, 6)).tolist(), drop.random(b).tolist(),
                              spike.random(b).tolist(), strict=True))
        self._next = 0

    def take(self) -> tuple[list[float], list[float], float, float]:
        """This tick's (encoder offset + noise rad [pan0, tilt0, pan1, tilt1], outlier uniforms [is, u, v] x 2,
        drop uniform, spike uniform)."""
        if self._next >= len(self._rows):
            self.refill()
        row = self._rows[self._next]
        self._next += 1
        return row


def _wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def _motor_step(angle: float, rate: float, rate_cmd: float, dv: float, max_speed: float, lo: float, hi: float,
                dt: float) -> tuple[float, float]:
    """One frame of a DD motor that follows a rate command within its acceleration (dv = rad/s per frame),
    speed (rad/s) and travel (lo, hi rad) limits. (Conditional expressions, not min/max: this runs 4x a frame.)"""
    change = rate_cmd - rate
    new_rate = rate + (dv if change > dv else -dv if change < -dv else change)
    new_rate = max_speed if new_rate > max_speed else -max_speed if new_rate < -max_speed else new_rate
    new_angle = angle + 0.5 * (rate + new_rate) * dt
    if new_angle <= lo:
        return lo, 0.0
    if new_angle >= hi:
        return hi, 0.0
    return new_angle, new_rate


class StereoVision:
    """Two tracking cameras and the stereo triangulation, one `tick` per frame (1 ms by default).

    Config (immutable) stays apart from this state. Call `reset` at the start of each trial (the
    constructor does it with the config's initial angles) and then `tick` once per frame, in time order.
    A tick is two steps that can be timed apart: `expose` (image synthesis: the camera hardware) and
    `process` (what the host computes from the images: not part of the simulation's cost but of the
    controller's 1 kHz budget).
    """

    def __init__(self, config: VisionConfig, rng: np.random.Generator):
        if not isinstance(config, VisionConfig):
            raise InputError("vision", f"config must be a VisionConfig, got {type(config).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise InputError("vision.rng", f"needs a numpy.random.Generator, got {type(rng).__name__}")
        self.config = config
        (self._rng_pixels, rng_encoder, rng_drop, rng_outlier, rng_calib,
         rng_spike) = rng.spawn(6)  # the first five as before: adding a stream changes no draw
        self._heads = [_Head(tuple(map(float, cam.position))) for cam in config.cameras]
        pos_err = config.calibration_position_sd * rng_calib.standard_normal((2, 3))
        ang_err = config.calibration_angle_sd * rng_calib.standard_normal((2, 2))
        self._believed_mounts = [tuple(float(a + e) for a, e in zip(h.mount, pos_err[i], strict=True))
                                 for i, h in enumerate(self._heads)]  # m, the host's calibration
        # reading = true + offset + noise, rad, per (camera, pan/tilt)
        self._draws = _Draws(rng_encoder, rng_outlier, rng_drop, rng_spike, config.encoder_noise_sd, ang_err)
        p, burst = config.frame_drop_probability, config.frame_drop_mean_burst
        self._p_enter_drop = p / ((1.0 - p) * burst) if p > 0 else 0.0  # good -> bad
        self._p_stay_drop = 1.0 - 1.0 / burst  # bad -> bad
        # Constants of the 1 kHz loop, read once (the config's properties recompute them).
        servo = config.servo
        self._f, self._c, self._dt = config.focal_px, config.principal_point, config.dt
        self._rate_gain = self._dt / (servo.rate_filter_tau + self._dt)  # low-pass of the target rate, per frame
        self._dv = servo.max_acceleration * self._dt  # rad/s per frame
        self._kp, self._kff, self._max_speed = servo.kp, servo.kff, servo.max_speed
        self._pan_range, self._tilt_range = servo.pan_range, servo.tilt_range
        self._latency_ticks = config.latency_ticks
        self._spike_ticks = round(config.latency_spike_ms * config.frame_rate_hz / 1000.0)
        self._pipe: deque[tuple[float, tuple | None, Status]] = deque()
        # The compiled kernels' buffers (core/sensing/vision/kernels.py), allocated once: nothing per tick.
        n = config.image_size
        self._rays = unit_rays(n, self._f)
        self._cams, self._sees = np.zeros((2, 3)), np.zeros(2, bool)
        self._layout, self._blobs = np.zeros((2, LAYOUT_COLUMNS)), np.zeros((2, BLOB_COLUMNS))
        self._pixels, self._noise = np.zeros(2 * n * n), np.zeros(2 * n * n)
        self._mask, self._grown = np.zeros(n * n, bool), np.zeros(n * n, bool)
        self._levels = (float(config.background_level), float(config.ball_level), float(2**config.bit_depth - 1),
                        float(config.threshold))
        self._frame: _Exposure | None = None  # the last exposure (kept for last_images)
        self._unprocessed = False  # whether `_frame` still waits for `process`
        self.last_status: Status = Status.PENDING
        self.reset()

    # -- trial control --

    def reset(self, aim_at: np.ndarray | None = None) -> None:
        """Start a trial: point both heads at the world point `aim_at` (m), or at their configured initial
        angles when None; heads at rest, servo memory, delivery pipe and drop chain cleared."""
        if aim_at is not None:
            aim = np.asarray(aim_at, float)
            if aim.shape != (3,) or not np.all(np.isfinite(aim)):
                raise InputError("vision.aim_at", f"needs 3 finite values (m), got {aim_at!r}")
        for head, cam in zip(self._heads, self.config.cameras, strict=True):
            head.pan, head.tilt = aim_angles(head.mount, aim) if aim_at is not None else (cam.pan, cam.tilt)
            head.pan = min(max(head.pan, self.config.servo.pan_range[0]), self.config.servo.pan_range[1])
            head.tilt = min(max(head.tilt, self.config.servo.tilt_range[0]), self.config.servo.tilt_range[1])
            head.pan_rate = head.tilt_rate = 0.0
            head.target_pan, head.target_tilt = None, 0.0
            head.target_rate_pan = head.target_rate_tilt = 0.0
            head.frames_since_target = 0
        self._pipe.clear()
        self._frame, self._unprocessed = None, False
        self._stall_ticks = 0  # frames left in the current latency spike
        self._dropping = False
        self.last_status = Status.PENDING

    def pan_tilt(self) -> np.ndarray:
        """True (pan, tilt) rad of both heads, shape (2, 2), for logging."""
        return np.array([[h.pan, h.tilt] for h in self._heads])

    # -- the frame --

    def tick(self, t: float, world_p_ball: np.ndarray) -> StereoMeasurement | None:
        """Capture a frame pair at time t (s) of the ball centre `world_p_ball` (m), servo the heads, and
        return the measurement delivered at t (captured `latency_ms` earlier), or None (see `last_status`).
        Exactly `expose(t, world_p_ball)` then `process(t)`."""
        self.expose(t, world_p_ball)
        return self.process(t)

    def expose(self, t: float, world_p_ball: np.ndarray) -> None:
        """Image synthesis, the camera hardware: expose both heads at time t (s) on the ball centre
        `world_p_ball` (m, world), each at its current true pan/tilt, and keep the images for `process`.

        A head under camera loss (which depends on t) delivers no image; before the ball reaches
        `visible_from_x` it is not in the field and the images are background. Each image is the window
        around the ball (`render_stack`: anti-aliased silhouette, pixel noise, quantisation), both heads in
        one stack. Touches neither servo state nor the delivery pipe; this is the simulation's cost, not the
        host's. It also tops up the pre-drawn per-tick random numbers (`_Draws`) when they are used up.
        """
        ball = (float(world_p_ball[0]), float(world_p_ball[1]), float(world_p_ball[2]))
        cfg = self.config
        loss = cfg.camera_loss
        blind = (False, False) if loss is None else (
            loss.camera == 0 and loss.t_start <= t < loss.t_end, loss.camera == 1 and loss.t_start <= t < loss.t_end)
        hidden = ball[0] > cfg.visible_from_x  # not yet in the vision system's field
        cams, sees = self._cams, self._sees
        for i, head in enumerate(self._heads):
            sees[i] = not (hidden or blind[i])
            if sees[i]:
                cams[i] = world_to_camera(head.mount, head.pan, head.tilt, ball)
        self._frame, self._unprocessed = self._render(t, blind), True
        self._draws.refill()  # here, so that the host's step never pays for a refill

    def _render(self, t: float, blind: tuple[bool, bool]) -> _Exposure:
        """Both windows into the preallocated buffers: layout, one pixel-noise draw for both, render (no pixel
        math and no draw while neither camera can see the ball)."""
        cfg, layout = self.config, self._layout
        bg, ball, top, _ = self._levels
        k, h, w = layout_windows(self._cams, self._sees, self._f, self._c, cfg.image_size, cfg.ball_radius, bg,
                                 ball - bg, layout)
        if k == 0:
            return _Exposure(t, blind, None, [None, None])
        size = k * h * w
        stack = self._pixels[:size].reshape(k, h, w)
        noise = self._noise[:size]
        noise_sd = cfg.pixel_noise_sd
        if noise_sd > 0:
            self._rng_pixels.standard_normal(out=noise)  # one draw for both cameras, as the (k, h, w) stack
        render_windows(layout, h, w, self._rays, noise.reshape(k, h, w), noise_sd, bg, ball, top, True, stack)
        origins = [(int(layout[i, U0]), int(layout[i, V0])) if layout[i, SEES] else None for i in range(2)]
        return _Exposure(t, blind, stack, origins)

    def _blobs_of(self, exposure: _Exposure) -> list[tuple[int, float, float, bool] | None]:
        """Threshold and first moments of both windows (compiled): per camera (pixel count, u px, v px, partial)
        or None (no window, fewer than min_pixels above threshold, or no weight)."""
        if exposure.stack is None:
            return [None, None]
        cfg, blobs = self.config, self._blobs
        bg, _, _, threshold = self._levels
        _, h, w = exposure.stack.shape
        window_moments(self._layout, h, w, exposure.stack, threshold, cfg.moments == "grey", bg, cfg.image_size,
                       self._mask[:h * w].reshape(h, w), self._grown[:h * w].reshape(h, w), blobs)
        out: list[tuple[int, float, float, bool] | None] = []
        for i, origin in enumerate(exposure.origins):
            count, m00, m10, m01, partial, found = blobs[i].tolist()  # the kernels' BLOB columns
            if origin is None or not found or count < cfg.min_pixels or m00 <= 0.0:
                out.append(None)
            else:
                out.append((int(count), origin[0] + m10 / m00, origin[1] + m01 / m00, bool(partial)))
        return out

    def process(self, t: float) -> StereoMeasurement | None:
        """What the host computes from the frame pair exposed at t (s) by `expose`, and returns.

        Threshold and first moments (`stack_moments`: the centroid) of each image, the encoder readings,
        the servo step of each head (it runs on the vision system itself: faults of the delivery do not
        affect it), outliers, the rays and their triangulation, the drop chain, the latency pipe. Returns
        the measurement delivered at t (captured `latency_ms` earlier), or None (see `last_status`). This is
        the part of the tick that counts in the controller's 1 kHz budget.
        """
        exposure = self._frame
        if not self._unprocessed or exposure.t != t:
            raise InputError("vision.process", f"needs the frame exposed at t = {t} s: call expose(t, ...) first")
        self._unprocessed = False
        blobs = self._blobs_of(exposure)
        enc, outliers, drop_draw, spike_draw = self._draws.take()
        f, c = self._f, self._c
        views = []
        for i, head in enumerate(self._heads):
            pan_m, tilt_m = head.pan + enc[2 * i], head.tilt + enc[2 * i + 1]  # encoders at capture, before the servo
            blob = blobs[i]
            direction = None if blob is None else camera_to_world_dir(
                pan_m, tilt_m, ((blob[1] - c) / f, (blob[2] - c) / f, 1.0))  # world direction of the centroid
            self._servo(head, direction, pan_m, tilt_m)
            views.append((blob, pan_m, tilt_m, direction))
        captured, status = self._measure(t, views, exposure.blind[0] or exposure.blind[1], outliers)
        if self._drop_frame(drop_draw) and captured is not None:
            captured, status = None, Status.DROPPED
        return self._deliver(t, captured, status, spike_draw)

    def _direction(self, pan_m: float, tilt_m: float, u: float, v: float) -> tuple[float, float, float]:
        """World direction (not unit) of image point (u, v) px, by the encoder readings pan_m, tilt_m (rad)."""
        f, c = self._f, self._c
        return camera_to_world_dir(pan_m, tilt_m, ((u - c) / f, (v - c) / f, 1.0))

    def _servo(self, head: _Head, direction: tuple[float, float, float] | None, pan_m: float, tilt_m: float,
               ) -> None:
        """Advance one head by one frame toward centring its blob, seen in world `direction` (or coasting
        without one)."""
        dt = self._dt
        head.frames_since_target += 1
        err_pan = err_tilt = 0.0
        if direction is not None:
            dx, dy, dz = direction
            tp, tt = math.atan2(dy, dx), math.atan2(dz, math.hypot(dx, dy))
            if head.target_pan is not None:
                a = self._rate_gain
                span = head.frames_since_target * dt
                head.target_rate_pan += a * (_wrap(tp - head.target_pan) / span - head.target_rate_pan)
                head.target_rate_tilt += a * ((tt - head.target_tilt) / span - head.target_rate_tilt)
            head.target_pan, head.target_tilt, head.frames_since_target = tp, tt, 0
            err_pan, err_tilt = _wrap(tp - pan_m), tt - tilt_m
        kp, kff, dv, vmax = self._kp, self._kff, self._dv, self._max_speed
        (pan_lo, pan_hi), (tilt_lo, tilt_hi) = self._pan_range, self._tilt_range
        head.pan, head.pan_rate = _motor_step(head.pan, head.pan_rate, kff * head.target_rate_pan + kp * err_pan,
                                              dv, vmax, pan_lo, pan_hi, dt)
        head.tilt, head.tilt_rate = _motor_step(head.tilt, head.tilt_rate,
                                                kff * head.target_rate_tilt + kp * err_tilt, dv, vmax, tilt_lo,
                                                tilt_hi, dt)

    def _measure(self, t: float, views: list[tuple], lost: bool, draws: list[float]) -> tuple[tuple | None, Status]:
        """Outliers, rays and triangulation of the captured pair. views: per camera (blob or None, encoder pan
        and tilt rad, world direction of the blob or None); draws: this tick's outlier uniforms. Returns the
        capture (t_capture, position, ray gap, the two cameras' CameraMeasurement fields) or None, and the
        status."""
        if lost:
            return None, Status.CAMERA_LOST
        if views[0][0] is None or views[1][0] is None:
            return None, Status.NOT_IN_VIEW
        p_outlier, top = self.config.outlier_probability, self.config.image_size - 1
        cams, rays = [], []
        for i, ((count, u, v, partial), pan_m, tilt_m, direction) in enumerate(views):
            outlier = draws[3 * i] < p_outlier
            if outlier:
                u, v = draws[3 * i + 1] * top, draws[3 * i + 2] * top
                direction = self._direction(pan_m, tilt_m, u, v)
            cams.append((u, v, pan_m, tilt_m, count, partial, outlier))
            rays.append((self._believed_mounts[i], direction))
        p, gap = midpoint(*rays[0], *rays[1])
        return (t, p, gap, cams[0], cams[1]), Status.OK

    def _drop_frame(self, draw: float) -> bool:
        """Advance the Gilbert-Elliott drop chain by one frame with this tick's uniform `draw`; True when this
        frame is dropped."""
        self._dropping = draw < (self._p_stay_drop if self._dropping else self._p_enter_drop)
        return self._dropping

    def _deliver(self, t: float, captured: tuple | None, status: Status, spike_draw: float,
                 ) -> StereoMeasurement | None:
        """Push the captured result into the latency pipe; pop what arrives now (built into a
        StereoMeasurement only then: frames lost in the pipe cost nothing)."""
        self._pipe.append((t, captured, status))
        spike = spike_draw < self.config.latency_spike_probability  # one draw every tick
        if self._stall_ticks > 0:
            self._stall_ticks -= 1
            self.last_status = Status.PENDING
            if self._stall_ticks > 0:
                return None
            while len(self._pipe) > self._latency_ticks + 1:  # the stall ends: frames captured during it are lost
                self._pipe.popleft()
        elif spike:
            self._stall_ticks = self._spike_ticks
            self.last_status = Status.PENDING
            return None
        if len(self._pipe) <= self._latency_ticks:
            self.last_status = Status.PENDING
            return None
        _, m, self.last_status = self._pipe.popleft()
        if m is None:
            return None
        t_capture, p, gap, cam0, cam1 = m
        position = np.array(p)
        position.setflags(write=False)
        cams = (CameraMeasurement(*cam0), CameraMeasurement(*cam1))
        return StereoMeasurement(t_capture, t, position, gap, cams, cam0[5] or cam1[5], cam0[6] or cam1[6])

    # -- debug --

    def last_images(self) -> tuple[np.ndarray, np.ndarray]:
        """The two full images (uint8, [v, u]) of the last exposure: the rendered windows pasted on a noise-free
        background (pixels outside the window are background by construction). Built on request only."""
        cfg = self.config
        out = [np.full((cfg.image_size, cfg.image_size), round(cfg.background_level), dtype=np.uint8)
               for _ in self._heads]
        if self._frame is not None and self._frame.stack is not None:
            windows = iter(self._frame.stack)
            for img, origin in zip(out, self._frame.origins, strict=True):
                if origin is not None:
                    win, (u0, v0) = next(windows), origin
                    img[v0:v0 + win.shape[0], u0:u0 + win.shape[1]] = win.astype(np.uint8)
        return out[0], out[1]
