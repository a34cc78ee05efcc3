"""Sections 4.2 and 4.3 measured by the swing (issue 40): the strike zone through the nominal point, and the trackable
region without the analysis's cap, checked against the zone's own verdict and against swings driven here."""

import numpy as np
import pytest

from batbot.core.config import load_config
from batbot.core.errors import InputError
from batbot.core.experiments.analyses import common, run, track
from batbot.core.experiments.analyses import zone as zones
from batbot.core.planning.generators import TICK
from batbot.core.planning.planner import HitEstimate, Phase

CONFIG = load_config()
PAPER = CONFIG.planner
NOMINAL = np.array(PAPER.nominal_hit_point)
QUICK = common.Resolution.quick()
SWING_LIMITS = {"q5 range", "joint range", "velocity", "torque", "torque (J2/J3 motors)", "tracking", "trajectory"}


@pytest.fixture(scope="module")
def zone(robot):
    return zones.strike_zone(robot, PAPER, "quintic", QUICK, slices=[])


@pytest.fixture(scope="module")
def region(robot):
    return track.trackable_region(robot, PAPER, "quintic", QUICK, speeds=(2.0, 6.0), modes=("hybrid", "sw"))


# ---- 4.2: through the nominal point -------------------------------------------------------------


@pytest.mark.parametrize("line", ["vertical", "horizontal", "radial"])
def test_the_segments_through_the_nominal_point_end_where_the_verdict_changes(robot, zone, line):
    """2 mm inside each reported end the zone's own verdict (a fresh one) says in, 2 mm beyond it says out, with the
    bound reported for that end; the segment contains the nominal point and is in the zone all along (sampled)."""
    verdict = common.Verdict(common.planner_for(robot, PAPER, "quintic"))
    r = zone.through_nominal()[line]
    unit = np.array([0.0, r["dir_y"], r["dir_z"]])
    assert r["s_minus"] < 0.0 < r["s_plus"]
    assert r["length"] == pytest.approx(r["s_plus"] - r["s_minus"])
    for end, sign in (("minus", -1.0), ("plus", 1.0)):
        s = r[f"s_{end}"]
        end_point = NOMINAL + s * unit
        np.testing.assert_allclose(end_point[1:], [r[f"y_{end}"], r[f"z_{end}"]], atol=1e-12)
        assert verdict(end_point - sign * 0.002 * unit)["in_zone"], (line, end)
        beyond = verdict(end_point + sign * 0.002 * unit)
        assert not beyond["in_zone"], (line, end)
        assert beyond["bound"] == r[f"bound_{end}"]
    for s in np.arange(r["s_minus"] + 0.003, r["s_plus"] - 0.003, 0.02):
        assert verdict(NOMINAL + s * unit)["in_zone"], (line, s)
    # the lines are the ones named: vertical at the nominal y, horizontal at the nominal z, radial through the elbow
    if line == "vertical":
        assert r["y_minus"] == r["y_plus"] == pytest.approx(NOMINAL[1])
    elif line == "horizontal":
        assert r["z_minus"] == r["z_plus"] == pytest.approx(NOMINAL[2])
    else:
        elbow = common.elbow_for_plane(robot, verdict.planner, NOMINAL[0])
        assert np.linalg.norm(np.cross(unit, NOMINAL - elbow)) == pytest.approx(0.0, abs=1e-12)
        assert r["L_minus"] < r["L_origin"] < r["L_plus"]


def test_the_quintics_zone_is_a_band_narrower_than_its_bounding_box(zone):
    """Through the nominal point the zone is taller than wide, and far narrower than the box around the band; the
    band's radial width along the ray through the nominal point is its median width over the angles."""
    lines, box, radial = zone.through_nominal(), zone.extent(), zone.radial_width()
    assert lines["vertical"]["length"] > 2 * lines["horizontal"]["length"]
    assert lines["horizontal"]["length"] < 0.6 * box["width"]
    assert lines["vertical"]["length"] <= box["height"] + 2 * zone.l_step
    assert radial["median"] == pytest.approx(lines["radial"]["length"], abs=2 * zone.l_step)
    assert 150.0 < radial["span_deg"] < 220.0  # the band spans about half a turn around the elbow
    assert zone.line_bound("radial") == "q5 range (both ends)"


def test_zone_rows_carry_their_bounds(zone):
    results = run.AnalysisResults("paper", "paper", True)
    results.zone["quintic"] = zone
    rows = {r.quantity: r for r in run.paper_comparison(results)}
    height = rows["strike zone height through the nominal point"]
    width = rows["strike zone width through the nominal point"]
    assert (height.paper, width.paper) == ("about 100 cm", "about 60 cm")
    assert height.values["quintic"] == common.cm(zone.through_nominal()["vertical"]["length"])
    for r in rows.values():
        assert "quintic" in r.bounds and not r.bounds["quintic"].cutoff, r.quantity
    assert "strike zone bounding box (height × width)" in rows and "strike zone area" in rows


# ---- 4.3: without the cap ------------------------------------------------------------------------


def _followed(planner, start, unit, speed) -> tuple[float, bool]:
    """The hitting point moves at `speed` along `unit` for the whole swing: (bat point's distance from where the
    point is at t_b, whether the planner kept a target or broke a limit). Driven here, not by track.py."""
    planner.reset()
    n = int(round(planner.t_b / TICK))
    for k in range(n + 1):
        s = k * TICK
        cmd = planner.tick(s, HitEstimate(start + unit * speed * s, planner.t_b - s, True))
        assert k or planner.phase is Phase.SWING
    end = start + unit * speed * planner.t_b
    return float(np.linalg.norm(planner.robot.bat_point(cmd.q, cmd.q5) - end)), bool(planner.kept or planner.violations)


def test_at_the_highest_speed_the_tangential_rays_end_on_a_limit_of_the_swing(region):
    top = max(region.speeds)
    circle = region.select("hybrid", top, tangential=True)
    assert len(circle) == 2 * len(region.starts)
    assert not circle.at_time_limit.any()
    assert set(circle.bound) <= SWING_LIMITS
    assert (circle.distance < top * region.t_b - 0.1).all()
    assert region.circle_bound("hybrid", top) == ("q5 range", False)


def test_a_ray_at_the_time_limit_really_follows_the_point_for_the_whole_swing(robot, region):
    """Every ray reported at the time limit has distance speed * t_b, and a point moving that far in the swing (at
    that speed, never stopping) is followed to the tracking tolerance without a kept target or a limit broken."""
    at_limit = region.rays[region.rays.at_time_limit]
    assert len(at_limit) and set(at_limit.bound) == {common.TIME_LIMIT}
    np.testing.assert_allclose(at_limit.distance, at_limit.speed * region.t_b, rtol=1e-12)
    # at the paper's 2 m/s the quintic's rays along the circle stop at the time limit: a cut-off, not a measurement
    assert region.select("hybrid", 2.0, tangential=True).at_time_limit.all()
    assert region.circle_bound("hybrid", 2.0) == (common.TIME_LIMIT, True)
    planner = common.planner_for(robot, PAPER, "quintic")
    for r in at_limit[at_limit.tangential].itertuples():
        start = np.array([r.start_x, r.start_y, r.start_z])
        error, failed = _followed(planner, start, np.array([0.0, r.dir_y, r.dir_z]), r.speed)
        assert error <= common.TRACK_TOLERANCE and not failed


def test_sw_follows_nothing_and_ht_is_the_hybrid_for_the_quintic(robot, region):
    sw = region.rays[region.rays["mode"] == "sw"]
    assert len(sw) == len(region.speeds) * len(region.starts) * QUICK.track_mode_directions
    assert (sw.distance < 0.02).all() and set(sw.bound) == {"tracking"}
    # and a point moved 2 cm is missed by sw by about those 2 cm
    planner = common.planner_for(robot, PAPER, "quintic", "sw")
    start = region.starts["high"]
    error, _ = _followed(planner, start, np.array([0.0, 0.0, 1.0]), 0.02 / planner.t_b)
    assert error == pytest.approx(0.02, abs=0.003)
    ht = track.trackable_region(robot, PAPER, "quintic", QUICK, starts={"nominal": NOMINAL}, speeds=(6.0,),
                                modes=("hybrid", "ht"))
    assert len(ht.select("ht", 6.0)) == QUICK.track_mode_directions
    assert ht.mode_difference("ht", "hybrid") <= QUICK.track_tol


def test_track_rows_carry_their_bounds(region):
    results = run.AnalysisResults("paper", "paper", True)
    results.track["quintic"] = region
    rows = {r.quantity: r for r in run.paper_comparison(results)}
    paper = rows["trackable distance along the circle (2 m/s)"]
    assert paper.paper == "about 40 cm"
    assert paper.bounds["quintic"] == run.Bound(common.TIME_LIMIT, True) and paper.value("quintic").endswith("†")
    assert "≥ 46 cm" in paper.values["quintic"]
    fast = rows["trackable distance along the circle (6 m/s)"]
    assert fast.bounds["quintic"] == run.Bound("q5 range", False) and "≥" not in fast.values["quintic"]
    assert not rows["what bounds the trackable region"].bounds["quintic"].cutoff


def test_planner_for_takes_a_mode(robot):
    assert common.planner_for(robot, PAPER, "septic", "ht").mode == "ht"
    assert common.planner_for(robot, PAPER, None).mode == PAPER.mode
    with pytest.raises(InputError):
        common.planner_for(robot, PAPER, "quintic", "fast")
