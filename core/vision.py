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
noise, encoder noise, drops, outliers and calibration, each drawn a fixed number of times per tick, so
switching one fault on or off does not change the others' draws. Same seed, same measurements.

Cost (2 cameras, default config, 7 m/s throw from x = 2.5 m to the hitting plane): `bench_tick_us`,
~135-145 us per tick in CPython 3.11 (render ~2x30 us, of which Gaussian pixel noise ~2x10 us; moments
~2x15 us; servo, rays, triangulation, delivery ~25 us).
"""

from __future__ import annotations

import functools
import math
import time
from collections import deque
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from batbot.core.errors import InputError, input_error_from_validation

Vec3 = list[float]
TWO_PI = 2.0 * math.pi
_INDEX = np.arange(1024.0)  # pixel indices 0, 1, 2, ... (for the moments; image_size <= 1024)
_INDEX.setflags(write=False)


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
# hitting point (0.33, -0.85, -0.30)) on either side of the ball's lane (y = -0.35 and -1.35 m: a 1.0 m
# baseline centred on the lane at y = -0.85), at z = +0.30 m (1.40 m above the floor, about the height of the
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
# Initial angles aim both at the release region (2.5, -0.8, 0.1) m.
_CAM_A = (-0.60, -0.35, 0.30)
_CAM_B = (-0.60, -1.35, 0.30)
_RELEASE = (2.5, -0.8, 0.1)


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


def render_window(config: VisionConfig, camera_p_ball: tuple[float, float, float],
                  rng: np.random.Generator | None = None, quantise: bool = True,
                  ) -> tuple[np.ndarray, int, int] | None:
    """Render the ball into the window of the image that can contain it.

    camera_p_ball: ball centre in the camera frame (m). Returns (window, u0, v0): window[v - v0, u - u0] is
    the grey level (float64; integral after quantisation) of pixel (u, v); None when no pixel of the image
    can see the ball (behind the camera or outside the image). Noise is added when `rng` is given.
    """
    x, y, z = camera_p_ball
    dist = math.sqrt(x * x + y * y + z * z)
    radius = config.ball_radius
    if z <= radius or dist <= radius * 1.0001:
        return None
    f, c, n = config.focal_px, config.principal_point, config.image_size
    rho = math.asin(radius / dist)  # angular radius, rad
    xn, yn = x / z, y / z
    stretch = 1.0 + xn * xn + yn * yn  # radial image scale of an off-axis direction, relative to f
    box = _silhouette_box(f, c, n, x, y, z, rho)
    if box is None:
        return None
    u0, u1, v0, v1 = box
    ex, ey, ez = x / dist, y / dist, z / dist  # unit direction to the ball centre
    coords = _normalised_coords(n, f)
    un, vn = coords[u0:u1 + 1], coords[v0:v1 + 1]  # normalised image coordinates of the columns and rows
    img = (ex * un)[None, :] + (ey * vn + ez)[:, None]  # ray . e for the rays (un, vn, 1), not normalised
    norm = (un * un)[None, :] + (vn * vn + 1.0)[:, None]
    np.sqrt(norm, out=norm)
    img /= norm
    np.minimum(img, 1.0, out=img)
    np.arccos(img, out=img)  # gamma: angle of each pixel's ray from the ball centre, rad
    # grey = background + contrast * clip(0.5 + k (rho - gamma), 0, 1), k = px per rad near the blob (geometric
    # mean of the radial and tangential image scales), in place.
    bg, contrast = config.background_level, config.ball_level - config.background_level
    k = f * stretch**0.75
    img *= -contrast * k
    img += bg + contrast * (0.5 + k * rho)
    np.maximum(img, bg, out=img)
    np.minimum(img, config.ball_level, out=img)
    if rng is not None and config.pixel_noise_sd > 0:
        noise = rng.standard_normal(img.shape)
        noise *= config.pixel_noise_sd
        img += noise
    if quantise:
        np.rint(img, out=img)
        np.maximum(img, 0.0, out=img)
        np.minimum(img, 2**config.bit_depth - 1, out=img)
    return img, u0, v0


def _dilate(mask: np.ndarray) -> np.ndarray:
    """The mask grown by one pixel (3x3 neighbourhood), within its array."""
    rows = mask.copy()
    rows[1:] |= mask[:-1]
    rows[:-1] |= mask[1:]
    out = rows.copy()
    out[:, 1:] |= rows[:, :-1]
    out[:, :-1] |= rows[:, 1:]
    return out


def blob_moments(config: VisionConfig, window: np.ndarray, u0: int, v0: int) -> Blob | None:
    """Threshold the window and take its first moments. None when fewer than `min_pixels` are above."""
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
    n1 = config.image_size - 1
    h, wd = window.shape
    partial = bool((u0 == 0 and mask[:, 0].any()) or (v0 == 0 and mask[0, :].any())
                   or (u0 + wd - 1 == n1 and mask[:, -1].any()) or (v0 + h - 1 == n1 and mask[-1, :].any()))
    return Blob(count, u, v, partial)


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

@dataclass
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
    window: tuple[np.ndarray, int, int] | None = field(default=None, repr=False)  # last rendered window


def _wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def _motor_step(angle: float, rate: float, rate_cmd: float, servo: ServoConfig, lo: float, hi: float,
                dt: float) -> tuple[float, float]:
    """One frame of a DD motor that follows a rate command within its acceleration/speed/travel limits."""
    dv = servo.max_acceleration * dt
    new_rate = rate + min(max(rate_cmd - rate, -dv), dv)
    new_rate = min(max(new_rate, -servo.max_speed), servo.max_speed)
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
    """

    def __init__(self, config: VisionConfig, rng: np.random.Generator):
        if not isinstance(config, VisionConfig):
            raise InputError("vision", f"config must be a VisionConfig, got {type(config).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise InputError("vision.rng", f"needs a numpy.random.Generator, got {type(rng).__name__}")
        self.config = config
        (self._rng_pixels, self._rng_encoder, self._rng_drop, self._rng_outlier, rng_calib,
         self._rng_spike) = rng.spawn(6)  # the first five as before: adding a stream changes no draw
        self._heads = [_Head(tuple(map(float, cam.position))) for cam in config.cameras]
        pos_err = config.calibration_position_sd * rng_calib.standard_normal((2, 3))
        ang_err = config.calibration_angle_sd * rng_calib.standard_normal((2, 2))
        self._believed_mounts = [tuple(float(a + e) for a, e in zip(h.mount, pos_err[i], strict=True))
                                 for i, h in enumerate(self._heads)]  # m, the host's calibration
        self._encoder_offsets = ang_err  # rad, (camera, pan/tilt): reading = true + offset + noise
        p, burst = config.frame_drop_probability, config.frame_drop_mean_burst
        self._p_enter_drop = p / ((1.0 - p) * burst) if p > 0 else 0.0  # good -> bad
        self._p_stay_drop = 1.0 - 1.0 / burst  # bad -> bad
        self._pipe: deque[tuple[float, StereoMeasurement | None, Status]] = deque()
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
            head.window = None
        self._pipe.clear()
        self._stall_ticks = 0  # frames left in the current latency spike
        self._dropping = False
        self.last_status = Status.PENDING

    def pan_tilt(self) -> np.ndarray:
        """True (pan, tilt) rad of both heads, shape (2, 2), for logging."""
        return np.array([[h.pan, h.tilt] for h in self._heads])

    # -- the frame --

    def tick(self, t: float, world_p_ball: np.ndarray) -> StereoMeasurement | None:
        """Capture a frame pair at time t (s) of the ball centre `world_p_ball` (m), servo the heads, and
        return the measurement delivered at t (captured `latency_ms` earlier), or None (see `last_status`)."""
        ball = (float(world_p_ball[0]), float(world_p_ball[1]), float(world_p_ball[2]))
        cfg = self.config
        enc = cfg.encoder_noise_sd * self._rng_encoder.standard_normal(4) + self._encoder_offsets.ravel()
        loss = cfg.camera_loss
        blobs: list[Blob | None] = []
        readings: list[tuple[float, float]] = []
        lost = False
        hidden = ball[0] > cfg.visible_from_x  # not yet in the vision system's field
        for i, head in enumerate(self._heads):
            pan_m, tilt_m = head.pan + float(enc[2 * i]), head.tilt + float(enc[2 * i + 1])
            blind = loss is not None and loss.camera == i and loss.t_start <= t < loss.t_end
            lost |= blind
            if blind:
                head.window = None
            blob = None if blind or hidden else self._capture(head, ball)
            self._servo(head, blob, pan_m, tilt_m)
            blobs.append(blob)
            readings.append((pan_m, tilt_m))
        captured, status = self._measure(t, blobs, readings, lost)
        if self._drop_frame() and captured is not None:
            captured, status = None, Status.DROPPED
        return self._deliver(t, captured, status)

    def _capture(self, head: _Head, ball: tuple[float, float, float]) -> Blob | None:
        """Render the window around the ball in this head's image, keep it, return its blob."""
        p_cam = _world_to_camera(head.mount, head.pan, head.tilt, ball)
        head.window = render_window(self.config, p_cam, self._rng_pixels)
        return None if head.window is None else blob_moments(self.config, *head.window)

    def _servo(self, head: _Head, blob: Blob | None, pan_m: float, tilt_m: float) -> None:
        """Advance one head by one frame toward centring its blob (or coasting without one)."""
        cfg, servo, dt = self.config, self.config.servo, self.config.dt
        head.frames_since_target += 1
        err_pan = err_tilt = 0.0
        if blob is not None:
            f, c = cfg.focal_px, cfg.principal_point
            dx, dy, dz = _camera_to_world_dir(pan_m, tilt_m, ((blob.u - c) / f, (blob.v - c) / f, 1.0))
            tp, tt = math.atan2(dy, dx), math.atan2(dz, math.hypot(dx, dy))
            if head.target_pan is not None:
                a = dt / (servo.rate_filter_tau + dt)
                span = head.frames_since_target * dt
                head.target_rate_pan += a * (_wrap(tp - head.target_pan) / span - head.target_rate_pan)
                head.target_rate_tilt += a * ((tt - head.target_tilt) / span - head.target_rate_tilt)
            head.target_pan, head.target_tilt, head.frames_since_target = tp, tt, 0
            err_pan, err_tilt = _wrap(tp - pan_m), tt - tilt_m
        cmd_pan = servo.kff * head.target_rate_pan + servo.kp * err_pan
        cmd_tilt = servo.kff * head.target_rate_tilt + servo.kp * err_tilt
        head.pan, head.pan_rate = _motor_step(head.pan, head.pan_rate, cmd_pan, servo, *servo.pan_range, dt)
        head.tilt, head.tilt_rate = _motor_step(head.tilt, head.tilt_rate, cmd_tilt, servo, *servo.tilt_range, dt)

    def _measure(self, t: float, blobs: list[Blob | None], readings: list[tuple[float, float]], lost: bool,
                 ) -> tuple[StereoMeasurement | None, Status]:
        """Outliers, rays and triangulation of the captured pair (t_available is filled on delivery)."""
        cfg = self.config
        draws = self._rng_outlier.random((2, 3))  # always drawn: the stream stays aligned
        if lost:
            return None, Status.CAMERA_LOST
        if blobs[0] is None or blobs[1] is None:
            return None, Status.NOT_IN_VIEW
        cams, rays = [], []
        top, f, c = cfg.image_size - 1, cfg.focal_px, cfg.principal_point
        for i, (blob, (pan_m, tilt_m)) in enumerate(zip(blobs, readings, strict=True)):
            outlier = bool(draws[i, 0] < cfg.outlier_probability)
            u, v = (float(draws[i, 1]) * top, float(draws[i, 2]) * top) if outlier else (blob.u, blob.v)
            cams.append(CameraMeasurement(u, v, pan_m, tilt_m, blob.pixel_count, blob.partial, outlier))
            direction = _camera_to_world_dir(pan_m, tilt_m, ((u - c) / f, (v - c) / f, 1.0))
            rays.append((self._believed_mounts[i], direction))
        p, gap = _midpoint(*rays[0], *rays[1])
        position = np.array(p)
        position.setflags(write=False)
        m = StereoMeasurement(t, t, position, gap, (cams[0], cams[1]), cams[0].partial or cams[1].partial,
                              cams[0].outlier or cams[1].outlier)
        return m, Status.OK

    def _drop_frame(self) -> bool:
        """Advance the Gilbert-Elliott drop chain by one frame; True when this frame is dropped."""
        u = float(self._rng_drop.random())
        self._dropping = u < (self._p_stay_drop if self._dropping else self._p_enter_drop)
        return self._dropping

    def _deliver(self, t: float, captured: StereoMeasurement | None, status: Status) -> StereoMeasurement | None:
        """Push the captured result into the latency pipe; pop what arrives now."""
        self._pipe.append((t, captured, status))
        cfg = self.config
        spike = self._rng_spike.random() < cfg.latency_spike_probability  # one draw every tick
        if self._stall_ticks > 0:
            self._stall_ticks -= 1
            self.last_status = Status.PENDING
            if self._stall_ticks > 0:
                return None
            while len(self._pipe) > cfg.latency_ticks + 1:  # the stall ends: frames captured during it are lost
                self._pipe.popleft()
        elif spike:
            self._stall_ticks = round(cfg.latency_spike_ms * cfg.frame_rate_hz / 1000.0)
            self.last_status = Status.PENDING
            return None
        if len(self._pipe) <= cfg.latency_ticks:
            self.last_status = Status.PENDING
            return None
        _, m, self.last_status = self._pipe.popleft()
        if m is None:
            return None
        return StereoMeasurement(m.t_capture, t, m.position, m.ray_gap, m.cameras, m.partial, m.outlier)

    # -- debug --

    def last_images(self) -> tuple[np.ndarray, np.ndarray]:
        """The two full images (uint8, [v, u]) of the last tick: the rendered windows pasted on a noise-free
        background (pixels outside the window are background by construction). Built on request only."""
        cfg = self.config
        out = []
        for head in self._heads:
            img = np.full((cfg.image_size, cfg.image_size), round(cfg.background_level), dtype=np.uint8)
            if head.window is not None:
                win, u0, v0 = head.window
                img[v0:v0 + win.shape[0], u0:u0 + win.shape[1]] = win.astype(np.uint8)
            out.append(img)
        return out[0], out[1]


def bench_tick_us(config: VisionConfig | None = None, n: int = 2000, seed: int = 0) -> float:
    """Mean wall time (us) of one `tick` while tracking a 7 m/s ball from x = 2.5 m to the hitting plane."""
    cfg = config or VisionConfig()
    vision = StereoVision(cfg, np.random.default_rng(seed))
    p0, p1 = np.array([2.5, -0.8, 0.1]), np.array([0.33, -0.85, -0.30])
    duration = (p0[0] - p1[0]) / 7.0
    steps = max(1, min(n, round(duration * cfg.frame_rate_hz)))
    path = [p0 + (p1 - p0) * k / steps for k in range(steps)]
    total, count = 0.0, 0
    while count < n:
        vision.reset(p0)
        start = time.perf_counter()
        for k, p in enumerate(path):
            vision.tick(k * cfg.dt, p)
        total += time.perf_counter() - start
        count += len(path)
    return 1e6 * total / count
