"""The outcome classifier's thresholds at their edges (core/experiments/outcome.py): the bat's speed is taken along
the contact normal (not its magnitude), and the time window's early and late edges are each its own field.

Every expected outcome here is decided by hand from OutcomeConfig's documented rules, on contacts whose figures
are exact binary fractions where an edge is tested (so `<` against `<=` is decided by the rule, not by rounding).
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from batbot.core.experiments.outcome import Contact, Outcome, classify
from batbot.core.experiments.outcome_config import OutcomeConfig

PLANNED = 0.5  # s, the planned impact of every contact below


def unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def contact(**changes) -> Contact:
    """A good hit at the planned impact: a 6 m/s bat along the normal +x into a 7 m/s ball, which leaves at
    11 m/s straight back toward the pitcher (azimuth 0 deg, elevation ~10 deg), with 0.25 N s of normal impulse."""
    values = dict(t=PLANNED, q5=0.55, normal=np.array([1.0, 0.0, 0.0]), impulse=0.25, steps=1,
                  bat_velocity=np.array([6.0, 0.0, 0.0]), bat_velocity_after=np.array([5.5, 0.0, 0.0]),
                  ball_velocity_in=np.array([-7.0, 0.0, 0.0]), ball_velocity_out=np.array([11.0, 0.0, 2.0]))
    values.update(changes)
    return Contact(**values)


DEFAULT = OutcomeConfig()


def outcome(config: OutcomeConfig = DEFAULT, **changes) -> Outcome:
    return classify(contact(**changes), True, PLANNED, config)


def test_the_reference_contact_is_batted():
    assert outcome() is Outcome.BATTED


# ---- the bat's speed along the normal ---------------------------------------------------------------------------

def test_a_bat_fast_across_the_normal_but_slow_along_it_is_a_parked_bat():
    """A tilted normal n; the bat moves at 1 m/s along n (below the 2 m/s threshold) and at 12 m/s across it:
    |v| = 12.04 m/s is far above the threshold, yet the bat barely pushes into the ball: parked_bat."""
    n = unit([1.0, 0.4, -0.3])
    across = unit(np.cross(n, [0.0, 0.0, 1.0]))
    v = 1.0 * n + 12.0 * across
    assert np.linalg.norm(v) > 10.0
    c = contact(normal=n, bat_velocity=v)
    assert c.bat_normal_speed == pytest.approx(1.0, abs=1e-12)  # v . n by hand
    assert classify(c, True, PLANNED, OutcomeConfig()) is Outcome.PARKED_BAT


def test_a_bat_fast_along_the_normal_and_slow_across_it_is_batted():
    """The converse: 3 m/s along the same tilted normal, 0.2 m/s across it (|v| = 3.007 m/s): batted."""
    n = unit([1.0, 0.4, -0.3])
    across = unit(np.cross(n, [0.0, 0.0, 1.0]))
    assert outcome(normal=n, bat_velocity=3.0 * n + 0.2 * across) is Outcome.BATTED


def test_a_bat_moving_away_from_the_ball_is_a_parked_bat_however_fast():
    """5 m/s along -n: the bat retreats from the ball (normal speed -5 m/s < 2 m/s), though |v| = 5 m/s."""
    assert outcome(bat_velocity=np.array([-5.0, 0.0, 0.0])) is Outcome.PARKED_BAT


@pytest.mark.parametrize(("speed", "expected"), [(2.0, Outcome.BATTED), (math.nextafter(2.0, 0.0), Outcome.PARKED_BAT)])
def test_the_bat_speed_threshold_is_inclusive(speed, expected):
    """'slower than min_bat_speed' is parked: exactly 2 m/s along the normal is not (plus 4 m/s across it)."""
    assert outcome(bat_velocity=np.array([speed, 4.0, 0.0])) is expected


@pytest.mark.parametrize(("threshold", "speed", "expected"), [
    (3.5, 3.4, Outcome.PARKED_BAT), (3.5, 3.6, Outcome.BATTED), (0.5, 0.6, Outcome.BATTED),
    (0.5, 0.4, Outcome.PARKED_BAT)])
def test_the_bat_speed_threshold_is_the_configured_one(threshold, speed, expected):
    """The threshold comes from the config, not the default 2 m/s."""
    assert outcome(OutcomeConfig(min_bat_speed=threshold), bat_velocity=np.array([speed, 0.0, 1.5])) is expected


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.9, 0.9), st.floats(-0.9, 0.9), st.floats(-8.0, 8.0), st.floats(0.0, 15.0),
       st.floats(0.0, 2 * np.pi), st.floats(0.5, 4.0))
def test_parked_iff_the_speed_along_the_normal_is_below_the_threshold(ny, nz, along, across, phase, threshold):
    """For any normal n (within 65 deg of +x), any speed along it and any speed across it: parked_bat exactly when
    the hand-computed speed along n is below min_bat_speed, batted otherwise (the exit is fair throughout)."""
    n = unit([1.0, ny, nz])
    e1 = unit(np.cross(n, [0.0, 0.0, 1.0]))
    e2 = np.cross(n, e1)
    v = along * n + across * (math.cos(phase) * e1 + math.sin(phase) * e2)
    if abs(along - threshold) < 1e-9:
        return  # at the edge itself rounding decides; the edge has its own test
    got = outcome(OutcomeConfig(min_bat_speed=threshold), normal=n, bat_velocity=v)
    assert got is (Outcome.PARKED_BAT if along < threshold else Outcome.BATTED)


# ---- the time window: unequal edges ----------------------------------------------------------------------------

WINDOW = OutcomeConfig(window_before=0.125, window_after=0.25)  # s: exact binary fractions, unequal on purpose


@pytest.mark.parametrize(("t", "expected"), [
    (PLANNED - 0.125, Outcome.BATTED),  # exactly on the early edge: inside
    (PLANNED - 0.124, Outcome.BATTED),  # just inside the early edge
    (PLANNED - 0.126, Outcome.OFF_WINDOW),  # just outside the early edge
    (PLANNED - 0.2, Outcome.OFF_WINDOW),  # inside the late edge's width, but early: outside
    (PLANNED + 0.25, Outcome.BATTED),  # exactly on the late edge: inside
    (PLANNED + 0.249, Outcome.BATTED),  # just inside the late edge
    (PLANNED + 0.251, Outcome.OFF_WINDOW),  # just outside the late edge
    (PLANNED + 0.2, Outcome.BATTED),  # beyond the early edge's width, but late: inside
    (PLANNED, Outcome.BATTED),
])
def test_an_unequal_window_uses_each_edge_on_its_own_side(t, expected):
    """window_before = 125 ms, window_after = 250 ms around the planned impact at 0.5 s: a contact at t is in
    the window iff -125 ms <= t - 0.5 s <= +250 ms (edges included)."""
    assert outcome(WINDOW, t=t) is expected


@pytest.mark.parametrize(("before", "after"), [(0.0, 0.25), (0.25, 0.0)])
def test_a_zero_width_edge_admits_only_its_own_side(before, after):
    """One edge zero: a contact 10 ms on that side is off the window, 10 ms on the other side is not."""
    config = OutcomeConfig(window_before=before, window_after=after)
    early, late = outcome(config, t=PLANNED - 0.01), outcome(config, t=PLANNED + 0.01)
    assert (early, late) == ((Outcome.OFF_WINDOW, Outcome.BATTED) if before == 0.0 else
                             (Outcome.BATTED, Outcome.OFF_WINDOW))
    assert outcome(config, t=PLANNED) is Outcome.BATTED


def test_the_window_is_relative_to_the_planned_impact():
    """The same contact time is in or out of the window depending on the planned impact passed in."""
    c = contact(t=0.75)
    assert classify(c, True, 0.75, WINDOW) is Outcome.BATTED
    assert classify(c, True, 0.45, WINDOW) is Outcome.OFF_WINDOW  # 300 ms late
    assert classify(c, True, 0.9, WINDOW) is Outcome.OFF_WINDOW  # 150 ms early


# ---- the other thresholds at their edges, and the order of the checks -------------------------------------------

@pytest.mark.parametrize(("impulse", "expected"), [(0.25, Outcome.BATTED), (math.nextafter(0.25, 0.0), Outcome.GRAZE)])
def test_the_impulse_threshold_is_inclusive_and_configured(impulse, expected):
    """min_normal_impulse = 0.25 N s: exactly 0.25 N s is a push, anything below a graze."""
    assert outcome(OutcomeConfig(min_normal_impulse=0.25), impulse=impulse) is expected


def test_a_graze_is_a_graze_even_off_the_window_and_from_a_parked_bat():
    """The checks' order: too little impulse decides before the window and the bat speed."""
    assert outcome(impulse=0.001, t=PLANNED + 0.3, bat_velocity=np.zeros(3)) is Outcome.GRAZE


def test_off_window_decides_before_the_bat_speed_and_the_exit():
    """A contact outside the window is off_window whatever the bat and the exit direction."""
    assert outcome(t=PLANNED + 0.3, bat_velocity=np.zeros(3), ball_velocity_out=np.array([-3.0, 0, 0])) \
        is Outcome.OFF_WINDOW


def test_a_parked_bat_decides_before_the_exit_direction():
    assert outcome(bat_velocity=np.zeros(3), ball_velocity_out=np.array([-3.0, 0.0, 0.0])) is Outcome.PARKED_BAT


def exit_at(azimuth_deg: float, elevation_deg: float, speed: float = 10.0) -> np.ndarray:
    """An exit velocity (m/s) at the given azimuth (from +x toward +y) and elevation."""
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    return speed * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])


FAIR = OutcomeConfig(fair_azimuth=30.0, min_elevation=-10.0, max_elevation=50.0)  # deg, asymmetric on purpose


@pytest.mark.parametrize(("azimuth", "elevation", "expected"), [
    (29.0, 0.0, Outcome.BATTED), (31.0, 0.0, Outcome.FOUL),  # the azimuth edge, to the left
    (-29.0, 0.0, Outcome.BATTED), (-31.0, 0.0, Outcome.FOUL),  # and to the right (|azimuth|)
    (0.0, 49.0, Outcome.BATTED), (0.0, 51.0, Outcome.FOUL),  # the upper elevation edge
    (0.0, -9.0, Outcome.BATTED), (0.0, -11.0, Outcome.FOUL),  # the lower one
    (0.0, -40.0, Outcome.FOUL), (0.0, 20.0, Outcome.BATTED),  # inside -50..+10 (the edges swapped) or not
    (179.0, 0.0, Outcome.FOUL),  # back toward the catcher
])
def test_the_fair_wedge_edges_are_the_configured_ones(azimuth, elevation, expected):
    """Fair: |azimuth| <= 30 deg and -10 deg <= elevation <= 50 deg (angles of the exit velocity by hand)."""
    assert outcome(FAIR, ball_velocity_out=exit_at(azimuth, elevation)) is expected


def test_the_fair_wedge_edges_are_inclusive():
    """An exit at exactly 45 deg azimuth (vx = vy) is fair under the default 45 deg wedge; at exactly 60 deg
    elevation (vz = |v_xy|) it is fair under a 45 deg limit, and so at exactly -45 deg under a -45 deg limit."""
    assert outcome(ball_velocity_out=np.array([8.0, 8.0, 0.0])) is Outcome.BATTED
    config = OutcomeConfig(max_elevation=45.0, min_elevation=-45.0)
    assert contact(ball_velocity_out=np.array([6.0, 0.0, 6.0])).exit_elevation == 45.0
    assert outcome(config, ball_velocity_out=np.array([6.0, 0.0, 6.0])) is Outcome.BATTED
    assert outcome(config, ball_velocity_out=np.array([6.0, 0.0, -6.0])) is Outcome.BATTED
    assert outcome(config, ball_velocity_out=np.array([6.0, 0.0, 6.1])) is Outcome.FOUL


def test_restitution_needs_an_approach():
    """The effective coefficient along the normal: -(separation) / (approach); no approach, no coefficient."""
    c = contact(bat_velocity=np.array([6.0, 0.0, 0.0]), ball_velocity_in=np.array([-7.0, 0.0, 0.0]),
                bat_velocity_after=np.array([5.0, 0.0, 0.0]), ball_velocity_out=np.array([11.0, 3.0, 2.0]))
    assert c.restitution == pytest.approx((11.0 - 5.0) / (7.0 + 6.0), rel=1e-12)
    receding = contact(bat_velocity=np.array([-8.0, 0.0, 0.0]), ball_velocity_in=np.array([-7.0, 0.0, 0.0]))
    assert math.isnan(receding.restitution)  # the ball never closes on the bat: (-7) - (-8) = +1 m/s apart


# ---- the documented defaults and the config's own check ----------------------------------------------------------

def test_the_defaults_are_the_documented_thresholds():
    """The paper's 48 ms timing tolerance on both sides (section 4.4), 0.02 N s (2.1 m/s of a 9.5 g ball), a
    third of the designed 6 m/s, the 90 deg foul lines (+-45 deg) and -30..+60 deg of elevation."""
    c = OutcomeConfig()
    assert (c.window_before, c.window_after) == (0.048, 0.048)
    assert (c.min_normal_impulse, c.min_bat_speed) == (0.02, 2.0)
    assert (c.fair_azimuth, c.min_elevation, c.max_elevation) == (45.0, -30.0, 60.0)


@pytest.mark.parametrize(("lo", "hi"), [(10.0, 10.0), (20.0, 10.0)])
def test_an_empty_elevation_range_is_refused(lo, hi):
    with pytest.raises(ValueError, match="min_elevation"):
        OutcomeConfig(min_elevation=lo, max_elevation=hi)
    assert OutcomeConfig(min_elevation=lo - 20.0, max_elevation=hi).max_elevation == hi


def test_touches_are_the_contacts_that_are_not_batted_balls():
    """is_touch: a foul, a graze, a parked bat, an off-window contact, a contact off the bat; not a batted ball, a
    miss, an unreachable target (whatever touched), no swing or an error."""
    assert {o for o in Outcome if o.is_touch} == {Outcome.FOUL, Outcome.GRAZE, Outcome.PARKED_BAT, Outcome.OFF_WINDOW,
                                                  Outcome.OFF_BAT}


def test_the_bat_speed_is_the_magnitude_and_the_normal_speed_the_projection():
    """|(3, 4, 12)| = 13 m/s; along n = (0.6, 0.8, 0): 0.6 x 3 + 0.8 x 4 = 5 m/s."""
    c = contact(normal=np.array([0.6, 0.8, 0.0]), bat_velocity=np.array([3.0, 4.0, 12.0]))
    assert c.bat_speed == pytest.approx(13.0, rel=1e-12)
    assert c.bat_normal_speed == pytest.approx(5.0, rel=1e-12)


# ---- where on the bat, and a target the swing could not reach ---------------------------------------------------

USABLE = (0.375, 0.75)  # m, a q5 range whose ends are exact binary fractions


@pytest.mark.parametrize(("q5", "expected"), [(0.375, Outcome.BATTED), (0.75, Outcome.BATTED),
                                              (0.375 - 2**-20, Outcome.OFF_BAT), (0.75 + 2**-20, Outcome.OFF_BAT),
                                              (0.0, Outcome.OFF_BAT), (0.5, Outcome.BATTED)])
def test_a_contact_off_the_bats_usable_length_is_off_bat_however_good(q5, expected):
    """The range's ends belong to the bat (q5_min <= q5 <= q5_max); a hard, central, on-time contact a hair beyond
    either end is off_bat, and it is not a success."""
    assert classify(contact(q5=q5), True, PLANNED, DEFAULT, USABLE) is expected
    assert classify(contact(q5=q5), True, PLANNED, DEFAULT) is Outcome.BATTED  # no range given: not judged
    assert Outcome.OFF_BAT.is_touch


def test_a_graze_or_a_late_touch_off_the_bat_keeps_its_own_outcome():
    """off_bat judges contacts that would otherwise count: a graze and an off-window touch stay what they are."""
    assert classify(contact(q5=0.0, impulse=0.01), True, PLANNED, DEFAULT, USABLE) is Outcome.GRAZE
    assert classify(contact(q5=0.0, t=PLANNED + 0.1), True, PLANNED, DEFAULT, USABLE) is Outcome.OFF_WINDOW


@pytest.mark.parametrize("changes", [None, {"q5": 0.0}, {"impulse": 0.01}, {"bat_velocity": np.array([1.0, 0, 0])}])
def test_a_swing_toward_a_point_it_could_not_reach_is_unreachable_unless_it_batted(changes):
    """A clamped final target turns every failure (a miss, off_bat, a graze, a parked bat) into unreachable, so the
    reason is not hidden among plain misses; a ball batted all the same stays batted; no swing stays no_swing."""
    c = None if changes is None else contact(**changes)
    assert classify(c, True, PLANNED, DEFAULT, USABLE, target_unreachable=True) is Outcome.UNREACHABLE
    assert classify(contact(), True, PLANNED, DEFAULT, USABLE, target_unreachable=True) is Outcome.BATTED
    assert classify(c, False, PLANNED, DEFAULT, USABLE, target_unreachable=True) is Outcome.NO_SWING
