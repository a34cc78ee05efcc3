"""The distances behind the eq.-20 timing analysis (core/experiments/analyses/timing.py) and the simulator's own
ball-to-bat-axis distance (core/world/simulation.py), against geometry written here: a point's distance to a
segment by the cross product (perpendicular foot inside the segment) or to the nearer end point, and the closest
approach of a straight ball path to the bat's tip when the path passes beyond it."""

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from batbot.core.config import load_config
from batbot.core.experiments.analyses import common
from batbot.core.experiments.analyses import timing as timings
from batbot.core.world import simulation

PAPER = load_config().planner


def distance_by_hand(p, a, b) -> float:
    """|p - segment ab| (m): the perpendicular distance |(p - a) x (b - a)| / |b - a| when the foot of the
    perpendicular falls between a and b, else the distance to the nearer end point."""
    p, a, b = (np.asarray(x, float) for x in (p, a, b))
    ab = b - a
    if (p - a) @ ab <= 0.0:
        return float(np.linalg.norm(p - a))
    if (p - b) @ ab >= 0.0:
        return float(np.linalg.norm(p - b))
    return float(np.linalg.norm(np.cross(p - a, ab)) / np.linalg.norm(ab))


coordinate = st.floats(-1.0, 1.0, allow_nan=False)
point = st.tuples(coordinate, coordinate, coordinate)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(point, point, point), min_size=1, max_size=6))
def test_segment_distance_matches_the_geometry_row_by_row(rows):
    """timing.segment_distance on (N, 3) rows: each row's point-to-segment distance, by hand."""
    p, a, b = (np.array([r[i] for r in rows]) for i in range(3))
    keep = np.linalg.norm(b - a, axis=1) > 1e-3  # (a degenerate segment is a point: its own test below)
    if not keep.any():
        return
    p, a, b = p[keep], a[keep], b[keep]
    got = timings.segment_distance(p, a, b)
    want = [distance_by_hand(*row) for row in zip(p, a, b, strict=True)]
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


@settings(max_examples=80, deadline=None)
@given(point, point, point)
def test_the_simulators_segment_distance_matches_the_geometry(p, a, b):
    """simulation.segment_distance: the same distance, and s (0 at a, 1 at b) of the nearest point, which is
    that far from p."""
    a, b, p = np.array(a), np.array(b), np.array(p)
    if np.linalg.norm(b - a) < 1e-3:
        return
    d, s = simulation.segment_distance(p, a, b)
    assert d == pytest.approx(distance_by_hand(p, a, b), rel=1e-9, abs=1e-12)
    assert 0.0 <= s <= 1.0
    assert np.linalg.norm(p - (a + s * (b - a))) == pytest.approx(d, rel=1e-9, abs=1e-12)


A, B = np.array([0.33, -0.5, -0.1]), np.array([0.33, -0.9, -0.1])  # m, a 0.4 m bat along -y: flange A, tip B


@pytest.mark.parametrize(("p", "want"), [
    ((0.36, -1.0, -0.06), math.sqrt(0.03**2 + 0.1**2 + 0.04**2)),  # 10 cm beyond the tip: to the tip itself
    ((0.33, -1.2, -0.1), 0.3),  # on the axis, 30 cm beyond the tip
    ((0.30, -0.4, -0.14), math.sqrt(0.03**2 + 0.1**2 + 0.04**2)),  # 10 cm behind the flange: to the flange
    ((0.36, -0.7, -0.06), 0.05),  # beside the middle: the perpendicular, 3-4-5
    ((0.33, -0.9, 0.0), 0.1),  # straight above the tip
])
def test_distances_beyond_the_tip_and_behind_the_flange_clamp_to_the_end_points(p, want):
    """Hand values (m): a point past either end is as far as that end point, not as the infinite line."""
    got = timings.segment_distance(np.array([p]), A[None], B[None])
    assert got[0] == pytest.approx(want, rel=1e-12)
    assert simulation.segment_distance(p, A, B)[0] == pytest.approx(want, rel=1e-12)


def test_the_simulators_position_along_the_bat_is_clamped_at_both_ends():
    """s = 1 past the tip, 0 behind the flange, the foot's fraction in between (here 0.25 m of 0.4 m)."""
    assert simulation.segment_distance((0.36, -1.0, -0.06), A, B)[1] == 1.0
    assert simulation.segment_distance((0.30, -0.4, -0.14), A, B)[1] == 0.0
    assert simulation.segment_distance((0.36, -0.75, -0.06), A, B)[1] == pytest.approx(0.25 / 0.4, rel=1e-12)


@pytest.mark.parametrize("length", [0.02, 1e-4])
def test_a_short_segment_keeps_its_geometry(length):
    """A segment 2 cm (and 0.1 mm) long: a point beside its middle is at the perpendicular distance, one
    beyond its far end at the distance to that end (m), as for a long bat."""
    a, b = np.zeros((1, 3)), np.array([[length, 0.0, 0.0]])
    beside = timings.segment_distance(np.array([[length / 2, 0.03, 0.0]]), a, b)
    beyond = timings.segment_distance(np.array([[2 * length, 0.0, 0.04]]), a, b)
    assert beside[0] == pytest.approx(0.03, rel=1e-9)
    assert beyond[0] == pytest.approx(math.hypot(length, 0.04), rel=1e-9)


def test_a_degenerate_segment_is_its_point():
    """A zero-length bat: the distance to its one point (no division by zero)."""
    got = timings.segment_distance(np.array([[0.3, 0.4, 0.0]]), np.zeros((1, 3)), np.zeros((1, 3)))
    assert got[0] == pytest.approx(0.5, rel=1e-12)


# ---- the contact window of a ball passing beyond the tip ----------------------------------------------------------

@pytest.mark.parametrize("alpha_deg", [0.0, 30.0])
@pytest.mark.parametrize("beyond", [0.0, 0.03, 0.06])
def test_a_ball_passing_beyond_the_tip_is_in_contact_with_the_tip_only(alpha_deg, beyond):
    """A still bat A-B (tip B); the ball's path lies in the plane y = y_B - `beyond` (beyond the tip) and crosses
    the point P = B - beyond y at t_b + dt, at 6 m/s from incidence alpha. Every position of the ball then
    projects beyond the tip, so its distance to the bat is to B: sqrt(beyond^2 + 36 (t - t_b - dt)^2). Within
    D for |t - t_b - dt| <= tau = sqrt(D^2 - beyond^2) / 6; over the samples [0, T] some t is in contact iff
    -(t_b + tau) <= dt <= T - t_b + tau. (The infinite line would give tau = D / 6.)"""
    t_b, window, contact = 0.2, 0.3, 0.1  # s, s, m
    t = np.arange(0.0, window + 1e-9, 0.001)
    seg_a, seg_b = np.tile(A, (len(t), 1)), np.tile(B, (len(t), 1))
    crossing = B + np.array([0.0, -beyond, 0.0])
    w = timings.contact_window(t, seg_a, seg_b, crossing, t_b, timings.ball_velocity(math.radians(alpha_deg)),
                               contact, dt_max=1.0, upsample=10)
    tau = math.sqrt(contact**2 - beyond**2) / 6.0
    assert w.contact_at_zero
    assert w.dt_plus == pytest.approx(window - t_b + tau, abs=3e-6)
    assert w.dt_minus == pytest.approx(-(t_b + tau), abs=3e-6)
    assert (w.limit_minus, w.limit_plus) == ("window start", "window end")
    assert w.tolerance == pytest.approx(min(t_b + tau, window - t_b + tau), abs=3e-6)
    assert w.half_width == pytest.approx((window - t_b + tau + t_b + tau) / 2, abs=3e-6)
    assert (w.t_minus, w.t_plus) == (pytest.approx(0.0, abs=1e-12), pytest.approx(window, abs=1e-12))
    assert w.speed_minus == pytest.approx(0.0, abs=1e-9) and w.speed_plus == pytest.approx(0.0, abs=1e-9)


def test_a_ball_passing_farther_beyond_the_tip_than_the_contact_distance_never_touches():
    """11 cm beyond the tip with D = 10 cm: no contact at dt = 0 (the infinite line would be met head on)."""
    t = np.arange(0.0, 0.3 + 1e-9, 0.001)
    w = timings.contact_window(t, np.tile(A, (len(t), 1)), np.tile(B, (len(t), 1)), B + [0.0, -0.11, 0.0], 0.2,
                               timings.ball_velocity(0.0), 0.1)
    assert not w.contact_at_zero and (w.dt_minus, w.dt_plus) == (0.0, 0.0)


def test_contact_needs_the_ball_within_the_contact_distance_not_the_bats_radius():
    """A still bat, a ball path 7 cm beside its middle: contact for D = 8 cm, none for D = 6 cm (the
    distance is compared with D = Delta_1 + Delta_2 as given, edges at sqrt(D^2 - 0.07^2) / 6 from the window's
    ends)."""
    t = np.arange(0.0, 0.3 + 1e-9, 0.001)
    middle = (A + B) / 2
    seg = (np.tile(A, (len(t), 1)), np.tile(B, (len(t), 1)))
    args = (t, *seg, middle + [0.0, 0.0, 0.07], 0.2, timings.ball_velocity(0.0))
    assert not timings.contact_window(*args, 0.06).contact_at_zero
    w = timings.contact_window(*args, 0.08)
    assert w.dt_plus == pytest.approx(0.1 + math.sqrt(0.08**2 - 0.07**2) / 6.0, abs=3e-6)


def test_the_bat_speed_at_a_graze_is_that_of_the_bats_closest_point():
    """A bat pivoting about its flange A (fixed) at omega = 10 rad/s in the plane z = z_A, its tip 0.4 m out;
    the ball falls straight down (alpha = 90 deg) through the point 0.1 m from A on the bat's line at t_b. The
    closest point of the bat to the ball is ~0.1 m from the pivot, which moves at omega x 0.1 m = 1 m/s (the tip
    at 4 m/s, the flange at 0)."""
    omega, length, rho, t_b = 10.0, 0.4, 0.1, 0.2
    t = np.arange(0.0, 0.3 + 1e-9, 0.001)
    phi = omega * (t - t_b)  # rad from -y, turning toward +x
    seg_a = np.tile(A, (len(t), 1))
    seg_b = A + length * np.column_stack([np.sin(phi), -np.cos(phi), np.zeros_like(phi)])
    crossing = A + [0.0, -rho, 0.0]
    w = timings.contact_window(t, seg_a, seg_b, crossing, t_b, timings.ball_velocity(math.pi / 2), 0.02,
                               upsample=20)
    assert w.contact_at_zero and (w.limit_minus, w.limit_plus) == ("swing", "swing")
    for speed, t_graze in ((w.speed_minus, w.t_minus), (w.speed_plus, w.t_plus)):
        arc = omega * (t_graze - t_b)  # the bat has turned this far from the crossing: the graze point is
        assert abs(arc) < 0.2  # on the bat near the crossing
        assert speed == pytest.approx(omega * rho, rel=0.03)


# ---- the paper's contact distance: the bat's radius plus the ball's ------------------------------------------------

@pytest.fixture(scope="module")
def tolerances(robot):
    """The designed swing's eq.-20 window at alpha = 0 for two ball radii Delta_2 (m)."""
    quick = common.Resolution.quick()
    return {d2: timings.timing_tolerance(robot, PAPER, "quintic", quick, alphas_deg=[0.0], delta_2=d2)
            for d2 in (0.02, 0.08)}


def test_the_contact_distance_is_the_bat_radius_plus_the_ball_radius(robot, tolerances):
    """Delta_1 + Delta_2: the robot's bat radius (5 cm) plus the Delta_2 asked for, not either alone."""
    assert robot.bat_radius == pytest.approx(0.05)
    for d2, timing in tolerances.items():
        assert timing.contact_distance == pytest.approx(robot.bat_radius + d2, rel=1e-12)


def test_a_larger_ball_is_hit_over_a_wider_window(tolerances):
    """A larger contact distance contains every contact of a smaller one: the dt window grows on both sides."""
    small, large = (tolerances[d].table.iloc[0] for d in (0.02, 0.08))
    assert large.dt_minus < small.dt_minus < 0.0 < small.dt_plus < large.dt_plus


def test_bat_segments_run_from_the_flange_for_the_bats_length(robot):
    """The analysed bat axis: from the bat link's frame (the flange, q5 = tool d) for bat_length (0.4 m) along
    the link's z axis, at any posture."""
    q = np.array([[0.0, 0.0, 0.0, 0.0], [-0.9, 1.35, -0.8, 0.9], [0.5, -0.3, 1.2, 2.0]])
    near, far = timings.bat_segments(robot, q)
    for qi, a, b in zip(q, near, far, strict=True):
        frame = robot.bat_placement(qi)
        np.testing.assert_allclose(a, frame.translation, atol=1e-12)
        np.testing.assert_allclose(b - a, robot.bat_length * frame.rotation[:, 2], atol=1e-12)


def test_each_definition_counts_contact_over_its_own_window(robot):
    """The swing-alone readings end at t_b: their late edge is that window's end, its graze on the last sample, t_b.
    With the follow-through the late edge is the swing's own (a graze inside the window) and later; the early edge
    does not depend on the window's end. The allowance rule's window is the outcome's 48 ms after t_b."""
    quick = common.Resolution.quick()
    timing = timings.timing_tolerance(robot, PAPER, "quintic", quick, alphas_deg=[0.0])
    t_b = PAPER.hit_time
    rule = timing.definition(timings.ALLOWANCE_RULE)
    assert rule.window_after == 0.048 and rule.past_plane and rule.cutoff
    for body in ("bat segment", "point r_e"):
        alone, follow = (timing.at(0.0, f"{body}, {w}") for w in ("swing", "swing + follow-through"))
        assert alone.limit_plus == timings.EdgeLimit.WINDOW_END
        assert alone.t_graze_plus == pytest.approx(t_b, abs=1e-9)
        assert follow.limit_plus == timings.EdgeLimit.SWING and t_b < follow.t_graze_plus < t_b + 0.6
        assert follow.dt_plus > alone.dt_plus and follow.dt_minus == alone.dt_minus


def tolerance_table() -> timings.TimingTolerance:
    table = pd.DataFrame({"alpha_deg": [40.0, 0.0, 10.0, 20.0, 30.0], "tolerance": [0.050, 0.050, 0.049, 0.048, 0.046],
                          "definition": "d"})
    d = timings.TimingDefinition("d", "segment", 0.0)
    return timings.TimingTolerance("quintic", np.zeros(3), 0.1, 6.0, (d,), table, pd.DataFrame(), pd.DataFrame())


def test_the_plateau_ends_at_the_last_angle_before_the_tolerance_first_drops():
    """Tolerance 50, 49, 48, 46, 50 ms at alpha 0..40 deg: within 5 % of 50 ms (>= 47.5 ms) up to 20 deg; the
    recovery at 40 deg does not extend the plateau. With 10 %: every angle, the last is 40 deg; with 1 %: 0 deg."""
    t = tolerance_table()
    assert t.plateau_end("d", 0.05) == 20.0
    assert t.plateau_end("d", 0.10) == 40.0
    assert t.plateau_end("d", 0.01) == 0.0
    assert t.plateau_end("d", 0.04) == 20.0  # 48 ms is exactly 96 % of 50 ms: still on the plateau


def test_a_row_is_found_by_the_nearest_angle():
    t = tolerance_table()
    assert t.at(12.0, "d").alpha_deg == 10.0 and t.at(26.0, "d").alpha_deg == 30.0
    assert t.at(-5.0, "d").alpha_deg == 0.0


# ---- the designed swing's eq.-20 edges against a brute-force search ------------------------------------------------

def _touches(t, a, b, point, t_b, velocity, contact, dt) -> bool:
    """Brute force: the ball at dt within `contact` of the bat at some sample, the bat sampled every 1 mm along
    its axis (end points included), independent of the analysis' closed-form capsule and its union of intervals."""
    n = max(int(np.linalg.norm(b[0] - a[0]) / 0.001), 1) + 1
    u = np.linspace(0.0, 1.0, n)[None, :, None]
    bat = a[:, None, :] + u * (b - a)[:, None, :]
    ball = np.asarray(point) + np.outer(t - t_b - dt, velocity)
    return bool((np.linalg.norm(bat - ball[:, None, :], axis=2) <= contact).any())


@pytest.fixture(scope="module")
def designed(robot):
    """The quintic's designed swing to the nominal point with its follow-through: 1 ms samples, the bat's axis and
    the point r_e the swing aims at r_b."""
    from batbot.core.experiments.plan_preview import preview

    planner = common.planner_for(robot, PAPER, "quintic")
    point = np.asarray(PAPER.nominal_hit_point, float)
    record = preview(planner, lambda s: point)
    near, far = timings.bat_segments(robot, record.q)
    r_e = np.array([robot.bat_point(q, planner.q_b_initial[4]) for q in record.q])
    return record.t, near, far, r_e, point, planner.t_b


@pytest.mark.parametrize(("body", "alpha_deg", "beyond"), [("segment", 0.0, 0.0), ("segment", 30.0, 0.0),
                                                            ("point", 0.0, 0.0), ("point", 30.0, 0.0),
                                                            ("segment", 0.0, 0.03), ("segment", 30.0, 0.03)])
def test_the_designed_swings_edges_match_a_brute_force_search(designed, robot, body, alpha_deg, beyond):
    """Unequal radii (the bat's 5 cm, a 2 cm ball); the ball's path through r_b, or 3 cm beyond the bat's tip along
    its axis at t_b (contact then only through the tip's cap). Each reported edge is where the brute force's
    contact ends: in contact 0.5 ms inside it, none 0.5 ms beyond it, and in contact at every 2 ms from 0 to it."""
    t, near, far, r_e, point, t_b = designed
    a, b = (near, far) if body == "segment" else (r_e, r_e)
    i_b = int(np.argmin(np.abs(t - t_b)))
    if beyond:
        axis = (far[i_b] - near[i_b]) / np.linalg.norm(far[i_b] - near[i_b])
        point = far[i_b] + beyond * axis
    contact = robot.bat_radius + 0.02
    v = timings.ball_velocity(math.radians(alpha_deg))
    w = timings.contact_window(t, a, b, point, t_b, v, contact, dt_max=0.6, upsample=1)
    assert w.contact_at_zero == _touches(t, a, b, point, t_b, v, contact, 0.0)
    if not w.contact_at_zero:
        return
    for edge in (w.dt_minus, w.dt_plus):
        sign = 1.0 if edge > 0 else -1.0
        assert _touches(t, a, b, point, t_b, v, contact, edge - sign * 5e-4)
        assert not _touches(t, a, b, point, t_b, v, contact, edge + sign * 5e-4)
        assert all(_touches(t, a, b, point, t_b, v, contact, dt) for dt in np.arange(0.0, edge, sign * 0.005))
