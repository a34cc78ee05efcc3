"""Seeded sets of human-like throws, aimed through the hitting plane, and their Parquet / CSV files.

The paper's throws (section 3.3): a person about 2.5 m away throws the styrofoam ball at 6-8 m/s; the
robot meets it on the plane x = 0.33 m some 0.3-0.4 s later. A throw here is drawn in four steps:

1. a release point (hand) around (2.5, -0.955, +0.5) m, i.e. about 1.6 m above the floor (the
   shoulder frame's origin is 1.10 m up), and a release speed uniform in 6-8 m/s;
2. a target on the hitting plane around the nominal hitting point (0.33, -0.955, -0.10) m;
3. the launch direction that sends the ball through the target under the full force model of
   `batbot.core.world.ball` (gravity, drag, Magnus: not a parabola), found by secant (Broyden) iterations
   on the launch elevation and azimuth with `fly` + `plane_crossing`;
4. a direction scatter (the thrower's error, degrees) on top; the ball's true crossing of the
   plane (time, point, velocity) is then integrated once more and stored as the ground truth.

Spin is optional: with probability `spin_probability` a throw spins at a rate drawn in `spin_rate`
about one of `spin_axes` (world frame, constant over the flight as in ball.py).

Breaking balls (distributions.py has their physics): high-spin "magnus" throws (`spin_family`), and
"late_break" throws (`break_probability`) whose modelled gust or knuckle-like deflection, a constant
acceleration switched on near the nominal swing start (`break_onset`), is sized on the true flight so
that the hitting point truly moves by `break_shift` during the swing, vertically, along or across the
bat (`break_directions`). Every throw records that true shift (`shift_y`, `shift_z`, `true_shift`):
the true crossing against the one a gravity-and-drag predictor makes from the true state at the
nominal swing start. data/configs/breaking.toml spans 0-40 cm.

Randomness: one root `numpy.random.SeedSequence(seed)`, `.spawn(n)`, one child per throw; each
throw takes a fixed number (`DRAWS_PER_THROW`) of uniforms from its own generator whatever the
config, so throw i is the same for every n and the streams never shift when a setting changes; the
late break's `BREAK_DRAWS` come after them, so the throws of configs without breaks are the ones they
were before breaks existed (and their configs dump and hash without the break fields).
Normals are truncated at `clip` standard deviations (2 by default) by the inverse CDF (one uniform
per draw): bounded draws, so `check_reachable` can prove before drawing that the hardest throw a
config allows (slowest, farthest, highest target, strongest topspin) can still be aimed.

Files: `SCHEMA` lists every column with dtype, unit and meaning. `write_throws` writes Parquet or
CSV (by suffix) atomically with deterministic bytes; `read_throws` validates a file cell by cell and
reports the first problem as one line naming the file, the row (1 = first data row; a CSV's line
is row + 1) and the column.
"""
