"""The paper's section-4 analyses (Senoo, Namiki, Ishikawa 2006, Figs. 11-14), for every trajectory generator.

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
  The zone is therefore a region of each plane x; the one the estimator uses is the hitting plane
  x = 0.33 m, which is what the pitcher's view (height, width, area) is measured on. A point is in the zone
  when the planner accepts the swing AND its first plan ends on time AND stays within the limits on the
  1 ms servo grid; a plan accepted but late (Ruckig) or breaking a limit between the planner's own check
  samples is kept apart (`accepted`, `why`), not hidden.
- 4.3 `trackable_region` (Fig. 13): from a high and a low start point in the zone the hitting point moves
  at 2 m/s along a ray in plane (9) and stops after a distance d; the largest d the arm still follows
  (no limit violation, bat point at t_b within 1 mm of the moved point) per direction, and what bounds it.
- 4.4 `timing_tolerance` (Fig. 14): the swing is planned for a ball at r_b at t_b; the ball comes at t_b + dt
  on a straight line at 6 m/s from incidence angle alpha; contact when the bat's axis segment comes within
  Delta_1 + Delta_2 of the ball's centre (eq. 20) while the ball is still on its approach, during the swing
  or the outcome's window after it. The range of dt with contact, per alpha, and for each edge whether the
  swing ends it or the analysed time window does.

Modules: `common` (the planner driven without physics, typed bounds), `swing`, `zone`, `track`, `timing` (one
analysis each), `plots` (their figures) and `run` (all of them, `paper_comparison` as typed rows beside the
paper's figures, and the outputs: Parquet tables, PNG figures (Agg), comparison.json/.csv and a JSON summary,
every file atomically).
"""
