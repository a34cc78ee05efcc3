"""Stereo vision: two pan/tilt active cameras that render the ball, find its centroid, track it and triangulate it.

The paper's vision (section 3.1, batting algorithm step (i)): two 2-DOF active vision heads, each a
column-parallel vision chip (CPV) of 128x128 pixels, 8 bit, 1 kHz, on tilt/pan direct-drive motors. The
first image moment (centroid) of the ball's blob gives its image position; two cameras give r_o by
stereo; an image-based visual servo keeps the ball in both views. This module simulates that chain, one
1 ms tick at a time:

    true ball centre --pinhole--> exact silhouette of the sphere (an ellipse), anti-aliased
      --> + pixel noise --> 8-bit quantisation --> threshold --> first moments --> centroid (sub-pixel)
      --> pan/tilt servo (speed and acceleration limited DD motors: the camera can lose the ball)
      --> centroid + encoder angles --> a ray in the world; two rays --> midpoint + ray gap.

Frames and conventions (all SI, radians)
- World: the robot shoulder; x toward the pitcher, z up.
- Pan/tilt: azimuth/elevation of the optical axis. Pan psi turns the head about the world z axis through
  the mount (positive = toward +y, to the left seen from the robot); tilt theta then turns it about the
  panned, horizontal y axis (positive = look up). World-from-head rotation R_wh = Rz(psi) Ry(-theta): at
  psi = theta = 0 the optical axis is +x; in general it is (cos theta cos psi, cos theta sin psi,
  sin theta). The optical centre sits on both rotation axes (at the mount position).
- Camera frame (OpenCV style): z_c = optical axis, x_c = image right (= -head left), y_c = image down.
- Image: u = column, v = row, both in pixels, integer values at pixel centres, 0 .. N-1; the principal
  point is the image centre ((N-1)/2, (N-1)/2) = (63.5, 63.5) for N = 128; u = c + f x_c / z_c,
  v = c + f y_c / z_c with f = (N/2) / tan(fov/2) pixels. Arrays are indexed image[v, u].

Rendering: the image of a sphere is the set of rays that meet it: the angle gamma between a pixel's ray
and the direction of the ball centre is below rho = asin(R / distance). Each pixel's coverage is
clip(0.5 + k (rho - gamma), 0, 1) with k the local pixels per radian (a linear-edge anti-aliasing: exact
for a straight edge, symmetric about the silhouette, so the blob's centroid stays unbiased); only a small
window around the ball is rendered (the rest of the frame is background, far below threshold). The true
silhouette is an ellipse whose centre lies slightly outward of the projected ball centre off the optical
axis (about f tan(alpha) rho^2: < 0.1 px in this setup, < 0.3 mm in 3-D, ~0 while tracking); that is a
real bias of centroid stereo and is kept. Moments: the pixels above threshold, grown by one pixel so that
the anti-aliased rim counts, weighted by (grey - background): ~0.01 px from the ellipse centre without
noise (`moments="binary"`, the plain count of pixels above threshold, is ~0.1 px).

Servo (per axis, pan and tilt): the measured centroid and encoder angles give the direction of the ball,
i.e. the target angle theta*; command omega_cmd = k_ff * omega_hat + k_p * (theta* - theta_meas), where
omega_hat is the low-pass filtered rate of theta* (the ball's angular velocity seen from the mount). The
DD motor follows omega_cmd within its acceleration and speed limits and its travel range. Without a
centroid (ball out of view, camera lost) the servo coasts at omega_hat. The servo runs on the vision
system itself: frame drops, latency and outliers (faults of the delivery to the host) do not affect it.

Faults: frame drops (Gilbert-Elliott two-state chain: stationary probability p, geometric runs of mean
length B; B = 1 means isolated drops), outliers (a delivered centroid replaced by a uniformly random one;
flagged as truth for analysis, an estimator must not read the flag), latency (a measurement captured at
t is delivered at t + L), and the loss of one camera for an interval (no images: no measurement, the
servo coasts). Calibration error (optional): the host's mount positions and encoder zeros are off by
constants drawn once per StereoVision.

Not modelled: lens distortion, motion blur (a 1 ms exposure smears the ball by <= 1.3 px; its centroid is
the mid-exposure position), lighting gradients, occlusion by the arm or bat, the camera's own offset from
the pan/tilt axes.

Randomness: the generator handed in is split (`Generator.spawn`) into independent streams for pixel
noise, encoder noise, drops, outliers, calibration and latency spikes, each drawn a fixed number of times
per tick, so switching one fault on or off does not change the others' draws. Same seed, same
measurements. The per-tick draws of the encoder, outlier, drop and spike streams are taken 512 ticks
ahead in blocks (the same values as tick by tick: a Generator's draws are sequential); the pixel noise is
one draw per tick for both cameras' windows.

A tick is two steps (`StereoVision.tick` = `expose` then `process`): `expose` is the camera hardware, image
synthesis (simulation cost only); `process` is what is computed from the images (threshold, moments, the
servo step, rays, stereo, faults, delivery), the part that counts in the controller's 1 kHz budget. Both run on
the two cameras at once: the windows are rendered as one stack padded to a common size (`render_stack`) and
their moments taken in one pass (`stack_moments`); `render_window` and `blob_moments` are the one-camera
reference of the same model.

Cost (2 cameras, paper config, the benchmark's 7 m/s throw, CPython 3.11, numpy 2, a 2-core VM, GC off,
median / 99th percentile over 10 throws of 330 ticks, each call timed with perf_counter_ns):
`expose` ~52 / ~110-130 us (window geometry ~8 us, Gaussian pixel noise ~15 us: ~11 ns per sample, the
rest of the pixel math ~25 us); `process` ~34 / ~75-80 us (moments of both windows ~19 us; servo, rays,
triangulation, delivery ~15 us); a tick ~88 / ~165-190 us, against ~137 / ~235-330 us for the former
one-camera-at-a-time tick (of which ~66 us rendering).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from batbot.core.errors import InputError, input_error_from_validation

Vec3 = list[float]
TWO_PI = 2.0 * math.pi
_INDEX = np.arange(1024.0)  # pixel indices 0, 1, 2, ... (for the moments; image_size <= 1024)
_INDEX.setflags(write=False)
_ONE_INDEX = np.stack([np.ones(1024), _INDEX], axis=1)  # (1024, 2): rows (1, i), for the moments as matrix products
_ONE_INDEX.setflags(write=False)


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


def _finite3(value: list[float]) -> list[float]:
    if len(value) != 3:
        raise ValueError(f"needs 3 values, got {len(value)}")
    if not all(math.isfinite(v) for v in value):
        raise ValueError(f"every value must be finite, got {value}")
    return value


# --- configuration --------------------------------------------------------------------------------------------

# Default placement. Both cameras stand behind the hitting plane (x = -0.60 m, 0.93 m behind the nominal
# hitting point (0.33, -0.955, -0.10)) on either side of the ball's lane (y = -0.455 and -1.455 m: a 1.0 m
# baseline centred on the lane at y = -0.955), at z = +0.30 m (1.40 m above the floor, about the height of the
# thrower's hand, looking slightly down onto the hitting point). Why:
# - The ball comes almost straight at them, so its bearing changes slowly: a 7 m/s throw needs at most
#   ~4.5 rad/s and ~100 rad/s² per axis, near the hitting plane (a camera 1 m beside the lane would need
#   ~7 rad/s as the ball passes it), and the whole path from release (x = 2.5) to the hit stays within
#   +-30 deg of pan and 4-30 deg below the horizon.
# - Distance to the ball stays 1.2-3.1 m: with a 16 deg lens the ball's image radius is 6.5-17 px, always
#   well inside 128 px, and large enough for a sub-pixel centroid even at release.
# - The 1 m baseline gives a vergence angle of ~21 deg at x = 2.1 m (~49 deg at the hit): a 0.05 px
#   centroid error moves the depth by ~0.8 mm at the far end (Z² du / (B f)), ~0.2 mm at the hit.
# - They stand behind the shoulder plane (x < 0), outside the volume the bat sweeps in front of the robot,
#   and the ball, once hit, flies away from them. (Occlusion by the arm is not modelled.)
# Initial angles aim both at the release region (2.5, -0.955, 0.5) m.
_CAM_A = (-0.60, -0.455, 0.30)
_CAM_B = (-0.60, -1.455, 0.30)
_RELEASE = (2.5, -0.955, 0.5)


def aim_angles(world_p_mount: np.ndarray | list[float], world_p_target: np.ndarray | list[float],
               ) -> tuple[float, float]:
    """Pan and tilt (rad) that put the world point `world_p_target` on the optical axis of a head at the mount."""
    dx, dy, dz = (float(world_p_target[i]) - float(world_p_mount[i]) for i in range(3))
    return math.atan2(dy, dx), math.atan2(dz, math.hypot(dx, dy))


class CameraConfig(_Frozen):
    """One active camera head: where it stands and where it looks at start."""

    position: Vec3 = list(_CAM_A)  # m, world: optical centre = intersection of the pan and tilt axes
    pan: float = Field(aim_angles(_CAM_A, _RELEASE)[0], ge=-math.pi, le=math.pi)  # rad, initial
    tilt: float = Field(aim_angles(_CAM_A, _RELEASE)[1], ge=-1.5, le=1.5)  # rad, initial

    @field_validator("position")
    @classmethod
    def _position(cls, value: list[float]) -> list[float]:
        return _finite3(value)


def _default_cameras() -> tuple[CameraConfig, CameraConfig]:
    pan_b, tilt_b = aim_angles(_CAM_B, _RELEASE)
    return CameraConfig(), CameraConfig(position=list(_CAM_B), pan=pan_b, tilt=tilt_b)


class ServoConfig(_Frozen):
    """Pan/tilt visual servo and its direct-drive motors (same for both axes and both heads).

    Limits: a small DD motor (a few N m peak) turning a camera head of ~2e-3 kg m² could reach ~1000
    rad/s²; we take half of it, and 15 rad/s (2.4 rev/s, typical of DD motors). The default path needs
    ~4.5 rad/s and ~100 rad/s² at most, so the heads keep up with margin; lower the limits to make them fail.
    """

    kp: float = Field(80.0, ge=0.0, le=1000.0)  # 1/s: angle error -> rate command
    kff: float = Field(1.0, ge=0.0, le=2.0)  # feed-forward gain on the estimated target rate
    rate_filter_tau: float = Field(0.004, ge=0.0, le=0.5)  # s, low-pass time constant of the target-rate estimate
    max_speed: float = Field(15.0, gt=0.0, le=100.0)  # rad/s
    max_acceleration: float = Field(500.0, gt=0.0, le=1e5)  # rad/s²
    pan_range: tuple[float, float] = (-2.6, 2.6)  # rad, mechanical travel
    tilt_range: tuple[float, float] = (-1.2, 1.2)  # rad, mechanical travel (keeps away from the +-90 deg pole)

    @field_validator("pan_range", "tilt_range")
    @classmethod
    def _range(cls, value: tuple[float, float]) -> tuple[float, float]:
        lo, hi = value
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi and -math.pi <= lo and hi <= math.pi):
            raise ValueError(f"needs lo < hi within [-pi, pi] rad, got {value}")
        return value


class CameraLoss(_Frozen):
    """One camera delivers no images (blinded, unplugged, occluded) during [t_start, t_end) s."""

    camera: Literal[0, 1] = 0
    t_start: float = Field(0.0, ge=0.0)  # s, trial time
    t_end: float = Field(0.0, ge=0.0)  # s

    @model_validator(mode="after")
    def _ordered(self) -> CameraLoss:
        if self.t_end < self.t_start:
            raise ValueError(f"t_end must be >= t_start, got t_start={self.t_start}, t_end={self.t_end}")
        return self


class VisionConfig(_Frozen):
    """The stereo active vision of the paper: optics, image, servo, noise and faults."""

    cameras: tuple[CameraConfig, CameraConfig] = Field(default_factory=_default_cameras)
    image_size: int = Field(128, ge=16, le=1024)  # px, square image (the CPV chip: 128x128)
    fov_deg: float = Field(16.0, gt=0.5, lt=120.0)  # deg, full field of view across the image
    bit_depth: int = Field(8, ge=1, le=8)  # bits per pixel (images are uint8)
    frame_rate_hz: float = Field(1000.0, ge=50.0, le=20000.0)  # Hz; one tick() per frame
    ball_radius: float = Field(0.045, gt=0.001, le=0.5)  # m: must match BallConfig.radius
    # Imaging: a white ball on a dark background. Grey levels of `bit_depth`.
    background_level: float = Field(30.0, ge=0.0)  # grey level
    ball_level: float = Field(200.0, ge=0.0)  # grey level
    threshold: float = Field(115.0, ge=0.0)  # grey level; a pixel is ball when strictly above it
    # Moments: "grey" weighs each pixel of the thresholded blob grown by one pixel by (I - background_level),
    # so the anti-aliased rim counts (sub-pixel, ~0.01 px); "binary" counts pixels above threshold (a plain
    # CPV moment; ~0.1 px error on a 7 px ball).
    moments: Literal["grey", "binary"] = "grey"
    min_pixels: int = Field(3, ge=1)  # fewer pixels above threshold = no blob
    servo: ServoConfig = ServoConfig()
    # Noise.
    pixel_noise_sd: float = Field(2.0, ge=0.0, le=100.0)  # grey levels, Gaussian, per pixel per frame
    encoder_noise_sd: float = Field(3e-5, ge=0.0, le=0.1)  # rad, per reading (~ a 16-bit encoder's quantisation)
    # Calibration error: the host's model of each head is wrong by a constant, drawn once per StereoVision
    # (so once per trial): its mount position (m, per axis) and the zero of each encoder (rad). The servo is
    # immune (it works on image errors); the triangulation is not. Default: a good bench calibration,
    # 1 mm and 0.5 mrad, giving 3-8 mm position errors (pixel and encoder noise alone give < 1 mm).
    calibration_position_sd: float = Field(0.001, ge=0.0, le=0.1)  # m
    calibration_angle_sd: float = Field(0.0005, ge=0.0, le=0.1)  # rad
    # Where the ball can first be seen: the paper's system recognises it from x = 2.1 m (section 3.3,
    # Fig. 7); nearer the hand it is not yet in the cameras' field.
    visible_from_x: float = Field(2.1, ge=-5.0, le=50.0)  # m
    # Faults (off by default: they are experiments).
    latency_ms: int = Field(1, ge=0, le=1000)  # ms, capture -> delivery; a whole number of frames
    frame_drop_probability: float = Field(0.0, ge=0.0, lt=1.0)  # stationary share of dropped frames
    frame_drop_mean_burst: float = Field(1.0, ge=1.0, le=1e4)  # frames, mean length of a run of drops
    outlier_probability: float = Field(0.0, ge=0.0, le=1.0)  # per camera per frame: a random wrong centroid
    # Latency spikes (a host hiccup): with this probability per frame the delivery stalls for
    # latency_spike_ms; the frames captured meanwhile are lost but the newest, delivered when it ends.
    latency_spike_probability: float = Field(0.0, ge=0.0, le=1.0)
    latency_spike_ms: int = Field(20, ge=1, le=1000)  # ms
    camera_loss: CameraLoss | None = None

    @model_validator(mode="after")
    def _consistent(self) -> VisionConfig:
        top = 2**self.bit_depth - 1
        for name in ("background_level", "ball_level", "threshold"):
            if getattr(self, name) > top:
                raise ValueError(f"{name} must be <= {top} for {self.bit_depth} bit, got {getattr(self, name)}")
        if not self.background_level < self.threshold < self.ball_level:
            raise ValueError("needs background_level < threshold < ball_level, got "
                             f"{self.background_level}, {self.threshold}, {self.ball_level}")
        ticks = self.latency_ms * self.frame_rate_hz / 1000.0
        if abs(ticks - round(ticks)) > 1e-9:
            raise ValueError(f"latency_ms must be a whole number of frames at {self.frame_rate_hz} Hz, "
                             f"got {self.latency_ms} ms")
        p, burst = self.frame_drop_probability, self.frame_drop_mean_burst
        if p > 0 and p / ((1 - p) * burst) > 1:
            raise ValueError(f"frame_drop_probability {p} needs frame_drop_mean_burst >= {p / (1 - p):.3g}, "
                             f"got {burst}")
        return self

    @classmethod
    def parse(cls, raw: dict[str, Any], source: str = "vision") -> VisionConfig:
        """Validate a raw mapping (e.g. a TOML table); a bad field is one InputError line."""
        try:
            return cls(**raw)
        except ValidationError as exc:
            raise input_error_from_validation(source, exc) from None

    @property
    def focal_px(self) -> float:
        """Focal length (px): half the image width over tan(fov/2)."""
        return 0.5 * self.image_size / math.tan(math.radians(self.fov_deg) / 2.0)

    @property
    def principal_point(self) -> float:
        """u = v of the image centre (px)."""
        return 0.5 * (self.image_size - 1)

    @property
    def dt(self) -> float:
        """Frame period (s)."""
        return 1.0 / self.frame_rate_hz

    @property
    def latency_ticks(self) -> int:
        """Latency in frames."""
        return round(self.latency_ms * self.frame_rate_hz / 1000.0)


# --- geometry -------------------------------------------------------------------------------------------------

def camera_rotation(pan: float, tilt: float) -> np.ndarray:
    """World-from-camera rotation (3, 3): columns are the camera's x (image right), y (image down) and
    z (optical axis) in the world frame, for pan psi and tilt theta (rad)."""
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    return np.array([[sp, cp * st, cp * ct],
                     [-cp, sp * st, sp * ct],
                     [0.0, -ct, st]])


def _world_to_camera(mount: tuple[float, float, float], pan: float, tilt: float,
                     p: tuple[float, float, float]) -> tuple[float, float, float]:
    """Camera-frame coordinates (m) of world point p; scalar math (a few hundred ns)."""
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    dx, dy, dz = p[0] - mount[0], p[1] - mount[1], p[2] - mount[2]
    return (sp * dx - cp * dy,
            cp * st * dx + sp * st * dy - ct * dz,
            cp * ct * dx + sp * ct * dy + st * dz)


def _camera_to_world_dir(pan: float, tilt: float, d: tuple[float, float, float]) -> tuple[float, float, float]:
    """World direction of camera-frame direction d."""
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    x, y, z = d
    return (sp * x + cp * st * y + cp * ct * z,
            -cp * x + sp * st * y + sp * ct * z,
            -ct * y + st * z)


def project(config: VisionConfig, world_p_mount, pan: float, tilt: float, world_p) -> tuple[float, float] | None:
    """Image position (u, v) px of a world point seen from a head at the mount with pan/tilt (rad);
    None when the point is not in front of the camera. (The image may be exceeded: no clipping.)"""
    x, y, z = _world_to_camera(tuple(map(float, world_p_mount)), pan, tilt, tuple(map(float, world_p)))
    if z <= 1e-9:
        return None
    f, c = config.focal_px, config.principal_point
    return c + f * x / z, c + f * y / z


def back_project(config: VisionConfig, world_p_mount, pan: float, tilt: float, u: float, v: float,
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The world ray (origin m, unit direction) of image point (u, v) px of a head with pan/tilt (rad)."""
    f, c = config.focal_px, config.principal_point
    dx, dy, dz = _camera_to_world_dir(pan, tilt, ((u - c) / f, (v - c) / f, 1.0))
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    return np.array(world_p_mount, float), np.array([dx / n, dy / n, dz / n])


def triangulate(o1: np.ndarray, d1: np.ndarray, o2: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, float]:
    """Midpoint of the common perpendicular of two rays o + s d (unit d) and its length, the ray gap (m).

    Parallel rays have no unique answer: the midpoint of the origins' foot points is returned with the
    distance between the lines as the gap (the caller sees a huge, useless measurement)."""
    w = o1 - o2
    b = float(d1 @ d2)
    d, e = float(d1 @ w), float(d2 @ w)
    den = 1.0 - b * b
    if den < 1e-12:
        s, t = 0.0, e
    else:
        s, t = (b * e - d) / den, (e - b * d) / den
    p1, p2 = o1 + s * d1, o2 + t * d2
    return 0.5 * (p1 + p2), float(np.linalg.norm(p1 - p2))


def _midpoint(o1: tuple[float, float, float], d1: tuple[float, float, float], o2: tuple[float, float, float],
              d2: tuple[float, float, float]) -> tuple[tuple[float, float, float], float]:
    """`triangulate` in scalar math for the 1 kHz loop (a few us instead of ~10); directions need not be unit."""
    n1 = math.sqrt(d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2])
    n2 = math.sqrt(d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2])
    ax, ay, az = d1[0] / n1, d1[1] / n1, d1[2] / n1
    bx, by, bz = d2[0] / n2, d2[1] / n2, d2[2] / n2
    wx, wy, wz = o1[0] - o2[0], o1[1] - o2[1], o1[2] - o2[2]
    b = ax * bx + ay * by + az * bz
    d = ax * wx + ay * wy + az * wz
    e = bx * wx + by * wy + bz * wz
    den = 1.0 - b * b
    s, t = (0.0, e) if den < 1e-12 else ((b * e - d) / den, (e - b * d) / den)
    p1 = (o1[0] + s * ax, o1[1] + s * ay, o1[2] + s * az)
    p2 = (o2[0] + t * bx, o2[1] + t * by, o2[2] + t * bz)
    gap = math.sqrt((p1[0] - p2[0]) ** 2 + (p1[1] - p2[1]) ** 2 + (p1[2] - p2[2]) ** 2)
    return (0.5 * (p1[0] + p2[0]), 0.5 * (p1[1] + p2[1]), 0.5 * (p1[2] + p2[2])), gap


# --- rendering and moments -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Blob:
    """The first moments of the thresholded blob in one image."""

    pixel_count: int  # pixels above threshold
    u: float  # px, centroid column
    v: float  # px, centroid row
    partial: bool  # the blob touches the image border: part of it is outside, the centroid is biased


@functools.lru_cache(maxsize=8)
def _normalised_coords(n: int, f: float) -> np.ndarray:
    """(i - c) / f for the pixel indices i = 0 .. n-1 (read-only, cached per optics)."""
    out = (np.arange(n) - 0.5 * (n - 1)) / f
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=2)
def _unit_rays(n: int, f: float) -> np.ndarray:
    """(n, n, 3): the unit direction, camera frame, of every pixel's ray [v, u] (read-only, cached per optics:
    0.4 MB at 128 px), so that a window's cos(gamma) to the ball direction e is one matrix product rays[window] @ e."""
    coords = _normalised_coords(n, f)
    norms = np.sqrt((coords * coords)[None, :] + (coords * coords + 1.0)[:, None])  # |(un, vn, 1)|
    out = np.empty((n, n, 3))
    out[..., 0] = coords[None, :] / norms
    out[..., 1] = coords[:, None] / norms
    out[..., 2] = 1.0 / norms
    out.setflags(write=False)
    return out


def _silhouette_box(f: float, c: float, n: int, x: float, y: float, z: float, rho: float,
                    ) -> tuple[int, int, int, int] | None:
    """Pixel bounds (u0, u1, v0, v1), inclusive, of the sphere's image (an ellipse) plus a 1.5 px rim for the
    anti-aliasing, clipped to the image; None when it misses the image. Ball centre (x, y, z) in the camera
    frame, angular radius rho. Along the radial line the ellipse spans f tan(alpha -+ rho); its semi-axes
    are a = f sin(rho) cos(rho) / (cos²alpha - sin²rho) (radial) and b = f sin(rho) / sqrt(cos²alpha - sin²rho)."""
    r_xy = math.hypot(x, y)
    alpha = math.atan2(r_xy, z)
    den = math.cos(alpha) ** 2 - math.sin(rho) ** 2
    if alpha + rho >= 0.5 * math.pi - 1e-6 or den <= 0.0:  # the silhouette is unbounded: take the whole image
        return 0, n - 1, 0, n - 1
    cphi, sphi = (x / r_xy, y / r_xy) if r_xy > 0.0 else (1.0, 0.0)
    r_centre = 0.5 * f * (math.tan(alpha + rho) + math.tan(alpha - rho))
    a = f * math.sin(rho) * math.cos(rho) / den
    b = f * math.sin(rho) / math.sqrt(den)
    half_u = math.sqrt((a * cphi) ** 2 + (b * sphi) ** 2) + 1.5
    half_v = math.sqrt((a * sphi) ** 2 + (b * cphi) ** 2) + 1.5
    uc, vc = c + r_centre * cphi, c + r_centre * sphi
    u0, u1 = max(0, math.floor(uc - half_u)), min(n - 1, math.ceil(uc + half_u))
    v0, v1 = max(0, math.floor(vc - half_v)), min(n - 1, math.ceil(vc + half_v))
    if u0 > u1 or v0 > v1:
        return None
    return u0, u1, v0, v1


def _window_geometry(config: VisionConfig, camera_p_ball: tuple[float, float, float], f: float, c: float,
                     ) -> tuple[tuple[int, int, int, int], tuple[float, float, float], float, float] | None:
    """What the renderers need of one camera's view of the ball (centre `camera_p_ball`, m, camera frame):
    the window box (u0, u1, v0, v1) px, the unit direction e to the ball centre, and the affine map of a
    pixel's angle gamma (rad) to its noise-free grey level before clipping, grey = scale * gamma + offset;
    None when no pixel of the image can see the ball (behind the camera or outside the image). f, c: the
    config's focal length and principal point (px), passed in because the config's properties recompute them."""
    x, y, z = camera_p_ball
    dist = math.sqrt(x * x + y * y + z * z)
    radius = config.ball_radius
    if z <= radius or dist <= radius * 1.0001:
        return None
    rho = math.asin(radius / dist)  # angular radius, rad
    xn, yn = x / z, y / z
    stretch = 1.0 + xn * xn + yn * yn  # radial image scale of an off-axis direction, relative to f
    box = _silhouette_box(f, c, config.image_size, x, y, z, rho)
    if box is None:
        return None
    # grey = background + contrast * clip(0.5 + k (rho - gamma), 0, 1), k = px per rad near the blob (geometric
    # mean of the radial and tangential image scales); the clip is applied by the renderer.
    bg, contrast = config.background_level, config.ball_level - config.background_level
    k = f * stretch**0.75
    return box, (x / dist, y / dist, z / dist), -contrast * k, bg + contrast * (0.5 + k * rho)


def render_window(config: VisionConfig, camera_p_ball: tuple[float, float, float],
                  rng: np.random.Generator | None = None, quantise: bool = True,
                  ) -> tuple[np.ndarray, int, int] | None:
    """Render the ball into the window of the image that can contain it (one camera: the simple reference
    of `render_stack`).

    camera_p_ball: ball centre in the camera frame (m). Returns (window, u0, v0): window[v - v0, u - u0] is
    the grey level (float64; integral after quantisation) of pixel (u, v); None when no pixel of the image
    can see the ball (behind the camera or outside the image). Noise is added when `rng` is given.
    """
    geometry = _window_geometry(config, camera_p_ball, config.focal_px, config.principal_point)
    if geometry is None:
        return None
    (u0, u1, v0, v1), (ex, ey, ez), scale, offset = geometry
    coords = _normalised_coords(config.image_size, config.focal_px)
    un, vn = coords[u0:u1 + 1], coords[v0:v1 + 1]  # normalised image coordinates of the columns and rows
    img = (ex * un)[None, :] + (ey * vn + ez)[:, None]  # ray . e for the rays (un, vn, 1), not normalised
    norm = (un * un)[None, :] + (vn * vn + 1.0)[:, None]
    np.sqrt(norm, out=norm)
    img /= norm
    np.minimum(img, 1.0, out=img)
    np.arccos(img, out=img)  # gamma: angle of each pixel's ray from the ball centre, rad
    img *= scale
    img += offset
    _expose_sensor(config, img, rng, quantise)
    return img, u0, v0


def _expose_sensor(config: VisionConfig, img: np.ndarray, rng: np.random.Generator | None, quantise: bool) -> None:
    """In place, on noise-free grey levels before the clip (one image or a stack): clip to the background and
    ball levels, add the pixel noise (when `rng` is given; one draw for the whole array) and quantise."""
    np.maximum(img, config.background_level, out=img)
    np.minimum(img, config.ball_level, out=img)
    if rng is not None and config.pixel_noise_sd > 0:
        noise = rng.standard_normal(img.shape)
        noise *= config.pixel_noise_sd
        img += noise
    if quantise:
        np.rint(img, out=img)
        np.maximum(img, 0.0, out=img)
        np.minimum(img, 2**config.bit_depth - 1, out=img)


def render_stack(config: VisionConfig, camera_p_balls: list[tuple[float, float, float] | None],
                 rng: np.random.Generator | None = None, quantise: bool = True,
                 ) -> tuple[np.ndarray | None, list[tuple[int, int] | None]]:
    """Render several cameras' windows at once, as one stack of a common size (the 1 kHz path).

    camera_p_balls: per camera, the ball centre in its camera frame (m), or None for a camera that sees
    nothing. Returns (stack, origins): origins[i] is (u0, v0) of camera i's window, or None when it sees
    nothing (as `render_window`), and stack (k, H, W) holds the windows of the k cameras with an origin, in
    order (None when k = 0): stack[j, v - v0, u - u0] is the grey level of pixel (u, v). Every window has the
    largest camera's size (H, W), moved inward where it would cross the image border; the extra pixels are
    background plus noise, as the image is there. The model is `render_window`'s (without noise the pixels
    agree to ~1e-9 grey levels, float64 rounding of cos(gamma) near 1, and are the same integers once
    quantised); the numpy work is ~15 calls for all cameras: cos(gamma) is one matrix product per camera
    with a cached table of unit pixel rays, the rest runs on the whole stack.
    """
    f, c, n = config.focal_px, config.principal_point, config.image_size
    views = [None if p is None else _window_geometry(config, p, f, c) for p in camera_p_balls]
    live = [g for g in views if g is not None]
    if not live:
        return None, [None] * len(views)
    h = max([box[3] - box[2] for box, *_ in live]) + 1
    w = max([box[1] - box[0] for box, *_ in live]) + 1
    rays = _unit_rays(n, f)
    img = np.empty((len(live), h, w))
    origins: list[tuple[int, int]] = []
    for j, ((u0, _, v0, _), e, _, _) in enumerate(live):
        u0, v0 = min(u0, n - w), min(v0, n - h)  # the common size stays inside the image
        origins.append((u0, v0))
        np.matmul(rays[v0:v0 + h, u0:u0 + w], e, out=img[j])  # cos(gamma) of each pixel's ray to the ball centre
    np.minimum(img, 1.0, out=img)
    np.arccos(img, out=img)  # gamma, rad
    for j, (_, _, scale, offset) in enumerate(live):  # grey before the clip: per camera (its own k and rho)
        layer = img[j]
        layer *= scale
        layer += offset
    _expose_sensor(config, img, rng, quantise)  # one noise draw for all cameras
    it = iter(origins)
    return img, [None if g is None else next(it) for g in views]


def _dilate(mask: np.ndarray) -> np.ndarray:
    """The mask grown by one pixel (3x3 neighbourhood) within its last two axes (an image or a stack)."""
    rows = mask.copy()
    rows[..., 1:, :] |= mask[..., :-1, :]
    rows[..., :-1, :] |= mask[..., 1:, :]
    out = rows.copy()
    out[..., 1:] |= rows[..., :-1]
    out[..., :-1] |= rows[..., 1:]
    return out


def _partial(mask: np.ndarray, u0: int, v0: int, n: int) -> bool:
    """Whether the thresholded blob `mask` of a window at (u0, v0) px touches the border of an n px image."""
    h, w = mask.shape
    return bool((u0 == 0 and mask[:, 0].any()) or (v0 == 0 and mask[0, :].any())
                or (u0 + w == n and mask[:, -1].any()) or (v0 + h == n and mask[-1, :].any()))


def blob_moments(config: VisionConfig, window: np.ndarray, u0: int, v0: int) -> Blob | None:
    """Threshold the window and take its first moments (one camera: the simple reference of `stack_moments`).
    None when fewer than `min_pixels` are above."""
    mask = window > config.threshold
    count = int(np.count_nonzero(mask))
    if count < config.min_pixels:
        return None
    if config.moments == "grey":
        w = window - config.background_level
        w *= _dilate(mask)
    else:
        w = mask.astype(float)
    cols, rows = w.sum(axis=0), w.sum(axis=1)
    m00 = float(cols.sum())
    if m00 <= 0.0:  # only with a pathological noise draw
        return None
    u = u0 + float(cols @ _INDEX[:cols.size]) / m00
    v = v0 + float(rows @ _INDEX[:rows.size]) / m00
    return Blob(count, u, v, _partial(mask, u0, v0, config.image_size))


@functools.lru_cache(maxsize=256)
def _window_frames(k: int, h: int, w: int) -> np.ndarray:
    """Flat (k h w,) mask of the border pixels (first and last row and column) of k windows of h x w (read-only,
    cached per stack shape)."""
    frame = np.zeros((k, h, w), bool)
    frame[:, [0, -1], :] = True
    frame[:, :, [0, -1]] = True
    frame = frame.reshape(-1)
    frame.setflags(write=False)
    return frame


def _dilate_stack(mask: np.ndarray) -> np.ndarray:
    """`_dilate` of a stack (k, H, W) of masks in a few contiguous numpy calls. When no mask touches its
    window's border (one test: a dot product with the border pixels), the growth runs on the flat array: a
    shift by one pixel or one row then never carries a pixel into another row or window."""
    k, h, w = mask.shape
    flat = mask.reshape(-1)
    if h < 3 or w < 3 or np.dot(flat, _window_frames(k, h, w)):
        return _dilate(mask)
    rows = flat.copy()
    rows[1:] |= flat[:-1]
    rows[:-1] |= flat[1:]
    out = rows.copy()
    out[w:] |= rows[:-w]
    out[:-w] |= rows[w:]
    return out.reshape(k, h, w)


def stack_moments(config: VisionConfig, stack: np.ndarray, origins: list[tuple[int, int] | None],
                  ) -> list[tuple[int, float, float, bool] | None]:
    """`blob_moments` of every window of a `render_stack` stack (k, H, W) at once, with the same definition
    (threshold; grey: weights grey - background on the mask grown by one pixel; binary: the mask) in a fixed
    number of numpy calls for all windows. origins: `render_stack`'s, per camera (u0, v0) px or None (no
    window: no layer). Per camera (pixel_count, u px, v px, partial) as plain values, or None."""
    k, h, w = stack.shape
    mask = stack > config.threshold
    if config.moments == "grey":
        weights = stack - config.background_level
        weights *= _dilate_stack(mask)
    else:
        weights = mask
    # Two matrix products give every window's (m00, m10, m01): per row (sum, sum of u) = weights @ [1, u],
    # then [1, v] @ those over the rows.
    moments = (_ONE_INDEX[:h].T @ (weights @ _ONE_INDEX[:w])).tolist()  # (k, 2, 2): [[m00, m10], [m01, .]]
    n, layer = config.image_size, 0
    out: list[tuple[int, float, float, bool] | None] = []
    for origin in origins:
        if origin is None:
            out.append(None)
            continue
        u0, v0 = origin
        (m00, m10), (m01, _) = moments[layer]
        m = mask[layer]
        layer += 1
        count = int(np.count_nonzero(m))
        if count < config.min_pixels or m00 <= 0.0:  # m00 <= 0: only with a pathological noise draw
            out.append(None)
            continue
        partial = (u0 == 0 or v0 == 0 or u0 + w == n or v0 + h == n) and _partial(m, u0, v0, n)  # cheap test first
        out.append((count, u0 + m10 / m00, v0 + m01 / m00, partial))
    return out


# --- measurements ---------------------------------------------------------------------------------------------

class Status(StrEnum):
    """What happened to the measurement delivered (or not) at a tick."""

    OK = "ok"
    PENDING = "pending"  # latency: nothing captured long enough ago yet
    DROPPED = "dropped"  # the frame pair was lost on the way to the host
    NOT_IN_VIEW = "not_in_view"  # at least one camera has no blob (ball outside the image, behind, too small)
    CAMERA_LOST = "camera_lost"  # a camera delivered no image (the configured camera loss)


@dataclass(frozen=True)
class CameraMeasurement:
    """One camera's part of a stereo measurement."""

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


@dataclass(frozen=True)
class StereoMeasurement:
    """A triangulated ball position, as the host receives it."""

    t_capture: float  # s, when both frames were exposed
    t_available: float  # s, when the host receives it (t_capture + latency)
    position: np.ndarray  # (3,) m, world: midpoint of the common perpendicular of the two rays
    ray_gap: float  # m, length of that perpendicular: a quality number (0 for perfect data)
    cameras: tuple[CameraMeasurement, CameraMeasurement]
    partial: bool  # some blob touches its image border (centroid biased)
    outlier: bool  # truth for analysis: some centroid is an injected outlier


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
    stack: np.ndarray | None  # (k, H, W) grey levels of the k windows that see the ball (see render_stack)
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
        p_cams = [None if hidden or blind[i] else _world_to_camera(head.mount, head.pan, head.tilt, ball)
                  for i, head in enumerate(self._heads)]
        stack, origins = render_stack(cfg, p_cams, self._rng_pixels)
        self._draws.refill()  # here, so that the host's step never pays for a refill
        self._frame, self._unprocessed = _Exposure(t, blind, stack, origins), True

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
        blobs = [None, None] if exposure.stack is None else stack_moments(self.config, exposure.stack, exposure.origins)
        enc, outliers, drop_draw, spike_draw = self._draws.take()
        f, c = self._f, self._c
        views = []
        for i, head in enumerate(self._heads):
            pan_m, tilt_m = head.pan + enc[2 * i], head.tilt + enc[2 * i + 1]  # encoders at capture, before the servo
            blob = blobs[i]
            direction = None if blob is None else _camera_to_world_dir(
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
        return _camera_to_world_dir(pan_m, tilt_m, ((u - c) / f, (v - c) / f, 1.0))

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
        p, gap = _midpoint(*rays[0], *rays[1])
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
