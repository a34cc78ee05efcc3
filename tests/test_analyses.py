"""The section-4 analyses (core/experiments/analyses/) on quick grids, and `batbot analyze`."""

import math
from collections import Counter

import numpy as np
import pandas as pd
import pytest

from batbot.cli.cmd_analyze import analyze
from batbot.core.config import load_config
from batbot.core.errors import DomainError, InputError
from batbot.core.experiments.analyses import common, run, swing, track
from batbot.core.experiments.analyses import timing as timings
from batbot.core.experiments.analyses import zone as zones
from batbot.core.planning.generators import VARIANTS
from batbot.core.planning.planner import HybridPlanner
from batbot.core.world.robot import Robot

CONFIG = load_config()
PAPER = CONFIG.planner
NOMINAL = np.array(PAPER.nominal_hit_point)
QUICK = common.Resolution.quick()


def planner_for(robot, variant="quintic") -> HybridPlanner:
    return common.planner_for(robot, PAPER, variant)


def test_the_zones_verdict_refuses_a_planner_that_clamps():
    """Under start_policy commit a point beyond the zone is clamped and swung at: no edge could be found."""
    with pytest.raises(ValueError, match="start_policy wait"):
        common.Verdict(HybridPlanner(Robot(CONFIG.robot_profile), PAPER.model_copy(update={"start_policy": "commit"})))


# ---- 4.2 strike zone ---------------------------------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
def test_nominal_point_is_in_the_zone_and_a_point_beyond_reach_is_not(robot, variant):
    planner = planner_for(robot, variant)
    assert zones.in_strike_zone(planner, NOMINAL)["in_zone"]
    far = zones.in_strike_zone(planner, [0.33, -2.0, -0.1])  # 1.6 m from the elbow: beyond the bat
    assert not far["accepted"] and not far["in_zone"]
    assert far["bound"] == "q5 range"
    beyond_x = zones.in_strike_zone(planner, [0.9, -0.5, 0.0])  # the elbow cannot reach x = 0.9 m
    assert not beyond_x["in_zone"] and beyond_x["bound"] == "reach"


def test_strike_zone_grid_contains_the_nominal_point_and_names_its_edges(robot):
    zone = zones.strike_zone(robot, PAPER, "quintic", QUICK, slices=[])
    plane = zone.points[zone.points.on_plane]
    np.testing.assert_allclose(plane.x, NOMINAL[0], atol=1e-12)
    nearest = plane.iloc[int(np.argmin(np.linalg.norm(plane[["x", "y", "z"]].to_numpy() - NOMINAL, axis=1)))]
    assert nearest.in_zone
    e = zone.extent()
    assert e["z_min"] <= NOMINAL[2] <= e["z_max"] and e["y_min"] <= NOMINAL[1] <= e["y_max"]
    assert 0.3 < e["height"] < 2.0 and 0.2 < e["width"] < 2.0 and e["area"] > 0.1
    # beyond the bat's reach from the elbow: q5^2 = |r_HT|^2 - 2 a rho >= L^2 - 2 a L (core/world/robot.py), so
    # L > a + sqrt(a^2 + q5_max^2) is out of the q5 range (unless the other q1 branch, the elbow on the far
    # side, reaches it: then the swing is refused for torque or velocity)
    a = robot.elbow_offset
    outer = plane[plane.L > a + math.hypot(a, robot.limits.q5_max) + 1e-9]
    assert len(outer) and not outer.accepted.any()
    assert Counter(outer.bound).most_common(1)[0][0] == "q5 range"
    assert "outer" in zone.edge_bounds() and zone.edge_bounds()["outer"]
    # the quintic's accepted points are all on time and within the limits on the 1 ms grid
    assert (plane.accepted == plane.in_zone).all()


def test_bound_of_a_typed_refusal_names_the_limit():
    from batbot.core.planning.dynamics_check import Violation, ViolationKind
    from batbot.core.planning.refusal import Refusal, RefusalKind

    assert common.bound_of(Refusal(RefusalKind.Q5_RANGE, 0.0, 5, 1.2, 0.725)) == ("q5 range", "q5 q5_range")
    assert common.bound_of(Refusal(RefusalKind.JOINT_RANGE, 0.0, 3, 3.0, 2.8))[0] == "joint range"
    torque = Violation(0.1, 1, ViolationKind.TORQUE, 130.0, 127.3)
    assert common.bound_of_violation(torque) == ("torque", "J1 torque")
    motors = Violation(0.1, 0, ViolationKind.J23_MOTOR, 3.5, 3.03)
    assert common.bound_of_violation(motors)[0] == "torque (J2/J3 motors)"
    assert common.bound_of(None) == ("", "")


# ---- 4.4 timing tolerance -----------------------------------------------------------------------


@pytest.mark.parametrize("u", [0.0, 1.5, 6.0])
def test_timing_window_of_a_translating_straight_bat_matches_the_closed_form(u):
    """A straight bat of length l along y translates at u along +x and its middle passes r_b at t_b; the
    ball comes along -x at 6 m/s at alpha = 0, aimed at the bat's middle, and crosses r_b at t_b + dt.

    The ball's offset from the bat along x is s(t) = 6 dt - (6 + u)(t - t_b), its distance |s(t)| (it stays
    on the bat's perpendicular through the middle). Over the window [0, T] contact (|s| <= D) happens iff
    s(T) <= D and s(0) >= -D: dt+ = ((6 + u)(T - t_b) + D) / 6 and dt- = -((6 + u) t_b + D) / 6."""
    t_b, window, length, contact, speed = 0.2, 0.3, 0.4, 0.1, 6.0
    r_b = np.array([0.33, -0.9, -0.1])
    t = np.arange(0.0, window + 1e-9, 0.001)
    middle = r_b + np.outer(t - t_b, [u, 0.0, 0.0])
    half = np.array([0.0, length / 2, 0.0])
    w = timings.contact_window(t, middle - half, middle + half, r_b, t_b, timings.ball_velocity(0.0, speed), contact,
                         dt_max=1.0, upsample=10)
    plus = ((speed + u) * (window - t_b) + contact) / speed
    minus = -((speed + u) * t_b + contact) / speed
    assert w.contact_at_zero
    assert w.dt_plus == pytest.approx(plus, abs=2e-5)
    assert w.dt_minus == pytest.approx(minus, abs=2e-5)
    assert (w.limit_minus, w.limit_plus) == ("window start", "window end")
    assert w.tolerance == pytest.approx(min(-minus, plus), abs=2e-5)
    assert w.speed_plus == pytest.approx(u, abs=1e-6)


@pytest.mark.parametrize("u", [1.0, 3.0, 6.0])
def test_timing_window_of_a_bat_that_sweeps_across_the_ball_path(u):
    """A bat along y moving at u along +z crosses a horizontal ball path (along -x) at r_b at t_b. With
    tau = t - t_b the ball's position relative to the bat's middle is (-6 (tau - dt), 0, -u tau), whose
    closest approach is |dt| 6 u / sqrt(36 + u^2): contact iff |dt| <= D sqrt(36 + u^2) / (6 u)."""
    t_b, contact = 0.2, 0.1
    r_b = np.array([0.33, -0.9, -0.1])
    t = np.arange(0.0, 0.4 + 1e-9, 0.001)
    middle = r_b + np.outer(t - t_b, [0.0, 0.0, u])
    half = np.array([0.0, 0.2, 0.0])
    w = timings.contact_window(t, middle - half, middle + half, r_b, t_b, timings.ball_velocity(0.0), contact,
                         upsample=20)
    edge = contact * math.sqrt(36.0 + u * u) / (6.0 * u)
    assert w.dt_plus == pytest.approx(edge, abs=2e-5)
    assert w.dt_minus == pytest.approx(-edge, abs=2e-5)
    assert (w.limit_minus, w.limit_plus) == ("swing", "swing")
    assert w.speed_minus == pytest.approx(u, rel=1e-6)


@pytest.mark.parametrize("u", [3.0, 6.0])
def test_timing_window_by_eq_20_counts_the_ball_only_on_its_approach(u):
    """The translating straight bat of the test above, with the paper's rules: contact only until t_b + margin,
    and the ball only while it is at most D past the hitting plane. Late side: s(t) = D by t_b + margin, so
    dt+ = ((6 + u) margin + D) / 6 (the window's end). Early side: the ball reaches s = D at
    t - t_b = (6 dt - D) / (6 + u), which must come before it is D past the plane, t - t_b <= dt + D / 6:
    dt- = -D (12 + u) / (6 u) (50 ms for a 6 m/s bat and D = 10 cm, the paper's 48 ms)."""
    t_b, margin, length, contact, speed = 0.2, 0.048, 0.4, 0.1, 6.0
    r_b = np.array([0.33, -0.9, -0.1])
    t = np.arange(0.0, t_b + margin + 1e-9, 0.001)
    middle = r_b + np.outer(t - t_b, [u, 0.0, 0.0])
    half = np.array([0.0, length / 2, 0.0])
    w = timings.contact_window(t, middle - half, middle + half, r_b, t_b, timings.ball_velocity(0.0, speed), contact,
                         dt_max=1.0, upsample=10, past_plane=contact)
    assert w.dt_plus == pytest.approx(((speed + u) * margin + contact) / speed, abs=3e-5)
    # the contact is sampled every 0.1 ms, and between samples the edge's dt moves by up to h (1 + u / 6)
    assert w.dt_minus == pytest.approx(-contact * (2 * speed + u) / (speed * u), abs=1e-4 * (1 + u / speed))
    assert (w.limit_minus, w.limit_plus) == ("ball past the plane", "window end")


def test_timing_tolerance_of_the_designed_swing(robot):
    timing = timings.timing_tolerance(robot, PAPER, "quintic", QUICK)
    table = timing.table
    assert table.contact_at_zero.all()
    assert (table.dt_minus < 0).all() and (table.dt_plus > 0).all()
    assert (table.tolerance == np.minimum(-table.dt_minus, table.dt_plus)).all()
    assert timing.bat_speed_at_impact > 5.0
    # no edge is the scan bound; the swing-alone readings end at t_b, so their late edge is the window's
    assert not (table[["limit_minus", "limit_plus"]] == "scan bound").any().any()
    alone = table[table.definition.str.endswith(", swing")]
    assert (alone.limit_plus == timings.EdgeLimit.WINDOW_END).all() and (alone.dt_plus < 0.03).all()
    rule = timing.rows(timings.ALLOWANCE_RULE)  # its allowance ends the early side of the shallow balls
    shallow = rule[rule.alpha_deg <= 23.0]
    assert (shallow.limit_minus == timings.EdgeLimit.PAST_PLANE).all() and (rule.dt_minus > -0.06).all()


# ---- 4.3 trackable region -----------------------------------------------------------------------


def test_trackable_distance_shrinks_with_the_q5_range(robot):
    narrow = Robot(robot.limits.model_copy(update={"name": "narrow", "q5_min": 0.45, "q5_max": 0.62}))
    res = common.Resolution.quick()
    starts = {"nominal": NOMINAL}
    paper = dict(starts=starts, speeds=[2.0], modes=["hybrid"])
    wide_rays = track.trackable_region(robot, PAPER, "quintic", res, **paper).rays
    narrow_rays = track.trackable_region(narrow, PAPER, "quintic", res, **paper).rays
    assert len(wide_rays) == len(narrow_rays) == res.track_directions
    assert narrow_rays.distance.sum() < wide_rays.distance.sum()
    # outward along the radius and both ways along the circle the q5 range bounds the narrow arm
    for pick in (lambda r: r.cos_radial > 0.99, lambda r: r.tangential):
        narrow_pick, wide_pick = narrow_rays[pick(narrow_rays)], wide_rays[pick(wide_rays)]
        assert len(narrow_pick) == len(wide_pick) > 0
        assert (narrow_pick.distance.to_numpy() < wide_pick.distance.to_numpy()).all()
        assert set(narrow_pick.bound) == {"q5 range"}
    assert (narrow_rays.distance <= 2.0 * PAPER.hit_time + 1e-12).all()
    # the wide arm's rays that end at 2 m/s x t_b are said to (a cut-off), the others end on a limit of the swing
    capped = wide_rays.distance >= 2.0 * PAPER.hit_time - 1e-12
    assert (wide_rays.at_time_limit == capped).all() and set(wide_rays[capped].bound) <= {common.TIME_LIMIT}
    assert common.TIME_LIMIT not in set(wide_rays[~capped].bound)


def test_trackable_region_rejects_a_start_outside_the_zone(robot):
    with pytest.raises(DomainError, match="outside the strike zone"):
        track.trackable_region(robot, PAPER, "quintic", QUICK, starts={"far": [0.33, -2.0, 0.0]})


# ---- 4.1 swing torques --------------------------------------------------------------------------


def test_swing_torques_reproduce_the_planners_peak_usage(robot):
    s = swing.swing_torques(robot, PAPER, "quintic")
    assert not s.violations
    ours = s.peaks[s.peaks.source.isin(["first", "corrected", "follow_through"])]
    planner = s.peaks[s.peaks.source == "planner"]
    for quantity in ("velocity", "torque"):
        mine = ours[ours.quantity == quantity].groupby("joint").use.max().to_numpy()
        theirs = planner[planner.quantity == quantity].sort_values("joint").use.to_numpy()
        # the planner samples the follow-through every 5 ms, the series every 1 ms
        np.testing.assert_allclose(mine, theirs, atol=0.01)
    np.testing.assert_allclose(s.planner_usage.torque, planner[planner.quantity == "torque"].use, rtol=1e-12)
    assert s.peak_torque_use == pytest.approx(max(s.planner_usage.torque.max(), s.planner_usage.j23_motor), abs=0.01)
    # the corrected plan ends on the moved point, the first plan on r_b(0)
    corrected = s.series[s.series.plan == "corrected"]
    last = corrected.iloc[int(np.argmin(np.abs(corrected.t - PAPER.hit_time)))]
    q_tb = last[["q1", "q2", "q3", "q4"]].to_numpy(float)
    np.testing.assert_allclose(robot.bat_point(q_tb, s.q_b_final[4]), NOMINAL + np.array(common.PAPER_MOVE), atol=1e-6)
    assert not np.allclose(s.q_b_initial, s.q_b_final)
    # torques in the series are eq. 17 of the series' own states
    row = s.series[s.series.plan == "first"].iloc[57]
    q, qd, qdd = (row[[f"{n}{j}" for j in range(1, 5)]].to_numpy(float) for n in ("q", "qd", "qdd"))
    np.testing.assert_allclose(row[[f"tau{j}" for j in range(1, 5)]].to_numpy(float),
                               robot.inverse_dynamics(q, qd, qdd), atol=1e-9)


def test_ruckig_swing_peaks_are_within_the_planners(robot):
    s = swing.swing_torques(robot, PAPER, "ruckig")
    ours = s.peaks[s.peaks.source.isin(["corrected", "follow_through"])]
    planner = s.peaks[s.peaks.source == "planner"]
    for quantity in ("velocity", "torque"):
        mine = ours[ours.quantity == quantity].groupby("joint").use.max().to_numpy()
        theirs = planner[planner.quantity == quantity].sort_values("joint").use.to_numpy()
        # the checker also holds the plans it refused at swing start (higher Ruckig bound scales)
        assert (mine <= theirs + 0.01).all()


# ---- comparison, outputs, CLI -------------------------------------------------------------------


def test_paper_comparison_and_outputs(tmp_path, robot):
    results = run.AnalysisResults("paper", "paper", True)
    results.swing["quintic"] = swing.swing_torques(robot, PAPER, "quintic")
    results.timing["quintic"] = timings.timing_tolerance(robot, PAPER, "quintic", QUICK, alphas_deg=[0.0, 23.0, 45.0])
    rows = run.paper_comparison(results)
    assert all(list(r.values) == ["quintic"] for r in rows)  # one value per variant analysed
    names = {r.quantity for r in rows}
    assert {"timing tolerance at α = 0°, eq. 20 as bat segment, swing",
            "timing tolerance at α = 0°, eq. 20 as point r_e, swing + follow-through",
            "timing tolerance at α = 0°, the previous report's allowance rule",
            "a reading of eq. 20 that gives the paper's 48 ms and 23°", "peak torque use in the 10 cm swing"} <= names
    bounds = {r.quantity: r.bounds["quintic"] for r in rows if "quintic" in r.bounds}
    assert bounds["timing tolerance at α = 0°, the previous report's allowance rule"].cutoff  # its P and window
    assert bounds["timing tolerance at α = 0°, eq. 20 as bat segment, swing"].cutoff  # the window end at t_b
    paths = run.write_results(results, tmp_path, robot)
    names = {p.name for p in paths}
    assert {"swing_series.parquet", "swing_peaks.parquet", "swing_torques.png", "timing_tolerance.parquet",
            "timing_tolerance.png", "comparison.csv", run.COMPARISON_FILE, "summary.json"} <= names
    assert run.read_comparison(tmp_path / run.COMPARISON_FILE) == rows  # the typed rows, read back whole
    assert (tmp_path / "swing_torques.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(pd.read_parquet(tmp_path / "timing_tolerance.parquet")) == 3 * 5  # 3 angles x 5 definitions
    assert not [p for p in tmp_path.iterdir() if "tmp" in p.name]


def test_a_damaged_comparison_file_is_bad_input_naming_the_file(tmp_path):
    path = tmp_path / run.COMPARISON_FILE
    for text in ("not json", '[{"quantity": "q"}]', '{"values": 1}'):
        path.write_text(text)
        with pytest.raises(InputError, match="comparison.json"):
            run.read_comparison(path)


def test_cli_analyze_writes_tables_and_figures(tmp_path, capsys):
    analyze(which="swing,timing", variant="quintic", out=tmp_path, config=None, quick=True)
    text = capsys.readouterr().out
    assert "paper" in text and "48 ms" in text
    for name in ("swing_series.parquet", "swing_torques.png", "timing_tolerance.parquet", "timing_tolerance.png",
                 "comparison.csv", "summary.json"):
        assert (tmp_path / name).is_file(), name


@pytest.mark.parametrize(("which", "variant", "field"), [("zones", "all", "--which"), ("", "all", "--which"),
                                                         ("all", "cubic", "--variant"), ("all", "both", "--variant")])
def test_cli_analyze_bad_input_is_an_input_error(tmp_path, which, variant, field):
    with pytest.raises(InputError) as info:
        analyze(which=which, variant=variant, out=tmp_path, config=None, quick=True)
    assert info.value.field == field
    assert not list(tmp_path.iterdir())


def test_ball_velocity_comes_down_for_positive_alpha():
    v = timings.ball_velocity(math.radians(30.0))
    assert np.linalg.norm(v) == pytest.approx(6.0)
    assert v[0] < 0 and v[2] < 0 and v[1] == 0


def test_analyses_side_by_side_give_the_results_of_one_process():
    """Two worker processes (spawned) against this process alone, on quick grids: the same tables, in the same
    order."""
    one = run.run_analyses(CONFIG, "zone,timing", "quintic", quick=True, workers=1)
    two = run.run_analyses(CONFIG, "zone,timing", "quintic", quick=True, workers=2)
    assert list(one.zone) == list(two.zone) == ["quintic"] and list(two.timing) == ["quintic"]
    pd.testing.assert_frame_equal(one.zone["quintic"].points, two.zone["quintic"].points)
    pd.testing.assert_frame_equal(one.timing["quintic"].table, two.timing["quintic"].table)
