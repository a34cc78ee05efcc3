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
the two cameras at once and are compiled (`frame_pipeline.py`: the windows laid out in one stack padded to a common
size, one pixel-noise draw for both, rendering, moments, and the host's step on the heads' state array); the
numpy and plain-Python versions they reproduce are the tests' oracles (tests/vision_reference.py,
tests/stereo_reference.py). `make bench` times both steps (docs/speed.md).
"""
