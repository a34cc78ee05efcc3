"""Throws aimed through the hitting plane under the full force model, and seeded sets of them.

A throw's true flight includes its late break if it has one (ball.LateBreak): the aim sends the TRUE
(broken, spun) crossing to the target. A late break is calibrated on that true flight: its acceleration b
starts at the drag-free value 2 d / (t_b - max(delta, 0))² for the wanted shift d (distributions.py) and is
scaled by d / (recorded shift), with its onset re-derived from the new crossing time and the throw re-aimed,
until the recorded shift is d within SHIFT_TOLERANCE (2-4 rounds).

`swing_shift` is every throw's recorded shift during the swing: the true crossing (time t_c, point p_c) less
the crossing predicted from the true state at the nominal swing start t_s = max(0, t_c - t_b) by a model
that knows gravity and drag (the ball's) but neither the spin nor the break.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pandas as pd

from ..errors import DomainError, InputError
from ..world.ball import GRAVITY, ForceModel, LateBreak, fly, plane_crossing
from ..world.ball_config import BallConfig
from .distributions import BREAK_DRAWS, DRAWS_PER_THROW, ThrowDraw, draw
from .files import BALL_FIELDS, GROUPS, SCHEMA, drawn_set_id
from .throw_config import Family, ThrowConfig

MAX_FLIGHT = 10.0  # s: a throw that has not reached the plane by then is refused
AIM_TOLERANCE = 1e-6  # m: the aimed flight passes this close to its target
AIM_ITERATIONS = 15
SHIFT_TOLERANCE = 1e-4  # m: a late break's recorded shift is this close to the wanted one
BREAK_ITERATIONS = 25
ONSET_TOLERANCE = 1e-4  # s: a late break switches on this close to its nominal-swing-start-relative onset
NO_BREAK = LateBreak((0.0, 0.0, 0.0), math.inf)

# ----------------------------------------------------------------------------------------------- aiming


def launch_velocity(speed: float, elevation: float, azimuth: float) -> np.ndarray:
    """Release velocity (m/s) for a speed (m/s), an elevation above the horizontal (rad) and an azimuth
    (rad) from -x toward +y: speed · (-cos e cos a, cos e sin a, sin e)."""
    ce = math.cos(elevation)
    return speed * np.array([-ce * math.cos(azimuth), ce * math.sin(azimuth), math.sin(elevation)])


def flight_time_estimate(distance: float, speed: float, forces: ForceModel) -> float:
    """Time (s) to cover `distance` (m) along a straight line under drag alone (gravity ignored)."""
    k = forces.k_drag
    return distance / speed if k * distance < 1e-9 else math.expm1(k * distance) / (k * speed)


def crossing(p0, v0, spin, forces: ForceModel, plane_x: float, duration: float,
             late_break: LateBreak | None = None):
    """`plane_crossing` of the flight from (p0 m, v0 m/s, spin rad/s, the throw's late break): (t s, p m, v m/s)
    or None.

    Integrates for `duration` s and doubles it while the ball has not reached the plane, up to MAX_FLIGHT."""
    return _crossing_flight(p0, v0, spin, forces, plane_x, duration, late_break)[0]


def _crossing_flight(p0, v0, spin, forces: ForceModel, plane_x: float, duration: float,
                     late_break: LateBreak | None = None):
    """`crossing` and the flight it was found on."""
    while True:
        flight = fly(p0, v0, spin, forces, duration, late_break)
        hit = plane_crossing(flight, plane_x)
        if hit is not None or duration >= MAX_FLIGHT:
            return hit, flight
        duration = min(2.0 * duration, MAX_FLIGHT)


def swing_shift(flight, hit, forces: ForceModel, plane_x: float, swing_time: float) -> np.ndarray:
    """The true shift (m, (y, z)) of the hitting point during the swing: the true crossing `hit` of `flight` less
    the crossing predicted from the flight's state at the nominal swing start max(0, t_c - swing_time) (s) by
    gravity and `forces`' drag alone (no Magnus, no break)."""
    t_c, p_c, _ = hit
    t_s = max(0.0, float(t_c) - swing_time)
    p_s, v_s = flight.state(t_s)
    ballistic = replace(forces, k_lift=0.0)
    predicted = crossing(p_s, v_s, np.zeros(3), ballistic, plane_x, 1.3 * (float(t_c) - t_s) + 0.05)
    if predicted is None:  # pragma: no cover - a ball that truly crosses, seen without its break, still flies on
        raise DomainError(f"the prediction from the state at {t_s:.3f} s never reaches x = {plane_x}")
    return np.asarray(p_c[1:] - predicted[1][1:], float)


def _initial_aim(p0: np.ndarray, speed: float, target: np.ndarray, t: float, plane_x: float):
    """Straight line to the target raised by the gravity drop; its Jacobian d(y, z)/d(elevation, azimuth)."""
    run = p0[0] - plane_x
    dy, dz = target - p0[1:]
    azim = math.atan2(dy, run)
    elev = math.atan2(dz + 0.5 * GRAVITY * t * t, math.hypot(run, dy))
    ca, ta, te = math.cos(azim), math.tan(azim), math.tan(elev)
    drop = GRAVITY * t * t
    jac = np.array([[0.0, run / ca**2],
                    [run / (math.cos(elev) ** 2 * ca) - drop * te, run * te * ta / ca - drop * ta]])
    return np.array([elev, azim]), jac


def aim_throw(p0, speed: float, target, spin, forces: ForceModel, plane_x: float,
              tolerance: float = AIM_TOLERANCE, late_break: LateBreak | None = None,
              start: tuple[float, float] | None = None) -> tuple[float, float, tuple]:
    """Launch elevation and azimuth (rad) that send a ball released at p0 (m) with `speed` (m/s) and
    `spin` (rad/s) through `target` = (y, z) (m) on the plane x = plane_x, under the full force model.

    Broyden (secant) iterations on (elevation, azimuth) with `fly` + `plane_crossing`, starting from a
    straight line corrected for gravity; 3-6 flights. Returns (elevation, azimuth, crossing of the
    aimed flight). With a `late_break`, the broken flight is aimed; `start` (elevation, azimuth rad) replaces the
    first guess (a near solution: a late break's calibration re-aims a throw as its break changes). DomainError if
    no direction reaches the target."""
    p0, target = np.asarray(p0, float), np.asarray(target, float)
    t_guess = flight_time_estimate(float(np.linalg.norm([p0[0] - plane_x, *(target - p0[1:])])), speed, forces)
    angles, jac = _initial_aim(p0, speed, target, t_guess, plane_x)
    if start is not None:
        angles = np.asarray(start, float)
    duration = 1.3 * t_guess + 0.05
    prev = None
    for _ in range(AIM_ITERATIONS):
        hit = crossing(p0, launch_velocity(speed, *angles), spin, forces, plane_x, duration, late_break)
        if hit is None:
            break
        duration = 1.2 * hit[0] + 0.02
        miss = hit[1][1:] - target
        if np.linalg.norm(miss) < tolerance:
            return float(angles[0]), float(angles[1]), hit
        if prev is not None:  # Broyden's good update from the last step
            step, change = angles - prev[0], miss - prev[1]
            jac = jac + np.outer(change - jac @ step, step) / (step @ step)
        step = -np.linalg.solve(jac, miss)
        step *= min(1.0, 0.3 / max(np.abs(step).max(), 1e-300))  # at most 0.3 rad per iteration
        prev = (angles, miss)
        angles = angles + step
    raise DomainError(f"no launch direction at {speed:.3g} m/s from {np.round(p0, 3).tolist()} m reaches the "
                      f"target (y, z) = {np.round(target, 3).tolist()} m on x = {plane_x} m")


def _hardest_throws(config: ThrowConfig) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The release point, target and spins of the hardest throw a config can draw: from the far, low
    corner of the release draws to the high corner of the targets farthest off line, with no spin and
    with the strongest topspin (the Magnus force pushes it down) if the config can draw one."""
    ry, ty = max(((config.release_y.lo, config.target_y.hi), (config.release_y.hi, config.target_y.lo)),
                 key=lambda pair: abs(pair[1] - pair[0]))
    spins = [np.zeros(3)]
    if config.spin_probability > 0 and {"topspin", "random"} & set(config.spin_axes):
        spins.append(np.array([0.0, -config.spin_rate.hi, 0.0]))
    return np.array([config.release_x.hi, ry, config.release_z.lo]), np.array([ty, config.target_z.hi]), spins


def _hardest_breaks(config: ThrowConfig, p0: np.ndarray, target: np.ndarray) -> list[ThrowDraw]:
    """The late breaks a config draws that are hardest to aim: the largest shift at the earliest and at the latest
    onset, along each of its directions with either sign, thrown at the lowest speed from the hardest release to
    the hardest target (_hardest_throws); none if the config draws no late break."""
    if config.break_probability == 0.0 or config.break_shift.hi == 0.0:
        return []
    return [ThrowDraw(p0, config.speed.lo, target, np.zeros(2), np.zeros(3), Family.LATE_BREAK, config.break_shift.hi,
                  onset, sign * config.break_direction(name), name)
            for name in dict.fromkeys(config.break_directions) for sign in (1.0, -1.0)
            for onset in dict.fromkeys((config.break_onset.lo, config.break_onset.hi))]


def check_reachable(config: ThrowConfig, ball: BallConfig) -> None:
    """InputError if the hardest throw the config can draw (see _hardest_throws), at the lowest speed,
    cannot be aimed through its target under `ball`'s force model (a drag-heavy ball thrown too slowly
    from too far away falls short of a high target), nor the hardest of its late breaks (_hardest_breaks)
    calibrated to its largest shift."""
    forces = ForceModel.of(ball)
    p0, target, spins = _hardest_throws(config)
    for d in _hardest_breaks(config, p0, target):
        try:
            _calibrated_break(config, d, forces)
        except DomainError:
            raise InputError("throws", f"the hardest late break this config draws cannot be aimed: "
                             f"{d.break_shift:g} m {d.break_direction_name} with onset {d.break_onset:g} s, "
                             f"{config.speed.lo:g} m/s from {np.round(p0, 3).tolist()} m to (y, z) = "
                             f"{np.round(target, 3).tolist()} m on x = {config.hit_plane_x:g} m; lower break_shift.hi, "
                             "narrow break_onset, raise speed.lo, or narrow the release and target draws") from None
    for spin in spins:
        try:
            aim_throw(p0, config.speed.lo, target, spin, forces, config.hit_plane_x)
        except DomainError:
            spun = f" with {config.spin_rate.hi:g} rad/s topspin" if spin.any() else ""
            raise InputError("throws", f"the hardest throw this config draws cannot reach its target: "
                             f"{config.speed.lo:g} m/s{spun} from {np.round(p0, 3).tolist()} m to (y, z) = "
                             f"{np.round(target, 3).tolist()} m on x = {config.hit_plane_x:g} m; raise speed.lo, "
                             "or narrow the release and target draws (sd, clip)") from None



def _ball_columns(ball: BallConfig) -> dict:
    return {col: getattr(ball, name) for col, name in BALL_FIELDS.items()}


def _crossing_columns(hit, plane_x: float) -> dict:
    t, p, v = hit
    return {"cross_t": float(t), "cross_x": float(plane_x), "cross_y": float(p[1]), "cross_z": float(p[2]),
            "cross_vx": float(v[0]), "cross_vy": float(v[1]), "cross_vz": float(v[2])}


def _aimed(d, forces: ForceModel, plane_x: float, late_break: LateBreak | None, start=None):
    """The release velocity (m/s) of draw `d` aimed at its target (from `start`, see aim_throw), with its scatter,
    its true crossing and flight (with `late_break`), and the aimed (elevation, azimuth) (rad)."""
    elev, azim, hit = aim_throw(d.release, d.speed, d.target, d.spin, forces, plane_x, late_break=late_break,
                                start=start)
    v0 = launch_velocity(d.speed, elev + d.deflection[0], azim + d.deflection[1])
    if not d.deflection.any():  # (the aimed flight's own crossing, as it always was)
        return v0, hit, fly(d.release, v0, d.spin, forces, 1.3 * hit[0] + 0.05, late_break), (elev, azim)
    hit, flight = _crossing_flight(d.release, v0, d.spin, forces, plane_x, 1.3 * hit[0] + 0.05, late_break)
    if hit is None:  # pragma: no cover - a few degrees of scatter cannot stop the ball
        raise DomainError(f"a scattered throw from {d.release.tolist()} m never reaches x = {plane_x}")
    return v0, hit, flight, (elev, azim)


def _calibrated_break(config: ThrowConfig, d, forces: ForceModel):
    """A late-break throw aimed with the break that gives it its wanted true shift (module docstring):
    (release velocity, crossing, flight, break, shift (y, z)).

    Two unknowns, the break's size b (m/s²) and its onset t_on (s after release), and two conditions: the recorded
    shift is the wanted d, and t_on = max(0, t_c + delta - t_b) for the crossing time t_c the break itself changes
    (the aim lifts a ball that breaks down, so it flies longer). Broyden iterations from the drag-free b and the
    straight-line t_c, starting from the drag-free Jacobian (shift = b tau² / 2 with tau = t_c - max(t_on, t_s))."""
    plane_x, t_b, delta = config.hit_plane_x, config.swing_time, d.break_onset
    *angles, hit = aim_throw(d.release, d.speed, d.target, d.spin, forces, plane_x)  # the throw without its break
    t_c = float(hit[0])
    x = np.array([2.0 * d.break_shift / (t_b - max(delta, 0.0)) ** 2, max(0.0, t_c - t_b + delta)])
    jac = prev = None
    feasible = np.array([0.0, x[1]])  # the last (size, onset) that could be aimed
    for _ in range(BREAK_ITERATIONS):
        late_break = LateBreak(tuple(map(float, x[0] * d.break_direction)), float(x[1]))
        try:
            v0, hit, flight, angles = _aimed(d, forces, plane_x, late_break, angles)
        except DomainError:  # too strong a break for its onset (the ball cannot be lobbed that high): back off
            x = 0.5 * (x + feasible)
            continue
        feasible = x
        shift = swing_shift(flight, hit, forces, plane_x, t_b)
        t_c = float(hit[0])
        residual = np.array([float(np.hypot(*shift)) - d.break_shift, x[1] - max(0.0, t_c - t_b + delta)])
        if abs(residual[0]) < SHIFT_TOLERANCE and abs(residual[1]) < ONSET_TOLERANCE:
            return v0, hit, flight, late_break, shift
        if jac is None:
            tau = t_c - max(x[1], t_c - t_b)
            late = x[1] > t_c - t_b
            jac = np.array([[0.5 * tau * tau, -x[0] * tau if late else 0.0], [0.0, 1.0]])
        else:  # Broyden's good update from the last step
            step, change = x - prev[0], residual - prev[1]
            jac = jac + np.outer(change - jac @ step, step) / (step @ step)
        prev = (x, residual)
        x = x - np.linalg.solve(jac, residual)
        x = np.array([max(x[0], 0.0), max(x[1], 0.0)])
    raise DomainError(f"a late break of {d.break_shift:.3f} m from {np.round(d.release, 3).tolist()} m could not be "
                      f"calibrated within {SHIFT_TOLERANCE * 1e3:g} mm")  # pragma: no cover


def _throw_row(config: ThrowConfig, forces: ForceModel, child: np.random.SeedSequence) -> dict:
    """The draws, the aim and the truth of one throw (without ids and ball columns)."""
    rng = np.random.default_rng(child)
    u = rng.random(DRAWS_PER_THROW)  # (the 14 draws of every throw, as before late breaks existed)
    d = draw(config, np.concatenate((u, rng.random(BREAK_DRAWS))))
    if d.family is Family.LATE_BREAK:
        v0, hit, _flight, late_break, shift = _calibrated_break(config, d, forces)
    else:
        late_break = NO_BREAK
        v0, hit, flight, _ = _aimed(d, forces, config.hit_plane_x, None)
        shift = swing_shift(flight, hit, forces, config.hit_plane_x, config.swing_time)
    return {"release_x": d.release[0], "release_y": d.release[1], "release_z": d.release[2],
            "release_vx": v0[0], "release_vy": v0[1], "release_vz": v0[2], "speed": d.speed,
            "spin_x": d.spin[0], "spin_y": d.spin[1], "spin_z": d.spin[2],
            "target_y": d.target[0], "target_z": d.target[1], **_crossing_columns(hit, config.hit_plane_x),
            "family": str(d.family), "break_direction": d.break_direction_name or "none",
            **_break_columns(late_break), **_shift_columns(shift)}


def _break_columns(late_break: LateBreak) -> dict:
    ax, ay, az = late_break.accel
    return {"break_ax": float(ax), "break_ay": float(ay), "break_az": float(az), "break_onset": float(late_break.onset)}


def _shift_columns(shift: np.ndarray) -> dict:
    return {"shift_y": float(shift[0]), "shift_z": float(shift[1]), "true_shift": float(np.hypot(*shift))}


def _typed(rows: list[dict]) -> pd.DataFrame:
    """Rows -> a frame with SCHEMA's column order and dtypes (only the columns present)."""
    df = pd.DataFrame(rows)
    cols = [c for c in SCHEMA if c in df.columns]
    return df[cols].astype({c: SCHEMA[c][0] for c in cols}).reset_index(drop=True)


PARALLEL_FROM = 200  # throws: fewer are aimed in this process (a spawned process's start costs ~60 throws' aiming)


def generate_throws(config: ThrowConfig, ball: BallConfig, n: int, seed: int,
                    progress: Callable[[int], None] | None = None, workers: int = 1) -> pd.DataFrame:
    """`n` throws from root seed `seed`: one SCHEMA row each, throw i drawn from child i of
    SeedSequence(seed).spawn(n) (the same throw whatever n). `progress(k)` is called as throws are done (k of n).
    With `workers` > 1 and at least PARALLEL_FROM throws, blocks of throws are aimed on that many spawned
    processes: each throw depends only on (config, ball, seed, i), so the rows are the same as in one process.
    InputError if the config can draw a throw that cannot reach its target (check_reachable)."""
    if not 1 <= n <= 10_000_000:
        raise InputError("n", f"{n} throws is outside 1-10000000")
    if not 0 <= seed < 2**63:
        raise InputError("seed", f"{seed} is outside 0-{2**63 - 1}")
    check_reachable(config, ball)
    try:
        if workers > 1 and n >= PARALLEL_FROM:
            rows = _rows_on_processes(config, ball, seed, n, workers, progress)
        else:
            rows = _throw_rows(config, ball, seed, 0, n, progress)
    except DomainError as exc:  # a draw between the corners check_reachable tried
        raise InputError("throws", f"{exc}; narrow the config's draws (break_shift, break_onset, the targets) or "
                         "raise speed.lo") from None
    columns = {c: np.empty(n, SCHEMA[c][0]) for c in SCHEMA if c not in GROUPS["ball"]}
    for i, row in enumerate(rows):
        for col, value in row.items():
            columns[col][i] = value
    df = pd.DataFrame(columns).assign(**_ball_columns(ball))
    df = df[list(SCHEMA)].astype({c: SCHEMA[c][0] for c in SCHEMA})
    df.attrs = {"throw_config": config.model_dump(mode="json"), "ball": ball.model_dump(mode="json"), "seed": seed}
    df.attrs["throw_set"] = drawn_set_id(df.attrs["throw_config"], df.attrs["ball"], seed)
    return df


def _throw_rows(config: ThrowConfig, ball: BallConfig, seed: int, start: int, stop: int,
                progress: Callable[[int], None] | None = None) -> list[dict]:
    """The rows of throws start .. stop - 1 (without ball columns). Child i of SeedSequence(seed).spawn(n) is
    SeedSequence(seed, spawn_key=(i,)), whatever n, so any block can be aimed anywhere."""
    forces, rows = ForceModel.of(ball), []
    for i in range(start, stop):
        child = np.random.SeedSequence(seed, spawn_key=(i,))
        try:
            rows.append({"throw_id": i, "seed": seed, **_throw_row(config, forces, child)})
        except DomainError as exc:  # (a DomainError pickles back from a worker process; generate_throws words it)
            raise DomainError(f"throw {i} of seed {seed}: {exc}") from None
        if progress is not None:
            progress(i + 1)
    return rows


def _rows_on_processes(config: ThrowConfig, ball: BallConfig, seed: int, n: int, workers: int,
                       progress: Callable[[int], None] | None) -> list[dict]:
    """`_throw_rows` of 0 .. n - 1 in blocks (16 per worker, for the progress) on `workers` spawned processes."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    size = max(1, -(-n // (16 * workers)))
    blocks: dict = {}
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(_throw_rows, config, ball, seed, start, min(start + size, n)): start
                   for start in range(0, n, size)}
        done = 0
        for future in as_completed(futures):
            blocks[futures[future]] = future.result()
            done += len(blocks[futures[future]])
            if progress is not None:
                progress(done)
    return [row for start in sorted(blocks) for row in blocks[start]]


def with_crossings(df: pd.DataFrame, ball: BallConfig, hit_plane_x: float = 0.33,
                   swing_time: float = 0.23) -> pd.DataFrame:
    """A copy of a throws frame with the truth at the plane x = hit_plane_x (m) (re)computed from the
    release state, spin and late break (if the frame has break columns; none otherwise) under `ball`'s force
    model: the crossing and the shift during a swing of `swing_time` s (swing_shift); the ball columns set to
    `ball`.
    InputError naming the row if a throw never reaches the plane within MAX_FLIGHT."""
    forces, rows = ForceModel.of(ball), []
    for r, row in enumerate(df.itertuples(index=False), start=1):
        p0 = np.array([row.release_x, row.release_y, row.release_z])
        v0 = np.array([row.release_vx, row.release_vy, row.release_vz])
        late_break = LateBreak.of_row(row)
        if p0[0] <= hit_plane_x or v0[0] >= 0.0:
            hit = None
        else:
            speed = float(np.linalg.norm(v0))
            hit, flight = _crossing_flight(p0, v0, [row.spin_x, row.spin_y, row.spin_z], forces, hit_plane_x,
                                           1.3 * flight_time_estimate(p0[0] - hit_plane_x, speed, forces) + 0.05,
                                           late_break)
        if hit is None:
            raise InputError(f"row {r} (throw_id {row.throw_id})",
                             f"the ball released at {np.round(p0, 3).tolist()} m never reaches the hitting plane "
                             f"x = {hit_plane_x} m within {MAX_FLIGHT:g} s")
        shift = swing_shift(flight, hit, forces, hit_plane_x, swing_time)
        rows.append({**row._asdict(), **_crossing_columns(hit, hit_plane_x), **_shift_columns(shift),
                     **_ball_columns(ball)})
    out = _typed(rows) if rows else df.copy()
    out.attrs = {**df.attrs, "ball": ball.model_dump(mode="json")}
    return out


def summarize_throws(df: pd.DataFrame) -> dict[str, float]:
    """Figures of a throw set: count, speed range (m/s), share with spin, crossing y/z mean and sd (m),
    crossing time range (s)."""
    spin = np.linalg.norm(df[["spin_x", "spin_y", "spin_z"]].to_numpy(), axis=1)
    out = {"n": len(df), "speed_min": df.speed.min(), "speed_max": df.speed.max(),
           "spin_share": float((spin > 0).mean())}
    if "cross_t" in df:
        out |= {"cross_y_mean": df.cross_y.mean(), "cross_y_sd": df.cross_y.std(ddof=1) if len(df) > 1 else 0.0,
                "cross_z_mean": df.cross_z.mean(), "cross_z_sd": df.cross_z.std(ddof=1) if len(df) > 1 else 0.0,
                "cross_t_min": df.cross_t.min(), "cross_t_max": df.cross_t.max()}
    return {k: float(v) for k, v in out.items()}
