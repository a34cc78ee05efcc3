"""The cameras' configuration: where the two pan/tilt heads stand, their optics, sensor, servo and faults.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator

from ...errors import input_error_from_validation
from ...validation import Frozen, finite_vector

Vec3 = list[float]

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


class CameraConfig(Frozen):
    """One active camera head: where it stands and where it looks at start."""

    position: Vec3 = list(_CAM_A)  # m, world: optical centre = intersection of the pan and tilt axes
    pan: float = Field(aim_angles(_CAM_A, _RELEASE)[0], ge=-math.pi, le=math.pi)  # rad, initial
    tilt: float = Field(aim_angles(_CAM_A, _RELEASE)[1], ge=-1.5, le=1.5)  # rad, initial

    @field_validator("position")
    @classmethod
    def _position(cls, value: list[float]) -> list[float]:
        return finite_vector(value, 3)


def _default_cameras() -> tuple[CameraConfig, CameraConfig]:
    pan_b, tilt_b = aim_angles(_CAM_B, _RELEASE)
    return CameraConfig(), CameraConfig(position=list(_CAM_B), pan=pan_b, tilt=tilt_b)


class ServoConfig(Frozen):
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


class CameraLoss(Frozen):
    """One camera delivers no images (blinded, unplugged, occluded) during [t_start, t_end) s."""

    camera: Literal[0, 1] = 0
    t_start: float = Field(0.0, ge=0.0)  # s, trial time
    t_end: float = Field(0.0, ge=0.0)  # s

    @model_validator(mode="after")
    def _ordered(self) -> CameraLoss:
        if self.t_end < self.t_start:
            raise ValueError(f"t_end must be >= t_start, got t_start={self.t_start}, t_end={self.t_end}")
        return self


class VisionConfig(Frozen):
    """The stereo active vision of the paper: optics, image, servo, noise and faults."""

    cameras: tuple[CameraConfig, CameraConfig] = Field(default_factory=_default_cameras)
    image_size: int = Field(128, ge=16, le=1024)  # px, square image (the CPV chip: 128x128)
    fov_deg: float = Field(16.0, gt=0.5, lt=120.0)  # deg, full field of view across the image
    bit_depth: int = Field(8, ge=1, le=8)  # bits per pixel (images are uint8)
    frame_rate_hz: float = Field(1000.0, ge=20.0, le=20000.0)  # Hz; one tick() per frame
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
