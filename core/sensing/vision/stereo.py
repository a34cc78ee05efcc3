"""The two active cameras tick by tick: expose, then process (centroids, servo, rays, stereo, faults,
delivery with latency). `StereoVision` is what a trial drives.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum
from typing import NamedTuple

import numpy as np

from ...errors import InputError
from .config import VisionConfig, aim_angles
from .frame_pipeline import (
    BLOB_COLUMNS,
    CAM_COLUMNS,
    CAMERA_LOST,
    HEAD_COLUMNS,
    LAYOUT_COLUMNS,
    MEASURED,
    NOT_IN_VIEW,
    PAN,
    SEES,
    TARGET_PAN,
    TILT,
    U0,
    V0,
    expose_layout,
    host_frame,
    render_windows,
    unit_rays,
)

# --- measurements ---------------------------------------------------------------------------------------------

class Status(StrEnum):
    """What happened to the measurement delivered (or not) at a tick."""

    OK = "ok"
    PENDING = "pending"  # latency: nothing captured long enough ago yet
    DROPPED = "dropped"  # the frame pair was lost on the way to the host
    NOT_IN_VIEW = "not_in_view"  # at least one camera has no blob (ball outside the image, behind, too small)
    CAMERA_LOST = "camera_lost"  # a camera delivered no image (the configured camera loss)


class CameraMeasurement(NamedTuple):
    """One camera's part of a stereo measurement (immutable; a named tuple: built at 1 kHz, where a frozen
    dataclass's construction costs 1 us more)."""

    u: float  # px, centroid column (delivered: an outlier if `outlier`)
    v: float  # px, centroid row
    pan: float  # rad, encoder reading at capture (with encoder noise)
    tilt: float  # rad, encoder reading at capture
    pixel_count: int  # pixels above threshold
    partial: bool  # the blob touches the image border
    outlier: bool  # truth for analysis: the centroid was replaced by a random one

    @property
    def centroid(self) -> tuple[float, float]:
        """(u, v) px."""
        return self.u, self.v


class StereoMeasurement(NamedTuple):
    """A triangulated ball position, as the host receives it (immutable, its position read-only; a named tuple, as
    CameraMeasurement)."""

    t_capture: float  # s, when both frames were exposed
    t_available: float  # s, when the host receives it (t_capture + latency)
    position: np.ndarray  # (3,) m, world: midpoint of the common perpendicular of the two rays
    ray_gap: float  # m, length of that perpendicular: a quality number (0 for perfect data)
    cameras: tuple[CameraMeasurement, CameraMeasurement]
    partial: bool  # some blob touches its image border (centroid biased)
    outlier: bool  # truth for analysis: some centroid is an injected outlier


_STATUS_OF = {MEASURED: Status.OK, NOT_IN_VIEW: Status.NOT_IN_VIEW, CAMERA_LOST: Status.CAMERA_LOST}

# --- state ----------------------------------------------------------------------------------------------------

@dataclass(slots=True)
class _Exposure:
    """What `expose` hands to `process`: the frame pair of one instant."""

    t: float  # s, exposure time
    blind: tuple[bool, bool]  # per camera: no image at all (camera loss)
    stack: np.ndarray | None  # (k, H, W) grey levels of the k windows that see the ball (a view of the buffer; where
    # each is in its image: the layout's rows, which stay the last exposure's)


@dataclass(frozen=True, slots=True)
class VisionState:
    """`StereoVision.snapshot`: the heads (true angles, rates, servo memory), the delivery pipe, the pre-drawn
    per-tick numbers, the pixel-noise stream, the latency spike and the drop chain."""

    heads: np.ndarray
    pipe: tuple
    draws: tuple
    pixel_noise: dict
    stall_ticks: int
    dropping: bool
    last_status: Status


class _Draws:
    """The per-tick random numbers of the encoder, outlier, drop and spike streams, drawn `ticks` frames ahead.

    A Generator's draws are sequential, so a block of B rows is exactly the next B per-tick draws of each
    stream (same values as drawing them tick by tick): every stream is still drawn a fixed number of times
    per tick, the streams stay independent and aligned, and the 1 kHz loop reads rows of arrays instead of
    making four small Generator calls (~0.5 us each) per tick.
    """

    def __init__(self, encoder: np.random.Generator, outlier: np.random.Generator, drop: np.random.Generator,
                 spike: np.random.Generator, encoder_sd: float, encoder_offsets: np.ndarray, ticks: int = 512):
        self._streams = encoder, outlier, drop, spike
        self._encoder_sd, self._encoder_offsets = encoder_sd, encoder_offsets.ravel()  # rad
        self._ticks = ticks
        self._next = self._size = 0
        # No block yet (the first `refill` draws one): empty blocks and the streams' states as given.
        self.encoder, self.outlier, self.drop, self.spike = np.empty((0, 4)), np.empty((0, 6)), [], []
        self._after_refill = tuple(g.bit_generator.state for g in self._streams)

    def refill(self) -> None:
        """Draw the next block (when the current one is used up; a no-op otherwise)."""
        if self._next < self._size:
            return
        encoder, outlier, drop, spike = self._streams
        b = self._ticks
        self.encoder = self._encoder_sd * encoder.standard_normal((b, 4)) + self._encoder_offsets
        self.outlier = outlier.random((b, 6))
        self.drop, self.spike = drop.random(b).tolist(), spike.random(b).tolist()
        self._next, self._size = 0, b
        self._after_refill = tuple(g.bit_generator.state for g in self._streams)  # (every `ticks` frames only)

    def snapshot(self) -> tuple:
        """The blocks, the position in them and the four streams' states after drawing them (the blocks are
        never written in place, so they are shared, not copied)."""
        return (self.encoder, self.outlier, self.drop, self.spike, self._next, self._size, self._after_refill)

    def restore(self, state: tuple) -> None:
        """Back to a `snapshot`: the same blocks, row and stream states."""
        self.encoder, self.outlier, self.drop, self.spike, self._next, self._size, self._after_refill = state
        for stream, stream_state in zip(self._streams, self._after_refill, strict=True):
            stream.bit_generator.state = stream_state

    def take(self) -> int:
        """This tick's row of the blocks: encoder[row] (offset + noise rad [pan0, tilt0, pan1, tilt1]), outlier[row]
        (uniforms [is, u, v] x 2), drop[row], spike[row] (uniforms)."""
        if self._next >= self._size:
            self.refill()
        row = self._next
        self._next += 1
        return row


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
        self._mounts = [tuple(map(float, cam.position)) for cam in config.cameras]  # m, true
        self._mount_array = np.array(self._mounts)  # (2, 3) m, for expose_layout
        self._heads = np.zeros((2, HEAD_COLUMNS))  # per head: pan, tilt (rad, true), rates, servo memory
        pos_err = config.calibration_position_sd * rng_calib.standard_normal((2, 3))
        ang_err = config.calibration_angle_sd * rng_calib.standard_normal((2, 2))
        self._believed_mounts = np.array([[float(a + e) for a, e in zip(m, pos_err[i], strict=True)]
                                          for i, m in enumerate(self._mounts)])  # m, the host's calibration
        # reading = true + offset + noise, rad, per (camera, pan/tilt)
        self._draws = _Draws(rng_encoder, rng_outlier, rng_drop, rng_spike, config.encoder_noise_sd, ang_err)
        p, burst = config.frame_drop_probability, config.frame_drop_mean_burst
        self._p_enter_drop = p / ((1.0 - p) * burst) if p > 0 else 0.0  # good -> bad
        self._p_stay_drop = 1.0 - 1.0 / burst  # bad -> bad
        # Constants of the 1 kHz loop, read once (the config's properties recompute them).
        servo = config.servo
        self._f, self._c, self._dt = config.focal_px, config.principal_point, config.dt
        # dt, the rate gain (low-pass of the target rate per frame), dv (rad/s per frame), kp, kff, max speed, ranges
        self._servo = np.array([self._dt, self._dt / (servo.rate_filter_tau + self._dt),
                                servo.max_acceleration * self._dt, servo.kp, servo.kff, servo.max_speed,
                                *servo.pan_range, *servo.tilt_range], float)
        self._cam_rows, self._found = np.zeros((2, CAM_COLUMNS)), np.zeros(4)
        self._latency_ticks = config.latency_ticks
        self._spike_ticks = round(config.latency_spike_ms * config.frame_rate_hz / 1000.0)
        self._pipe: deque[tuple[float, tuple | None, Status]] = deque()
        # The compiled kernels' buffers (core/sensing/vision/frame_pipeline.py), allocated once: nothing per tick.
        n = config.image_size
        self._rays = unit_rays(n, self._f)
        self._cams, self._sees = np.zeros((2, 3)), np.zeros(2, bool)
        self._layout, self._blobs = np.zeros((2, LAYOUT_COLUMNS)), np.zeros((2, BLOB_COLUMNS))
        self._pixels, self._noise = np.zeros(2 * n * n), np.zeros(2 * n * n)
        self._mask, self._grown = np.zeros(n * n, bool), np.zeros(n * n, bool)
        self._levels = (float(config.background_level), float(config.ball_level), float(2**config.bit_depth - 1),
                        float(config.threshold))
        self._no_window = np.zeros((0, 1, 1))  # the pixels of a frame in which neither camera sees the ball
        # host_frame's constants: (threshold, grey moments, background, image size) and (min pixels, outlier
        # probability, the last pixel)
        self._moment_constants = (self._levels[3], config.moments == "grey", self._levels[0], n)
        self._host_constants = (config.min_pixels, config.outlier_probability, n - 1)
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
        for head, mount, cam in zip(self._heads, self._mounts, self.config.cameras, strict=True):
            pan, tilt = aim_angles(mount, aim) if aim_at is not None else (cam.pan, cam.tilt)
            head[:] = 0.0
            head[PAN] = min(max(pan, self.config.servo.pan_range[0]), self.config.servo.pan_range[1])
            head[TILT] = min(max(tilt, self.config.servo.tilt_range[0]), self.config.servo.tilt_range[1])
            head[TARGET_PAN] = math.nan  # no target seen yet
        self._pipe.clear()
        self._frame, self._unprocessed = None, False
        self._stall_ticks = 0  # frames left in the current latency spike
        self._dropping = False
        self.last_status = Status.PENDING

    def snapshot(self) -> VisionState:
        """Everything a later frame depends on, after the last `process` (`restore` goes back to it; both
        cameras' scratch buffers are rewritten every frame and are not part of it)."""
        if self._unprocessed:
            raise InputError("vision.snapshot", "a frame is exposed and not processed yet: call process(t) first")
        return VisionState(self._heads.copy(), tuple(self._pipe), self._draws.snapshot(),
                           self._rng_pixels.bit_generator.state, self._stall_ticks, self._dropping, self.last_status)

    def restore(self, state: VisionState) -> None:
        """Back to the state of a `snapshot` of this trial's cameras (same config and noise streams): the next
        frames are then the ones that followed the snapshot."""
        self._heads[:] = state.heads
        self._pipe.clear()
        self._pipe.extend(state.pipe)
        self._draws.restore(state.draws)
        self._rng_pixels.bit_generator.state = state.pixel_noise
        self._stall_ticks, self._dropping, self.last_status = state.stall_ticks, state.dropping, state.last_status
        self._frame, self._unprocessed = None, False

    def pan_tilt(self) -> np.ndarray:
        """True (pan, tilt) rad of both heads, shape (2, 2), for logging."""
        return self._heads[:, PAN:TILT + 1].copy()  # (a slice copy: PAN and TILT are adjacent columns)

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
        x, y, z = float(world_p_ball[0]), float(world_p_ball[1]), float(world_p_ball[2])
        cfg = self.config
        loss = cfg.camera_loss
        blind = (False, False) if loss is None else (
            loss.camera == 0 and loss.t_start <= t < loss.t_end, loss.camera == 1 and loss.t_start <= t < loss.t_end)
        self._frame, self._unprocessed = self._render(t, x, y, z, blind), True
        self._draws.refill()  # here, so that the host's step never pays for a refill

    def _render(self, t: float, x: float, y: float, z: float, blind: tuple[bool, bool]) -> _Exposure:
        """Both windows of the ball centre (x, y, z) m into the preallocated buffers: the layout (the heads' view of
        it, expose_layout), one pixel-noise draw for both, render (no pixel math and no draw while neither camera can
        see the ball)."""
        cfg, layout = self.config, self._layout
        bg, ball, top, _ = self._levels
        k, h, w = expose_layout(x, y, z, x > cfg.visible_from_x, blind[0], blind[1], self._heads, self._mount_array,
                                self._f, self._c, cfg.image_size, cfg.ball_radius, bg, ball - bg, self._cams,
                                self._sees, layout)
        if k == 0:
            return _Exposure(t, blind, None)
        size = k * h * w
        stack = self._pixels[:size].reshape(k, h, w)
        noise = self._noise[:size]
        noise_sd = cfg.pixel_noise_sd
        if noise_sd > 0:
            self._rng_pixels.standard_normal(out=noise)  # one draw for both cameras, as the (k, h, w) stack
        render_windows(layout, h, w, self._rays, noise.reshape(k, h, w), noise_sd, bg, ball, top, True, stack)
        return _Exposure(t, blind, stack)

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
        stack = self._no_window if exposure.stack is None else exposure.stack
        _, h, w = stack.shape
        threshold, grey, bg, n = self._moment_constants
        min_pixels, p_outlier, top = self._host_constants
        draws = self._draws
        row = draws.take()
        # the moments of both windows (into self._blobs), then the host's step (heads, outliers, stereo)
        found = host_frame(self._layout, h, w, stack, threshold, grey, bg, n, self._mask, self._grown, self._blobs,
                           self._heads, min_pixels, draws.encoder[row], draws.outlier[row], p_outlier, top, self._f,
                           self._c, self._servo, exposure.blind[0] or exposure.blind[1], self._believed_mounts,
                           self._cam_rows, self._found)
        captured, status = None, _STATUS_OF[found]
        if found == MEASURED:
            (u0, v0, pan0, tilt0, n0, part0, out0), (u1, v1, pan1, tilt1, n1, part1, out1) = self._cam_rows.tolist()
            position = self._found[:3].copy()  # m, the triangulated centre (read-only from here on)
            position.flags.writeable = False
            captured = (t, position, float(self._found[3]),
                        CameraMeasurement(u0, v0, pan0, tilt0, int(n0), bool(part0), bool(out0)),
                        CameraMeasurement(u1, v1, pan1, tilt1, int(n1), bool(part1), bool(out1)))
        if self._drop_frame(draws.drop[row]) and captured is not None:
            captured, status = None, Status.DROPPED
        return self._deliver(t, captured, status, draws.spike[row])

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
        t_capture, position, gap, cam0, cam1 = m
        return StereoMeasurement(t_capture, t, position, gap, (cam0, cam1), cam0.partial or cam1.partial,
                                 cam0.outlier or cam1.outlier)

    # -- debug --

    def last_images(self) -> tuple[np.ndarray, np.ndarray]:
        """The two full images (uint8, [v, u]) of the last exposure: the rendered windows pasted on a noise-free
        background (pixels outside the window are background by construction). Built on request only."""
        cfg = self.config
        out = [np.full((cfg.image_size, cfg.image_size), round(cfg.background_level), dtype=np.uint8)
               for _ in self._heads]
        if self._frame is not None and self._frame.stack is not None:
            windows = iter(self._frame.stack)
            for img, row in zip(out, self._layout, strict=True):  # (the layout of the last exposure: `_frame`'s)
                if row[SEES]:
                    win, u0, v0 = next(windows), int(row[U0]), int(row[V0])
                    img[v0:v0 + win.shape[0], u0:u0 + win.shape[1]] = win.astype(np.uint8)
        return out[0], out[1]
