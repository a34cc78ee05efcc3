"""Breaking balls: the late break is one force law for the truth flight and the simulated ball, its recorded shift is
the ballistic superposition without drag and the wanted shift with it, it points along its named direction, the
aim still lands the true crossing on the target, and the throws without breaks are the throws they always were."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pandas as pd
import pytest

from batbot.core.config import CONFIG_DIR, load_config
from batbot.core.errors import InputError
from batbot.core.experiments.trial import Throw
from batbot.core.planning.swing_design import design_swing
from batbot.core.throws.aiming import (
    SHIFT_TOLERANCE,
    check_reachable,
    crossing,
    generate_throws,
    swing_shift,
    with_crossings,
)
from batbot.core.throws.distributions import BREAK_DRAWS, DRAWS_PER_THROW, draw
from batbot.core.throws.files import GROUPS, read_throws, throw_records, write_throws
from batbot.core.throws.throw_config import Family, Normal, ThrowConfig, Uniform
from batbot.core.world.aerodynamics import late_break_acceleration
from batbot.core.world.ball import ForceModel, LateBreak, fly, plane_crossing
from batbot.core.world.ball_config import BallConfig
from batbot.core.world.sim_config import SimConfig
from batbot.core.world.simulation import BatWorld

BALL = BallConfig()
T_B = 0.23
BREAKING = CONFIG_DIR / "breaking.toml"
Q_REST = np.array([-1.41, 1.35, -1.30, 1.34])
NEW_COLUMNS = ("family", "break_direction", *GROUPS["break"], *GROUPS["shift"])


def _breaking(**fields) -> ThrowConfig:
    """Late breaks only, aimed from a narrow release to a narrow target (the hardest corner stays aimable)."""
    base = dict(break_probability=1.0, break_shift=Uniform(lo=0.0, hi=0.4), break_onset=Uniform(lo=-0.02, hi=0.05),
                release_x=Normal(mean=2.5, sd=0.05), release_z=Normal(mean=0.5, sd=0.05),
                speed=Uniform(lo=6.5, hi=8.0), target_y=Normal(mean=-0.955, sd=0.05),
                target_z=Normal(mean=-0.10, sd=0.05), direction_sd=0.5)
    return ThrowConfig(**{**base, **fields})


def _wanted(config: ThrowConfig, seed: int, i: int):
    """Throw i's draws, re-drawn here from its own generator (the 14 uniforms, then the break's)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
    return draw(config, np.concatenate((rng.random(DRAWS_PER_THROW), rng.random(BREAK_DRAWS))))


@pytest.fixture(scope="module")
def broken() -> pd.DataFrame:
    return generate_throws(_breaking(), BALL, 45, seed=5)


# ------------------------------------------------------------------------------------------ the force law


def test_the_break_kernel_gives_a_straddling_step_its_exact_impulse():
    assert late_break_acceleration(0.0105, 2.0, -4.0, 6.0, 0.010, 0.011) == pytest.approx((1.0, -2.0, 3.0))
    assert late_break_acceleration(0.0105, 2.0, -4.0, 6.0, 0.008, 0.009) == (0.0, 0.0, 0.0)
    assert late_break_acceleration(0.0105, 2.0, -4.0, 6.0, 0.011, 0.011) == (2.0, -4.0, 6.0)  # at a point in time
    assert not LateBreak((0.0, 0.0, 0.0), 0.1).active and not LateBreak((1.0, 0.0, 0.0), math.inf).active


def test_the_simulated_ball_breaks_as_the_truth_flight(robot):
    """The break enters PyBullet from the same term as the truth integration (tolerance of
    test_simulation.py::test_ball_flies_as_the_truth_integration), with its onset inside a 1 ms step."""
    p0, v0, spin = np.array([2.5, -2.5, 0.4]), np.array([-7.0, 0.0, 1.2]), np.array([0.0, 0.0, 25.0])
    late_break = LateBreak((0.0, 8.0, -12.0), 0.1234)
    truth = fly(p0, v0, spin, ForceModel.of(BALL), late_break=late_break)
    with BatWorld(robot, SimConfig(), BALL) as world:
        world.reset(Q_REST, p0, v0, spin, late_break)
        for _ in range(300):
            world.step(Q_REST, np.zeros(4))
        pos = world.ball_state()[0]
        assert not world.contacts
        world.reset(Q_REST, p0, v0, spin)  # the same world without the break: the plain flight again
        for _ in range(300):
            world.step(Q_REST, np.zeros(4))
        plain = world.ball_state()[0]
    assert np.linalg.norm(pos - truth.position(0.3)) < 0.005  # m: 1 ms semi-implicit Euler against DOP853
    unbroken = fly(p0, v0, spin, ForceModel.of(BALL))
    assert np.linalg.norm(plain - unbroken.position(0.3)) < 0.005
    assert np.linalg.norm(pos - unbroken.position(0.3)) > 0.1  # the break is really applied (~0.23 m)


def test_a_flight_without_a_break_is_the_flight_it_always_was():
    p0, v0, spin = np.array([2.5, -1.0, 0.5]), np.array([-7.0, 0.2, 1.0]), np.array([0.0, 20.0, 0.0])
    forces = ForceModel.of(BALL)
    t = np.linspace(0.0, 0.5, 11)
    plain = fly(p0, v0, spin, forces, 0.6).position(t)
    for none in (None, LateBreak((0.0, 0.0, 0.0), 0.1), LateBreak((0.0, 0.0, 5.0), 0.7)):
        assert np.array_equal(fly(p0, v0, spin, forces, 0.6, none).position(t), plain)
    early = fly(p0, v0, spin, forces, 0.6, LateBreak((0.0, 0.0, 5.0), 0.3)).position(t)
    assert np.array_equal(early[t < 0.3], plain[t < 0.3]) and np.all(early[t > 0.31, 2] > plain[t > 0.31, 2])


# ------------------------------------------------------------------------------------------ the shift


@pytest.mark.parametrize("delta", [-0.08, -0.02, 0.0, 0.04, 0.12])
def test_without_drag_the_shift_is_the_ballistic_superposition(delta):
    """No drag, no Magnus: the true crossing less the ballistic prediction from the state at the nominal swing
    start is b tau² / 2, tau the time the break acts after the swing start: t_b (onset before it) or t_b - delta."""
    forces = ForceModel.of(BallConfig(drag=False, magnus=False))
    p0, v0, b = np.array([2.5, -0.955, 0.5]), np.array([-7.0, 0.1, 0.8]), np.array([0.0, 3.0, -7.0])
    t_c = crossing(p0, v0, np.zeros(3), forces, 0.33, 1.0)[0]  # an in-plane break leaves the crossing time
    late_break = LateBreak(tuple(b), t_c - T_B + delta)
    flight = fly(p0, v0, np.zeros(3), forces, 1.0, late_break)
    hit = plane_crossing(flight, 0.33)
    assert hit[0] == pytest.approx(t_c, abs=1e-9)
    tau = T_B - max(delta, 0.0)
    np.testing.assert_allclose(swing_shift(flight, hit, forces, 0.33, T_B), 0.5 * b[1:] * tau**2, atol=1e-8)


@pytest.mark.parametrize("delta", [-0.05, 0.0, 0.06])
def test_calibrated_drag_free_breaks_have_the_analytic_acceleration(delta):
    """Without drag the recorded shift of a calibrated break is b tau² / 2 for its recorded acceleration and onset,
    and the wanted 0.3 m."""
    ball = BallConfig(drag=False, magnus=False)
    config = _breaking(break_shift=Uniform(lo=0.3, hi=0.3), break_onset=Uniform(lo=delta, hi=delta))
    df = generate_throws(config, ball, 4, seed=9)
    b = np.linalg.norm(df[["break_ax", "break_ay", "break_az"]].to_numpy(), axis=1)
    tau = np.minimum(T_B, df.cross_t - df.break_onset)  # t_b, or t_b - delta to the onset's tolerance
    np.testing.assert_allclose(df.true_shift, 0.5 * b * tau**2, atol=1e-8)
    np.testing.assert_allclose(tau, T_B - max(delta, 0.0), atol=1e-4)
    np.testing.assert_allclose(df.true_shift, 0.3, atol=SHIFT_TOLERANCE)
    np.testing.assert_allclose(df.break_onset, np.maximum(0.0, df.cross_t - T_B + delta), atol=1e-4)


def test_the_recorded_shift_is_the_wanted_one_over_0_to_40_cm(broken):
    assert (broken.family == "late_break").all()
    wanted = np.array([_wanted(_breaking(), 5, i).break_shift for i in broken.throw_id])
    assert wanted.min() < 0.05 and wanted.max() > 0.35  # the sweep covers the range
    assert np.abs(broken.true_shift - wanted).max() < 1e-3
    np.testing.assert_allclose(broken.true_shift, np.hypot(broken.shift_y, broken.shift_z), rtol=1e-12)


@pytest.mark.parametrize("shift", [0.0, 0.4])
@pytest.mark.parametrize("direction", ["vertical", "along_bat", "across_bat"])
def test_the_ends_of_the_range_in_every_direction(shift, direction):
    config = _breaking(break_shift=Uniform(lo=shift, hi=shift), break_directions=(direction,))
    df = generate_throws(config, BALL, 3, seed=1)
    assert np.abs(df.true_shift - shift).max() < 1e-3
    assert (df.break_direction == direction).all()
    if shift == 0.0:  # no break at all: the truth flies as it would without one
        assert (df[["break_ax", "break_ay", "break_az"]].to_numpy() == 0.0).all()


def test_the_shift_lies_along_the_named_direction(broken):
    config = _breaking()
    for row in broken.itertuples():
        e = config.break_direction(row.break_direction)
        b = np.array([row.break_ax, row.break_ay, row.break_az])
        if row.true_shift < 0.01:
            continue
        assert abs(abs(b @ e) - np.linalg.norm(b)) < 1e-9 * np.linalg.norm(b)  # the break along +-e
        s = np.array([0.0, row.shift_y, row.shift_z]) / row.true_shift
        assert abs(s @ e) > math.cos(math.radians(3.0))  # the shift along it (drag bends it slightly)
        assert s @ b > 0.0  # and with the break's sign
    assert set(broken.break_direction) == {"vertical", "along_bat", "across_bat"}


def test_the_bat_directions_are_the_robot_models(robot, paper):
    """The default bat_axis is the bat's axis at the nominal hitting posture, on the planner's branch."""
    design = design_swing(robot, paper.planner)
    posture = robot.hitting_posture(np.array(paper.planner.nominal_hit_point), paper.planner.q2, design.branch)
    axis = robot.bat_axis(posture.q)
    along = np.array([0.0, axis[1], axis[2]]) / np.hypot(axis[1], axis[2])
    config = ThrowConfig()
    np.testing.assert_allclose(config.break_direction("along_bat"), along, atol=2e-4)
    across = config.break_direction("across_bat")
    assert abs(across @ config.break_direction("along_bat")) < 1e-12 and across[0] == 0.0
    assert abs(np.linalg.norm(across) - 1.0) < 1e-12


def test_magnus_and_human_throws_record_their_shift():
    """A throw without spin and break has no shift (the predictor is its own force law); a spinning one the
    Magnus share."""
    df = generate_throws(_breaking(break_probability=0.0, spin_probability=0.5, spin_rate=Uniform(lo=30.0, hi=60.0),
                                   spin_family="magnus"), BALL, 12, seed=2)
    spun = np.linalg.norm(df[["spin_x", "spin_y", "spin_z"]].to_numpy(), axis=1) > 0
    assert spun.any() and (~spun).any()
    assert (df.family[spun] == "magnus").all() and (df.family[~spun] == "human").all()
    assert df.true_shift[~spun].max() < 1e-6 and df.true_shift[spun].min() > 0.05
    assert (df.break_onset == math.inf).all() and (df.break_direction == "none").all()


# ------------------------------------------------------------------------------------------ the aim


def test_the_aimed_true_crossing_of_breaking_balls_is_the_target():
    config = load_config(BREAKING).throws.model_copy(update={"direction_sd": 0.0})
    df = generate_throws(config, BALL, 12, seed=4)
    assert {"magnus", "late_break"} <= set(df.family)
    miss = np.hypot(df.cross_y - df.target_y, df.cross_z - df.target_z)
    assert miss.max() < 1e-6
    forces = ForceModel.of(BALL)
    for row in df.itertuples():  # the stored crossing is the broken (and spun) flight's
        flight = fly([row.release_x, row.release_y, row.release_z], [row.release_vx, row.release_vy, row.release_vz],
                     [row.spin_x, row.spin_y, row.spin_z], forces, row.cross_t + 0.05, LateBreak.of_row(row))
        assert abs(flight.position(row.cross_t)[0] - 0.33) < 1e-9
        assert np.linalg.norm(flight.position(row.cross_t)[1:] - [row.cross_y, row.cross_z]) < 1e-9


def test_the_breaking_config_spans_0_to_40_cm_and_can_be_aimed():
    experiment = load_config(BREAKING)
    check_reachable(experiment.throws, experiment.ball)
    df = generate_throws(experiment.throws, experiment.ball, 30, seed=2006)
    assert set(df.family) == {"magnus", "late_break"}
    assert df.true_shift.max() < 0.4 + 1e-3 and df.true_shift.min() < 0.1 and df.true_shift.max() > 0.3
    assert np.abs(df.cross_y + 0.955).max() < 0.2 and np.abs(df.cross_z + 0.10).max() < 0.2


def test_a_break_that_cannot_be_aimed_is_refused_before_drawing():
    with pytest.raises(InputError) as exc:
        check_reachable(ThrowConfig(break_probability=1.0, break_shift=Uniform(lo=0.0, hi=0.4)), BALL)
    assert "the hardest late break this config draws cannot be aimed" in str(exc.value)
    assert "\n" not in str(exc.value)


# ------------------------------------------------------------------------------------------ unchanged throws


def test_the_default_throws_are_unchanged():
    """Seed 2006 draws what it drew before breaking balls existed (the hash of the drawn columns, and the aimed
    release velocity), under the same set id; a config dumps without the new fields while they keep their defaults."""
    df = generate_throws(ThrowConfig(), BALL, 20, seed=2006)
    cols = ["release_x", "release_y", "release_z", "speed", "spin_x", "spin_y", "spin_z", "target_y", "target_z"]
    assert hashlib.sha256(np.ascontiguousarray(df[cols].to_numpy()).tobytes()).hexdigest()[:16] == "f9a7fe624295e2a4"
    np.testing.assert_allclose(df.loc[0, ["release_vx", "release_vy", "release_vz", "cross_y"]].to_numpy(float),
                               [-5.904447373146085, -1.1551640091291138, 0.6314958404858593, -1.1268217045232565],
                               rtol=1e-12)
    assert df.attrs["throw_set"] == "g2fa28533cd60"
    assert (df.family.isin(["human"])).all() and (df.break_onset == math.inf).all()
    assert set(ThrowConfig().model_dump()) == {"hit_plane_x", "release_x", "release_y", "release_z", "speed",
                                               "target_y", "target_z", "direction_sd", "spin_probability", "spin_rate",
                                               "spin_axes"}
    config = ThrowConfig(break_probability=0.5)
    assert ThrowConfig.model_validate(config.model_dump()) == config and "break_probability" in config.model_dump()
    rng = np.random.default_rng(3)
    u = rng.random(DRAWS_PER_THROW + BREAK_DRAWS)
    short, long = draw(ThrowConfig(), u[:DRAWS_PER_THROW]), draw(ThrowConfig(), u)
    assert all(np.array_equal(getattr(short, k), getattr(long, k)) for k in ("release", "target", "deflection", "spin"))


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_throws_file_without_the_new_columns_loads(tmp_path, suffix):
    df = generate_throws(ThrowConfig(spin_probability=1.0), BALL, 4, seed=8)
    old = df.drop(columns=list(NEW_COLUMNS))
    path = tmp_path / f"old{suffix}"
    write_throws(old, path)
    back = read_throws(path)
    assert not set(NEW_COLUMNS) & set(back.columns)
    throw = Throw.from_row(throw_records(back)[0])
    assert throw.late_break is None and math.isnan(throw.true_shift) and throw.family == ""
    again = with_crossings(back, BALL)  # computes the shift of a file that has none
    np.testing.assert_allclose(again.true_shift, df.true_shift, atol=1e-9)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_breaking_throws_file_round_trips_and_runs_its_break(broken, tmp_path, suffix):
    path = write_throws(broken, tmp_path / f"b{suffix}")
    back = read_throws(path)
    pd.testing.assert_frame_equal(back, broken, check_exact=True)
    throw = Throw.from_row(throw_records(back)[int(np.argmax(back.true_shift))])
    row = back.loc[int(np.argmax(back.true_shift))]
    assert throw.late_break == LateBreak((row.break_ax, row.break_ay, row.break_az), row.break_onset)
    assert throw.true_shift == row.true_shift and throw.family == "late_break"
    again = with_crossings(back, BALL)  # the truth recomputed with the break
    np.testing.assert_allclose(again[["cross_y", "cross_z", "true_shift"]], back[["cross_y", "cross_z", "true_shift"]],
                               atol=1e-9)


@pytest.mark.parametrize(("column", "value", "fragment"), [
    ("family", "curveball", "'curveball' is not one of human, magnus, late_break"),
    ("break_direction", "sideways", "is not one of none, vertical"),
    ("break_onset", -1.0, "outside 0-60 s"),
    ("true_shift", 0.5, "differs from |(shift_y, shift_z)|"),
])
def test_bad_new_cells_are_refused(broken, tmp_path, column, value, fragment):
    bad = broken.copy()
    bad[column] = bad[column].astype(object)
    bad.loc[2, column] = value
    path = tmp_path / "bad.csv"
    bad.to_csv(path, index=False)
    with pytest.raises(InputError) as exc:
        read_throws(path)
    assert f"row 3, column {column}" in str(exc.value) and fragment in str(exc.value)


@pytest.mark.parametrize(("toml", "fragment"), [
    ("[throws]\nbreak_shift = {lo = 0.0, hi = 0.6}", "break_shift must stay within 0-0.5 m"),
    ("[throws]\nbreak_onset = {lo = 0.0, hi = 0.2}", "break_onset must stay within -1 to 0.18 s"),
    ("[throws]\nbat_axis = [1.0, 0.0, 0.01]", "has no direction in the hitting plane"),
    ("[throws]\nbreak_directions = ['diagonal']", "throws.break_directions.0"),
    ("[throws]\nbreak_directions = []", "throws.break_directions"),
    ("[throws]\nspin_family = 'curve'", "throws.spin_family"),
    ("[throws]\nbreak_probability = 2.0", "throws.break_probability"),
    ("[throws]\nswing_time = 0.0", "throws.swing_time"),
])
def test_a_bad_break_config_is_one_input_error(tmp_path, toml, fragment):
    path = tmp_path / "c.toml"
    path.write_text(toml)
    with pytest.raises(InputError) as exc:
        load_config(path)
    assert fragment in str(exc.value) and "\n" not in str(exc.value)


def test_families_are_typed():
    assert [str(f) for f in Family] == ["human", "magnus", "late_break"]


def test_breaking_throws_are_deterministic(broken):
    again = generate_throws(_breaking(), BALL, 45, seed=5)
    pd.testing.assert_frame_equal(again, broken, check_exact=True)
    assert again.attrs["throw_set"] == broken.attrs["throw_set"] != generate_throws(ThrowConfig(), BALL, 1, 5).attrs[
        "throw_set"]
