"""The ball's flight: the force law against closed forms and physical facts."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from batbot.core.world.ball import GRAVITY, ForceModel, fly, plane_crossing
from batbot.core.world.ball_config import BallConfig

BALL = BallConfig()
FORCES = ForceModel.of(BALL)
VACUUM = ForceModel.of(BALL.model_copy(update={"drag": False, "magnus": False}))


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.lists(st.floats(-8, 8), min_size=3, max_size=3))
def test_without_drag_and_spin_the_flight_is_the_parabola(p0, v0):
    flight = fly(p0, v0, [0.0, 30.0, 10.0], VACUUM, duration=0.5)
    t = np.linspace(0.0, 0.5, 11)
    expected = np.asarray(p0) + np.outer(t, v0) - 0.5 * GRAVITY * np.outer(t**2, [0, 0, 1])
    np.testing.assert_allclose(flight.position(t), expected, atol=1e-6)


def test_drag_gives_the_terminal_velocity_law():
    """Falling from rest under gravity and quadratic drag: v(t) = -v_T tanh(g t / v_T), v_T = sqrt(g/k)."""
    flight = fly([0, 0, 0], [0, 0, 0], [0, 0, 0], FORCES, duration=1.0)
    v_term = math.sqrt(GRAVITY / FORCES.k_drag)
    t = np.linspace(0.0, 1.0, 21)
    np.testing.assert_allclose(flight.state(t)[1][:, 2], -v_term * np.tanh(GRAVITY * t / v_term), atol=1e-6)


def test_drag_is_comparable_to_gravity_at_7_m_per_s():
    """The paper's light styrofoam ball: at 7 m/s the drag deceleration is of the order of g."""
    drag = FORCES.k_drag * 7.0**2
    assert 0.5 * GRAVITY < drag < 1.5 * GRAVITY
    assert np.linalg.norm(FORCES.acceleration([-7.0, 0, 0]) - [drag, 0, -GRAVITY]) < 1e-12  # opposes v


def test_magnus_deflects_toward_w_cross_v():
    v0, spin = np.array([-7.0, 0.0, 1.0]), np.array([0.0, 0.0, 40.0])  # sidespin about +z
    with_spin = fly([2.5, 0, 0], v0, spin, FORCES)
    without = fly([2.5, 0, 0], v0, [0, 0, 0], FORCES)
    t = 0.3
    deflection = with_spin.position(t) - without.position(t)
    direction = np.cross(spin, v0)
    assert deflection @ direction / np.linalg.norm(direction) > 0.05  # metres, toward w x v
    a_spin = FORCES.acceleration(v0, spin) - FORCES.acceleration(v0)
    np.testing.assert_allclose(np.cross(a_spin, direction), 0.0, atol=1e-12)  # parallel to w x v


def test_plane_crossing_is_on_the_plane_and_moving_toward_the_robot():
    flight = fly([2.5, -0.85, 0.35], [-7.0, 0.0, 1.3], [0, 0, 0], FORCES)
    t, p, v = plane_crossing(flight, 0.33)
    assert abs(p[0] - 0.33) < 1e-9 and v[0] < 0 and 0.3 < t < 0.45
    assert plane_crossing(flight, 5.0) is None


@settings(max_examples=20, deadline=None)
@given(st.floats(-8, -4), st.lists(st.floats(-40, 40), min_size=3, max_size=3))
def test_the_flight_at_many_times_is_the_flight_at_each_time(vx, spin):
    """The estimator evaluation takes the flight at every tick in one call (Flight.position of an array): the same
    floats, bit for bit, as one call per tick (its rows, and the committed estimate report, rest on that)."""
    flight = fly([2.5, -0.85, 0.35], [vx, 0.2, 1.3], spin, FORCES, duration=0.6)
    t = np.arange(601) * 0.001
    at_once = flight.position(t)
    one_by_one = np.array([flight.position(float(s)) for s in t])
    assert at_once.shape == (601, 3)
    assert np.array_equal(at_once, one_by_one)
