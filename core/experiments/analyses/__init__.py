"""The paper's section-4 analyses (Senoo, Namiki, Ishikawa 2006, Figs. 11-14), for every trajectory generator:
experiments on the model that run the planner without physics (the report reads their rows).

Each analysis drives the real HybridPlanner (core/planning/planner.py) tick by tick, without physics, so what
it measures is what the simulated arm is commanded to do:

- 4.1 `swing_torques` (Fig. 11): the hitting point moves 10 cm up during the swing; joint velocities and
  torques (eq. 17, rotor inertia included) of the first plan (from r_b(0) alone) and of the corrected plan
  (what the planner commands), against the limits (eq. 15), with the peak use of each limit.
- 4.2 `strike_zone` (Fig. 12): grid points on the surface of eq. 18 at which the planner's own swing-start
  check accepts a swing. With q2 fixed and the forearm orthogonal to e_x (eq. 14), the elbow point of a
  hitting point at x is r^SW(q1(x)), q1 = -/+ acos(x / (L_u sin q2)), and the hitting point lies in the
  plane x around it: r = r^SW + L (0, cos phi, sin phi). The paper's L is its fixed forearm length L_f,
  which makes S a 2-D surface; batbot's virtual joint q5 (the contact point along the bat) makes L a
  range instead, and Barrett's elbow offset a = 45 mm makes it L = |r_HT| = sqrt(q5^2 + 2 a rho), not q5
  (core/world/robot.py), so the grid runs over L a little beyond [q5_min - a, q5_max + a] and lets l^-1 decide.
  The zone is therefore a band around the elbow on each plane x; on the hitting plane x = 0.33 m it is measured
  as the paper measures it (its height and width along the vertical and horizontal lines through the nominal
  hitting point, each end with the limit that sets it), by its radial width, and by its bounding box and area.
  A point is in the zone when the planner accepts the swing AND its first plan ends on time AND stays within the
  limits on the 1 ms servo grid; a plan accepted but late (Ruckig) or breaking a limit between the planner's own
  check samples is kept apart (`accepted`, `why`), not hidden.
- 4.3 `trackable_region` (Fig. 13): from a high and a low start point in the zone the hitting point moves
  at 2 m/s (the paper's speed) and faster (4, 6 m/s) along a ray in plane (9) and stops after a distance d; the
  largest d the arm still follows (no limit violation, bat point at t_b within 1 mm of the moved point) per
  direction, planner mode (hybrid, sw, ht) and speed, and what bounds it: a limit of the swing, or the time
  limit speed × t_b (the point cannot move farther in the swing at that speed: a lower bound, marked so).
- 4.4 `timing_tolerance` (Fig. 14): the swing is planned for a ball at r_b at t_b; the ball comes at t_b + dt
  on a straight line at 6 m/s from incidence angle alpha (and at each simulated throw's own velocity); contact
  when it comes within Delta_1 + Delta_2 of the bat (eq. 20), read four ways: the bat's axis segment or the point
  r_e aimed at r_b, during the swing alone or with its follow-through (`timing.definitions`). The range of dt with
  contact per alpha, each edge closed by the swing or reported as unbounded with the window end that closes it;
  the previous report's allowance rule beside them, with its allowance swept.

Modules: `common` (the planner driven without physics, typed bounds), `swing`, `zone`, `track`, `timing` (one
analysis each; `timing_rows` its rows beside the paper's), `plots` (their figures) and `run` (all of them,
`paper_comparison` as typed rows beside the paper's figures, each with what bounds it, and the outputs: Parquet
tables, PNG figures (Agg), comparison.json/.csv and a JSON summary, every file atomically).
"""
