"""Throw sets: seeded and reproducible, aimed through the hitting plane under drag and Magnus,
written and read back byte for byte, and every bad file or config refused with one line."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import typer
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from batbot.cli.cmd_throws import throws as throws_command
from batbot.core.config import load_config
from batbot.core.errors import InputError
from batbot.core.throws.aiming import check_reachable, generate_throws, summarize_throws, with_crossings
from batbot.core.throws.files import GROUPS, INFINITE_OK, REQUIRED, SCHEMA, read_throws, write_throws
from batbot.core.throws.throw_config import ThrowConfig
from batbot.core.world.ball import ForceModel, fly, plane_crossing
from batbot.core.world.ball_config import BallConfig

BALL = BallConfig()
N = 200


@pytest.fixture(scope="module")
def throws() -> pd.DataFrame:
    return generate_throws(ThrowConfig(), BALL, N, seed=7)


@pytest.fixture(scope="module")
def small() -> pd.DataFrame:
    return generate_throws(ThrowConfig(spin_probability=1.0, spin_axes=("random",)), BALL, 12, seed=3)


# ------------------------------------------------------------------------------------------ reproducibility


def test_schema_columns_and_dtypes(small):
    assert list(small.columns) == list(SCHEMA)
    assert {c: str(t) for c, t in small.dtypes.items()} == {c: SCHEMA[c][0] for c in SCHEMA}
    assert all(unit for _, unit, _ in SCHEMA.values())


def test_same_seed_same_frame_and_bytes_other_seed_differs(small, tmp_path):
    cfg = ThrowConfig(spin_probability=1.0, spin_axes=("random",))
    again = generate_throws(cfg, BALL, 12, seed=3)
    pd.testing.assert_frame_equal(small, again, check_exact=True)
    for suffix in (".parquet", ".csv"):
        a, b = write_throws(small, tmp_path / f"a{suffix}"), write_throws(again, tmp_path / f"b{suffix}")
        assert a.read_bytes() == b.read_bytes()
    other = generate_throws(cfg, BALL, 12, seed=4)
    assert not np.allclose(other.release_x, small.release_x)
    assert list(tmp_path.iterdir()) and not [p for p in tmp_path.iterdir() if p.suffix == ".tmp"]


def test_throw_i_does_not_depend_on_n():
    five = generate_throws(ThrowConfig(), BALL, 5, seed=11)
    ten = generate_throws(ThrowConfig(), BALL, 10, seed=11)
    pd.testing.assert_frame_equal(five, ten.iloc[:5].reset_index(drop=True), check_exact=True)


# ------------------------------------------------------------------------------------------ physics and aim


def test_throws_aimed_on_several_processes_are_the_same_rows(monkeypatch):
    """Blocks of throws on two spawned processes (the threshold lowered so that 12 throws use them) give the
    frame of one process, every column bit for bit, with the progress reaching n."""
    from batbot.core.throws import aiming

    cfg = load_config()
    monkeypatch.setattr(aiming, "PARALLEL_FROM", 4)
    seen: list[int] = []
    pooled = generate_throws(cfg.throws, cfg.ball, 12, seed=8, workers=2, progress=seen.append)
    monkeypatch.setattr(aiming, "PARALLEL_FROM", 10**9)
    alone = generate_throws(cfg.throws, cfg.ball, 12, seed=8, workers=2)
    pd.testing.assert_frame_equal(pooled, alone, check_exact=True)
    assert pooled.attrs == alone.attrs
    assert seen and seen[-1] == 12 and seen == sorted(seen)


def test_stored_crossing_is_the_integrated_flight(throws):
    forces = ForceModel.of(BALL)
    for row in throws.itertuples():
        flight = fly([row.release_x, row.release_y, row.release_z], [row.release_vx, row.release_vy, row.release_vz],
                     [row.spin_x, row.spin_y, row.spin_z], forces, 1.0)
        t, p, v = plane_crossing(flight, 0.33)
        assert abs(p[0] - 0.33) < 1e-9
        assert abs(p[1] - row.cross_y) < 1e-6 and abs(p[2] - row.cross_z) < 1e-6
        assert abs(t - row.cross_t) < 1e-9
        np.testing.assert_allclose(v, [row.cross_vx, row.cross_vy, row.cross_vz], atol=1e-6)


def test_default_throws_look_like_the_papers(throws):
    cfg = ThrowConfig()
    assert throws.speed.between(6.0, 8.0).all()
    assert throws.cross_t.between(0.25, 0.55).all()  # the paper: 0.3-0.4 s from throw to hit
    speed = np.linalg.norm(throws[["release_vx", "release_vy", "release_vz"]], axis=1)
    np.testing.assert_allclose(speed, throws.speed, rtol=1e-12)
    for col in ("target_y", "target_z", "release_x", "release_y", "release_z"):
        dist = getattr(cfg, col)
        sd = dist.truncated_sd  # the draws are clipped at mean ± 2 sd
        assert abs(throws[col].mean() - dist.mean) < 4 * sd / math.sqrt(N), col
        assert abs(throws[col].std() - sd) < 4 * sd / math.sqrt(2 * N), col
        assert throws[col].between(dist.lo, dist.hi).all()
    # the direction scatter (1 deg) adds a little to the target scatter on the plane
    miss = np.hypot(throws.cross_y - throws.target_y, throws.cross_z - throws.target_z)
    assert 0.005 < miss.mean() < 0.1
    share = (np.linalg.norm(throws[["spin_x", "spin_y", "spin_z"]], axis=1) > 0).mean()
    assert abs(share - cfg.spin_probability) < 4 * math.sqrt(0.3 * 0.7 / N)


def test_zero_scatter_throws_pass_through_their_targets_within_a_millimetre():
    cfg = ThrowConfig(direction_sd=0.0, spin_probability=0.5, spin_rate={"lo": 15.0, "hi": 25.0},
                      spin_axes=("backspin", "topspin", "sidespin", "random"))
    df = generate_throws(cfg, BALL, 40, seed=5)
    forces = ForceModel.of(BALL)
    for row in df.itertuples():
        flight = fly([row.release_x, row.release_y, row.release_z], [row.release_vx, row.release_vy, row.release_vz],
                     [row.spin_x, row.spin_y, row.spin_z], forces, 1.0)
        _, p, _ = plane_crossing(flight, cfg.hit_plane_x)
        assert math.hypot(p[1] - row.target_y, p[2] - row.target_z) < 1e-3


def test_aiming_uses_the_force_model_not_a_parabola():
    # the same draws with drag off give other launch velocities, and still hit their targets
    cfg = ThrowConfig(direction_sd=0.0, spin_probability=0.0)
    drag = generate_throws(cfg, BALL, 5, seed=2)
    vacuum = generate_throws(cfg, BallConfig(drag=False), 5, seed=2)
    np.testing.assert_array_equal(drag.target_y, vacuum.target_y)
    assert (drag.release_vz - vacuum.release_vz).abs().min() > 0.05
    for df in (drag, vacuum):
        assert np.hypot(df.cross_y - df.target_y, df.cross_z - df.target_z).max() < 1e-3


def test_a_config_whose_hardest_throw_falls_short_is_refused():
    for cfg in (ThrowConfig(target_z={"mean": 0.3, "sd": 0.1}), ThrowConfig(speed={"lo": 4.0, "hi": 8.0})):
        with pytest.raises(InputError, match=r"^throws: the hardest throw this config draws cannot reach"):
            generate_throws(cfg, BALL, 1, seed=0)
    heavy_spin = ThrowConfig(target_z={"mean": -0.1, "sd": 0.1}, spin_rate={"lo": 50.0, "hi": 80.0},
                             spin_axes=("topspin",))
    with pytest.raises(InputError, match="80 rad/s topspin"):
        check_reachable(heavy_spin, BALL)
    check_reachable(heavy_spin.model_copy(update={"spin_axes": ("backspin",)}), BALL)


def test_with_crossings_recomputes_the_truth(small):
    bare = small.drop(columns=list(GROUPS["crossing"]))
    again = with_crossings(bare, BALL, 0.33)
    pd.testing.assert_frame_equal(again[small.columns], small, check_exact=False, rtol=0, atol=1e-9)
    other = with_crossings(bare, BallConfig(magnus=False), 0.33)
    assert (other.cross_z - small.cross_z).abs().max() > 1e-3 and not other.magnus.any()


def test_another_hitting_plane_is_recorded_and_met():
    df = generate_throws(ThrowConfig(hit_plane_x=0.6, direction_sd=0.0), BALL, 3, seed=1)
    assert (df.cross_x == 0.6).all()
    assert np.hypot(df.cross_y - df.target_y, df.cross_z - df.target_z).max() < 1e-3
    moved = with_crossings(df, BALL, 0.33)
    assert (moved.cross_x == 0.33).all() and (moved.cross_t > df.cross_t).all()


def test_with_crossings_refuses_a_throw_that_never_arrives(small):
    bare = small.drop(columns=list(GROUPS["crossing"])).copy()
    bare.loc[4, "release_vx"] = 2.0
    with pytest.raises(InputError, match=r"row 5 \(throw_id 4\).*never reaches"):
        with_crossings(bare, BALL)


# ------------------------------------------------------------------------------------------ files


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_round_trip(small, tmp_path, suffix):
    path = write_throws(small, tmp_path / f"throws{suffix}")
    back = read_throws(path)
    pd.testing.assert_frame_equal(back, small, check_exact=True)
    if suffix == ".parquet":
        assert back.attrs["seed"] == 3 and back.attrs["ball"]["mass"] == BALL.mass
        import pyarrow.parquet as pq

        meta = pq.read_schema(path).metadata
        assert b'"speed": "m/s"' in meta[b"batbot.units"] and b"numpy" in meta[b"batbot.versions"]


def test_user_file_without_optional_columns(small, tmp_path):
    minimal = small[list(REQUIRED)]
    minimal.to_csv(tmp_path / "mine.csv", index=False)
    back = read_throws(tmp_path / "mine.csv")
    assert set(back.columns) == {*REQUIRED, "speed"}
    np.testing.assert_allclose(back.speed, small.speed, rtol=1e-12)
    np.testing.assert_allclose(with_crossings(back, BALL).cross_y, small.cross_y, atol=1e-9)


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_refuses_missing_column_nan_and_absurd_speed(small, tmp_path):
    path = tmp_path / "throws.csv"
    small.drop(columns=["spin_y"]).to_csv(path, index=False)
    with pytest.raises(InputError) as exc:
        read_throws(path)
    assert f"{path}: column spin_y: is missing" in _one_line(exc)

    bad = small.copy()
    bad.loc[2, "speed"] = 500.0
    write_throws(bad, path)
    with pytest.raises(InputError) as exc:
        read_throws(path)
    assert _one_line(exc) == f"{path}: row 3, column speed: 500.0 m/s is outside 0.5-60 m/s"

    bad = small.copy()
    bad.loc[6, "release_z"] = np.nan
    write_throws(bad, tmp_path / "throws.parquet")
    with pytest.raises(InputError, match=r"row 7, column release_z: the cell is empty or NaN"):
        read_throws(tmp_path / "throws.parquet")


@pytest.mark.parametrize(("column", "value", "fragment"), [
    ("release_x", 0.3, "row 2, column release_x: 0.3 m is outside 0.4-20 m (above 0.4); the release point"),
    ("release_y", 25.0, "row 2, column release_y: 25.0 m is outside -20 to 20 m"),
    ("release_vx", 1.0, "row 2, column release_vx: 1.0 m/s is outside -60 to 0 m/s (below 0); the ball must fly"),
    ("throw_id", 1.5, "row 2, column throw_id: 1.5 is not a whole number"),
    ("throw_id", 0, "row 2, column throw_id: 0 repeats an earlier row's"),
    ("drag", "maybe", "row 2, column drag: 'maybe' is not a boolean"),
    ("speed", 7.5, "row 2, column speed: 7.5 m/s differs from |release velocity|"),
])
def test_refuses_bad_values(small, tmp_path, column, value, fragment):
    bad = small.astype({column: object})
    bad.loc[1, column] = value
    bad.to_csv(tmp_path / "t.csv", index=False)
    with pytest.raises(InputError) as exc:
        read_throws(tmp_path / "t.csv")
    assert fragment in _one_line(exc)


@pytest.mark.parametrize(("how", "fragment"), [
    ("csv column", "row 1, column spin_x: True is a boolean, not a number (in rad/s)"),
    ("csv cell", "row 2, column spin_x: 'true' is not a number (in rad/s)"),
    ("parquet column", "row 1, column spin_x: True is a boolean, not a number (in rad/s)"),
    ("frame cell", "row 2, column spin_x: True is a boolean, not a number (in rad/s)"),
    ("frame id", "row 1, column throw_id: True is a boolean, not a number"),
])
def test_a_boolean_in_a_numeric_column_is_not_a_number(small, tmp_path, how, fragment):
    """pandas would read True as 1.0: a bool-typed column, a bool cell among numbers or CSV text true is refused."""
    from batbot.core.throws.files import validate_throws

    bad = small.iloc[:3].astype({"spin_x": object})
    if how == "csv cell":
        bad.loc[1, "spin_x"] = "true"
    elif how == "frame cell":
        bad.loc[1, "spin_x"] = True
    elif how == "frame id":
        bad = bad.astype({"throw_id": object}).assign(throw_id=[True, False, 2])
    else:
        bad = bad.assign(spin_x=[True, False, True])
    path = tmp_path / ("t.parquet" if how == "parquet column" else "t.csv")
    if how.startswith("frame"):
        with pytest.raises(InputError) as exc:
            validate_throws(bad)
    else:
        if path.suffix == ".parquet":
            bad.to_parquet(path, index=False)
        else:
            bad.to_csv(path, index=False)
        with pytest.raises(InputError) as exc:
            read_throws(path)
    assert fragment in _one_line(exc)


def test_refuses_a_plane_behind_the_release(small, tmp_path):
    bad = small.copy()
    bad.loc[3, ["release_x", "cross_x"]] = [1.5, 1.8]
    write_throws(bad, tmp_path / "t.parquet")
    with pytest.raises(InputError) as exc:
        read_throws(tmp_path / "t.parquet")
    assert "row 4, column cross_x: 1.8 m must be below release_x = 1.5 m" in _one_line(exc)


def test_refuses_bad_files(small, tmp_path):
    cases = {"t.json": "must end in .parquet or .csv", "none.csv": "does not exist",
             "junk.parquet": "not a readable Parquet file", "empty.csv": "not a readable CSV file",
             "header.csv": "holds no throws", "extra.csv": "column note: is not a throws column",
             "half.csv": "column cross_vz: is missing; the crossing columns"}
    (tmp_path / "t.json").write_text("{}")
    (tmp_path / "junk.parquet").write_bytes(b"PAR1 not really")
    (tmp_path / "empty.csv").write_text("")
    small.iloc[:0].to_csv(tmp_path / "header.csv", index=False)
    small.assign(note="x").to_csv(tmp_path / "extra.csv", index=False)
    small.drop(columns=["cross_vz"]).to_csv(tmp_path / "half.csv", index=False)
    for name, fragment in cases.items():
        with pytest.raises(InputError) as exc:
            read_throws(tmp_path / name)
        assert fragment in _one_line(exc), name


NUMERIC = [c for c, (dtype, _, _) in SCHEMA.items() if dtype not in ("bool", "object")]
NOT_A_NUMBER = st.text(alphabet=st.characters(codec="ascii", exclude_characters="\r\n\x00"), min_size=1,
                       max_size=8).filter(lambda s: not _parses(s))


def _parses(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(row=st.integers(0, 11), column=st.sampled_from(NUMERIC),
       value=st.one_of(st.sampled_from([math.nan, math.inf, -math.inf]), NOT_A_NUMBER),
       parquet=st.booleans())
def test_any_corrupt_cell_is_named(small, tmp_path, row, column, value, parquet):
    assume(not (column in INFINITE_OK and value == math.inf))  # (a late break that never switches on)
    bad = small.astype({column: object})
    bad.loc[row, column] = value
    if parquet and not isinstance(value, str):
        path = tmp_path / "c.parquet"
        bad.astype({column: float}).to_parquet(path, index=False)
    else:
        path = tmp_path / "c.csv"
        bad.to_csv(path, index=False)
    with pytest.raises(InputError) as exc:
        read_throws(path)
    assert f"{path}: row {row + 1}, column {column}: " in _one_line(exc)


# ------------------------------------------------------------------------------------------ config


@pytest.mark.parametrize(("toml", "fragment"), [
    ("[throws]\nspeed = {lo = 8.0, hi = 6.0}", "throws.speed: lo (8.0) must not exceed hi (6.0)"),
    ("[throws]\ntarget_z = {mean = -0.3, sd = -0.1}", "throws.target_z.sd: Input should be greater than"),
    ("[throws]\nspin_probability = 1.5", "throws.spin_probability"),
    ("[throws]\nrelease_x = {mean = 0.5, sd = 0.1}", "release_x draws span 0.3-0.7 m"),
    ("[throws]\nspin_axes = ['curveball']", "throws.spin_axes.0"),
    ("[throws]\nspin_axes = []", "throws.spin_axes"),
    ("[throws]\nspeed = {lo = 6.0, hi = 80.0}", "speed must stay within 0.5-60 m/s"),
    ("[throws]\ndirection_sd = nan", "throws.direction_sd"),
    ("[throws]\nrelese_x = 2.0", "throws.relese_x: Extra inputs"),
    ("[ball]\nmass = -1.0", "ball.mass"),
    ("[throws\n", "not valid TOML"),
])
def test_bad_config_is_one_input_error_naming_the_field(tmp_path, toml, fragment):
    path = tmp_path / "c.toml"
    path.write_text(toml)
    with pytest.raises(InputError) as exc:
        load_config(path)
    assert fragment in _one_line(exc)


def test_config_tables_are_optional(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("name = 'x'\n[planner]\nhit_time = 0.2\n[throws]\nspeed = {lo = 7.0, hi = 7.0}\n")
    exp = load_config(path)
    cfg, ball = exp.throws, exp.ball
    assert cfg.speed.lo == cfg.speed.hi == 7.0 and cfg.release_x == ThrowConfig().release_x and ball == BallConfig()
    assert (load_config(None).throws, load_config(None).ball) == (ThrowConfig(), BallConfig())


# ------------------------------------------------------------------------------------------ CLI


def _cli() -> typer.Typer:
    app = typer.Typer()
    app.command("throws")(throws_command)
    return app


def test_cli_writes_and_summarizes(tmp_path):
    out = tmp_path / "t.csv"
    result = CliRunner().invoke(_cli(), ["--n", "6", "--seed", "9", "--out", str(out)])
    assert result.exit_code == 0, result.output
    for fragment in ("6 throws, seed 9: speed", "% with spin", "hitting plane: y", "(mean ± sd)", "crossing time"):
        assert fragment in result.output, fragment
    df = read_throws(out)
    pd.testing.assert_frame_equal(df, generate_throws(ThrowConfig(), BALL, 6, 9), check_exact=True)
    assert summarize_throws(df)["n"] == 6


def test_cli_large_sets_show_progress_and_write_parquet(tmp_path):
    out = tmp_path / "t.parquet"
    result = CliRunner().invoke(_cli(), ["--n", "100", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert len(read_throws(out)) == 100 and f"wrote {out}" in result.output.replace("\n", "")


def test_cli_bad_suffix_and_bad_config_are_input_errors(tmp_path):
    result = CliRunner().invoke(_cli(), ["--n", "2", "--out", str(tmp_path / "t.xlsx")])
    assert isinstance(result.exception, InputError) and "--out" in str(result.exception)
    bad = tmp_path / "bad.toml"
    bad.write_text("[throws]\nspeed = {lo = 9.0, hi = 6.0}\n")
    result = CliRunner().invoke(_cli(), ["--n", "2", "--config", str(bad), "--out", str(tmp_path / "t.csv")])
    assert isinstance(result.exception, InputError) and "throws.speed" in str(result.exception)
    assert not (tmp_path / "t.csv").exists()
