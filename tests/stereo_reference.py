"""The host's vision step (moments to centroids, servo, rays, outliers, stereo) in plain Python, as it ran before it
was compiled (batbot.core.sensing.vision.frame_pipeline.host_step): the tests' oracle for it. Everything else (exposure,
rendering, moments, drop chain, delivery) is the core StereoVision's, so the two differ only in that step."""

from __future__ import annotations

import math

from batbot.core.sensing.vision.frame_pipeline import (
    COUNT,
    FOUND,
    FRAMES_SINCE,
    M00,
    M01,
    M10,
    PAN,
    PAN_RATE,
    PARTIAL,
    SEES,
    TARGET_PAN,
    TARGET_RATE_PAN,
    TARGET_RATE_TILT,
    TARGET_TILT,
    TILT,
    TILT_RATE,
    U0,
    V0,
    window_moments,
)
from batbot.core.sensing.vision.geometry import camera_to_world_dir, midpoint
from batbot.core.sensing.vision.stereo import CameraMeasurement, Status, StereoMeasurement
from batbot.core.sensing.vision.stereo import StereoVision as CompiledStereoVision

TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def _motor_step(angle: float, rate: float, rate_cmd: float, dv: float, max_speed: float, lo: float, hi: float,
                dt: float) -> tuple[float, float]:
    """One frame of a DD motor that follows a rate command within its acceleration, speed and travel limits."""
    change = rate_cmd - rate
    new_rate = rate + (dv if change > dv else -dv if change < -dv else change)
    new_rate = max_speed if new_rate > max_speed else -max_speed if new_rate < -max_speed else new_rate
    new_angle = angle + 0.5 * (rate + new_rate) * dt
    if new_angle <= lo:
        return lo, 0.0
    if new_angle >= hi:
        return hi, 0.0
    return new_angle, new_rate


class StereoVision(CompiledStereoVision):
    """The core StereoVision with `process`'s host step in Python on the same head-state rows."""

    def process(self, t: float) -> StereoMeasurement | None:
        exposure = self._frame
        assert self._unprocessed and exposure.t == t
        self._unprocessed = False
        blobs = self._blobs_of(exposure)
        row = self._draws.take()
        enc, outliers = self._draws.encoder[row].tolist(), self._draws.outlier[row].tolist()
        f, c = self._f, self._c
        views = []
        for i, head in enumerate(self._heads):
            pan_m, tilt_m = head[PAN] + enc[2 * i], head[TILT] + enc[2 * i + 1]  # encoders at capture
            blob = blobs[i]
            direction = None if blob is None else camera_to_world_dir(
                pan_m, tilt_m, ((blob[1] - c) / f, (blob[2] - c) / f, 1.0))
            self._servo_step(head, direction, pan_m, tilt_m)
            views.append((blob, pan_m, tilt_m, direction))
        captured, status = self._measure(t, views, exposure.blind[0] or exposure.blind[1], outliers)
        if self._drop_frame(self._draws.drop[row]) and captured is not None:
            captured, status = None, Status.DROPPED
        return self._deliver(t, captured, status, self._draws.spike[row])

    def _blobs_of(self, exposure) -> list[tuple[int, float, float, bool] | None]:
        """Per camera (pixel count, u px, v px, partial) from the compiled moments, or None."""
        blobs = self._blobs
        blobs[:, FOUND] = 0.0
        if exposure.stack is not None:
            _, h, w = exposure.stack.shape
            window_moments(self._layout, h, w, exposure.stack, self._levels[3], self.config.moments == "grey",
                           self._levels[0], self.config.image_size, self._mask[:h * w].reshape(h, w),
                           self._grown[:h * w].reshape(h, w), blobs)
        out = []
        for i in range(2):
            count, m00 = blobs[i, COUNT], blobs[i, M00]
            if not (self._layout[i, SEES] and blobs[i, FOUND] and count >= self.config.min_pixels and m00 > 0.0):
                out.append(None)
                continue
            u0, v0 = int(self._layout[i, U0]), int(self._layout[i, V0])
            out.append((int(count), u0 + blobs[i, M10] / m00, v0 + blobs[i, M01] / m00, bool(blobs[i, PARTIAL])))
        return out

    def _servo_step(self, head, direction, pan_m: float, tilt_m: float) -> None:
        """One frame of one head's servo toward its blob seen in world `direction` (or coasting without one)."""
        dt, gain, dv, kp, kff, vmax, pan_lo, pan_hi, tilt_lo, tilt_hi = self._servo.tolist()
        head[FRAMES_SINCE] += 1
        err_pan = err_tilt = 0.0
        if direction is not None:
            dx, dy, dz = direction
            tp, tt = math.atan2(dy, dx), math.atan2(dz, math.hypot(dx, dy))
            if not math.isnan(head[TARGET_PAN]):
                span = head[FRAMES_SINCE] * dt
                head[TARGET_RATE_PAN] += gain * (_wrap(tp - head[TARGET_PAN]) / span - head[TARGET_RATE_PAN])
                head[TARGET_RATE_TILT] += gain * ((tt - head[TARGET_TILT]) / span - head[TARGET_RATE_TILT])
            head[TARGET_PAN], head[TARGET_TILT], head[FRAMES_SINCE] = tp, tt, 0
            err_pan, err_tilt = _wrap(tp - pan_m), tt - tilt_m
        head[PAN], head[PAN_RATE] = _motor_step(head[PAN], head[PAN_RATE], kff * head[TARGET_RATE_PAN] + kp * err_pan,
                                                dv, vmax, pan_lo, pan_hi, dt)
        head[TILT], head[TILT_RATE] = _motor_step(head[TILT], head[TILT_RATE],
                                                  kff * head[TARGET_RATE_TILT] + kp * err_tilt, dv, vmax, tilt_lo,
                                                  tilt_hi, dt)

    def _measure(self, t: float, views: list[tuple], lost: bool, draws: list[float]) -> tuple[tuple | None, Status]:
        """Outliers, rays and the triangulation of the captured pair, or why there is none."""
        if lost:
            return None, Status.CAMERA_LOST
        if views[0][0] is None or views[1][0] is None:
            return None, Status.NOT_IN_VIEW
        p_outlier, top = self.config.outlier_probability, self.config.image_size - 1
        f, c = self._f, self._c
        cams, rays = [], []
        for i, ((count, u, v, partial), pan_m, tilt_m, direction) in enumerate(views):
            outlier = draws[3 * i] < p_outlier
            if outlier:
                u, v = draws[3 * i + 1] * top, draws[3 * i + 2] * top
                direction = camera_to_world_dir(pan_m, tilt_m, ((u - c) / f, (v - c) / f, 1.0))
            cams.append(CameraMeasurement(u, v, pan_m, tilt_m, count, partial, outlier))
            rays.append((tuple(self._believed_mounts[i].tolist()), direction))
        p, gap = midpoint(*rays[0], *rays[1])
        return (t, p, gap, cams[0], cams[1]), Status.OK
