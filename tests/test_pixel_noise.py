"""Pixel noise in the camera model's own frames (core/sensing/vision/): a still ball seen by heads that do not move
(servo gains 0, no encoder noise, no calibration error, no latency) gives frames that differ only by the pixel
noise. Checked against facts computed here: a background pixel's grey level has mean = the background level and
sd = sqrt(pixel_noise_sd^2 + 1/12) (Gaussian noise, then rounding to an integer level); the grey-moment centroid
u = sum w u / sum w (w = grey - background over the thresholded blob grown by one pixel) moves by
sd sqrt(sum (u - u_bar)^2) / sum w per frame (first order in the noise), and on average not at all."""

import math

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from batbot.core.sensing.vision.config import ServoConfig, VisionConfig
from batbot.core.sensing.vision.stereo import StereoVision

BALL = np.array([1.5, -0.82, -0.1])  # m, world: at rest, in front of both cameras
FRAMES = 300
STILL = dict(encoder_noise_sd=0.0, latency_ms=0, calibration_position_sd=0.0, calibration_angle_sd=0.0,
             servo=ServoConfig(kp=0.0, kff=0.0))  # the heads never move: only the pixel noise changes a frame


def frames(sd: float, n: int = FRAMES, aim=BALL, seed: int = 11):
    """n frames of the still ball with pixel noise sd (grey levels): the centroids (n, camera, (u, v)) px that
    `process` delivers, the full images (n, camera, v, u) and the config."""
    cfg = VisionConfig(pixel_noise_sd=sd, **STILL)
    vision = StereoVision(cfg, np.random.default_rng(seed))
    vision.reset(np.asarray(aim, float))
    centroids, images = [], []
    for k in range(n):
        m = vision.tick(k * cfg.dt, BALL)
        assert m is not None
        centroids.append([c.centroid for c in m.cameras])
        images.append(np.stack(vision.last_images()))
    return np.array(centroids), np.array(images), cfg


def grey_moments(img: np.ndarray, cfg: VisionConfig):
    """By hand from a noise-free image: the grown blob's centroid (u, v) px and, per unit of pixel noise, the sd
    of the centroid's u and v (px per grey level)."""
    img = img.astype(float)
    grown = binary_dilation(img > cfg.threshold, structure=np.ones((3, 3), bool))
    v, u = np.nonzero(grown)
    w = img[v, u] - cfg.background_level
    total = w.sum()
    ub, vb = (w * u).sum() / total, (w * v).sum() / total
    return (ub, vb), (math.sqrt(((u - ub) ** 2).sum()) / total, math.sqrt(((v - vb) ** 2).sum()) / total)


@pytest.fixture(scope="module")
def clean():
    return frames(0.0, n=5)


@pytest.fixture(scope="module")
def runs():
    return {sd: frames(sd) for sd in (0.5, 1.0, 2.0, 4.0, 8.0)}


def test_without_noise_every_frame_is_the_same_and_its_centroid_is_the_blobs(clean):
    """sd = 0: the frames are identical bit for bit, the centroid's scatter is exactly zero, and it is the grey
    moment centroid computed here from the image."""
    centroids, images, cfg = clean
    assert (images == images[0]).all() and (centroids == centroids[0]).all()
    assert centroids.std(axis=0).max() == 0.0
    for cam in range(2):
        (u, v), _ = grey_moments(images[0, cam], cfg)
        assert centroids[0, cam] == pytest.approx((u, v), abs=1e-9)


def test_frames_of_a_still_ball_differ_with_noise(runs, clean):
    """sd = 2: consecutive frames differ in both cameras (the noise is drawn anew each frame), but only in the
    window around the ball (elsewhere last_images is noise-free background)."""
    _, images, _ = runs[2.0]
    for cam in range(2):
        changed = [(images[k, cam] != images[k + 1, cam]).any() for k in range(10)]
        assert all(changed)
        varying = (images[:, cam] != images[0, cam]).any(axis=0)
        assert 50 < varying.sum() < 0.2 * varying.size
    assert not (images[0] == clean[1][0]).all()


@pytest.mark.parametrize("sd", [1.0, 4.0, 8.0])
def test_a_background_pixel_has_the_configured_noise(runs, clean, sd):
    """The window's background pixels (noise-free level 30): over frames and pixels their mean is 30 within four
    standard errors and their sd is sqrt(sd^2 + 1/12) (rounding adds 1/12 level^2) within 3 %."""
    _, images, cfg = runs[sd]
    assert cfg.background_level == 30.0
    still = clean[1][0]
    for cam in range(2):
        window = (images[:, cam] != cfg.background_level).any(axis=0)  # the pixels ever noisy: the window
        background = window & (still[cam] == cfg.background_level)
        values = images[:, cam][:, background].astype(float)
        assert background.sum() > 100
        want = math.sqrt(sd**2 + 1.0 / 12.0)
        assert abs(values.mean() - 30.0) < 4.0 * want / math.sqrt(values.size)
        assert values.std() == pytest.approx(want, rel=0.03)


def test_the_centroid_scatter_grows_with_the_pixel_noise_as_computed(runs, clean):
    """The sd of the delivered centroid over frames, per camera and axis: 0 without noise, then strictly growing
    with sd (0.5 to 8 grey levels) and within 15 % of sqrt(sd^2 + 1/12) times the per-level sd computed here from
    the noise-free blob."""
    _, still, cfg = clean
    per_level = np.array([grey_moments(still[0, cam], cfg)[1] for cam in range(2)])  # (camera, (u, v))
    scatter = {sd: runs[sd][0].std(axis=0) for sd in runs}
    sds = sorted(scatter)
    for lo, hi in zip(sds, sds[1:], strict=False):
        assert (scatter[hi] > scatter[lo]).all(), (lo, hi)
    for sd in sds:
        np.testing.assert_allclose(scatter[sd], per_level * math.sqrt(sd**2 + 1.0 / 12.0), rtol=0.15, err_msg=str(sd))
    ratio = scatter[8.0] / scatter[4.0]  # first order: proportional to sd (2x), not to sd^2 (4x) or sd^0 (1x)
    assert ((1.7 < ratio) & (ratio < 2.3)).all()


@pytest.mark.parametrize("sd", [2.0, 8.0])
def test_the_noise_is_zero_mean_the_centroid_unbiased(runs, clean, sd):
    """The mean centroid over 300 frames is the noise-free one within five standard errors of the mean plus the
    largest shift the rounding of the noise-free levels can cause (0.5 sum |u - u_bar| / sum w, by hand)."""
    centroids, _, cfg = runs[sd]
    still = clean[1][0]
    for cam in range(2):
        img = still[cam].astype(float)
        (ub, vb), _ = grey_moments(img, cfg)
        grown = binary_dilation(img > cfg.threshold, structure=np.ones((3, 3), bool))
        v, u = np.nonzero(grown)
        total = (img[v, u] - cfg.background_level).sum()
        rounding = 0.5 * np.array([np.abs(u - ub).sum(), np.abs(v - vb).sum()]) / total
        error = np.abs(centroids[:, cam].mean(axis=0) - clean[0][0, cam])
        bound = 5.0 * centroids[:, cam].std(axis=0) / math.sqrt(FRAMES) + rounding
        assert (error < bound).all(), (cam, error, bound)


def test_an_off_centre_ball_is_unbiased_too():
    """The heads aimed 3 cm beside the ball (its image off the centre, an asymmetric window): the noise-free
    centroid is the blob's, and the noisy mean stays on it within five standard errors plus the rounding bound."""
    aim = BALL + np.array([0.0, 0.03, -0.02])
    still_c, still_i, cfg = frames(0.0, n=2, aim=aim)
    noisy_c, _, _ = frames(4.0, n=FRAMES, aim=aim)
    for cam in range(2):
        (ub, vb), _ = grey_moments(still_i[0, cam], cfg)
        assert still_c[0, cam] == pytest.approx((ub, vb), abs=1e-9)
        assert abs(ub - 63.5) > 3.0  # off the image centre
        error = np.abs(noisy_c[:, cam].mean(axis=0) - still_c[0, cam])
        assert (error < 5.0 * noisy_c[:, cam].std(axis=0) / math.sqrt(FRAMES) + 0.02).all(), (cam, error)
