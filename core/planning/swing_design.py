"""The swing's terminal state (c_v, c_a) and start posture q_s, designed from the bat velocity wanted at
the hitting point.

The paper tuned its c_v = [1.5, 0, -1, 1.5] rad/s by hand for its own arm and posture (section 4.1). On
this arm model J(q_b) c_v is only about 0.8 m/s at the nominal hitting posture, while the paper's bat
moves at about 6 m/s near the hitting point (section 3.3). So batbot designs c_v from that speed:

- Bat velocity wanted at contact: `bat_speed` toward the pitcher (+x) and nothing across the bat's
  other perpendicular direction n = (bat axis x e_x) / |.|. The component along the bat is left free:
  it only slides the contact point along the bat (the virtual q5). With q2 held (the paper's
  q2 = const) that leaves q1, q3, q4 and two equations, and the free direction is taken so as to use
  the least of the velocity limits, min sum_j (qd_j / omega_max,j)^2 (the minimum-norm solution of the
  scaled system, numpy's lstsq). At the nominal point this gives c_v = [2.5, 0, 4.8, -5.8] rad/s, at
  most 57 % of any `paper` velocity limit; the exact solution with qd5 = 0 as well would need q3 and
  q4 at 10 rad/s.
- c_a = 0: the joints reach their top speed at contact (the quintic's velocity peaks at t_b).
- q_s = q_b - c_v t_b / 2 at the nominal hitting point (q2 held): with q_b - q_s = c_v t_b / 2, zero
  start state and c_a = 0, eq. 11's quintic becomes the smooth-step qd(t) = c_v (3 s^2 - 2 s^3),
  s = t / t_b: the velocity rises monotonically to c_v, the acceleration peaks at 1.5 c_v / t_b half-way.
  At 6 m/s the swing uses about a quarter of the `paper` torques and 57 % of the velocities: the
  margin the paper keeps for model errors and for the HT corrections (section 4.1).
- Each swing designs c_v at its own q_b(0) from r_b(0) (at swing start, as SW is fixed then) and keeps
  it for the HT re-plans, so eq. 11 stays linear in q_b^HT.

`end_state = "joint"` keeps the paper's printed (c_v, c_a) as written, with the start posture given in
the config: the reproduction runs it as its own condition.

Branch: the nominal hitting posture is the solution of l^-1 nearest the given start posture (or, when q_s
is derived, nearest the middle of the joint ranges), and every hitting posture of a swing stays on its
branch (core/world/robot.py, Branch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..world.robot import Branch, HittingPosture, ReachError, Robot
from .config import PlannerConfig

EX = np.array([1.0, 0.0, 0.0])
FREE = (0, 2, 3)  # q1, q3, q4: the joints that move the bat at contact (q2 is held)


def bat_velocity_end(robot: Robot, q: np.ndarray, q5: float, speed: float) -> np.ndarray:
    """c_v (4,) in rad/s: the bat point at (q, q5) moves at `speed` (m/s) along +x with no velocity across
    the bat besides it, q2 held, and the least use of the velocity limits (module docstring)."""
    jac = robot.bat_jacobian(q, q5)  # (3, 5): q1..q4 and q5
    axis = jac[:, 4]  # the bat's axis (the q5 column)
    across = np.cross(axis, EX)
    across /= np.linalg.norm(across)
    scale = np.asarray(robot.limits.velocity_max, float)[list(FREE)]
    system = np.vstack([EX @ jac[:, FREE], across @ jac[:, FREE]]) * scale  # in units of omega_max
    used = np.linalg.lstsq(system, np.array([speed, 0.0]), rcond=None)[0]
    c_v = np.zeros(4)
    c_v[list(FREE)] = used * scale
    return c_v


@dataclass(frozen=True)
class SwingDesign:
    """What a planner config means on one robot: the branch, the nominal hitting posture, q_s, and how each
    swing's terminal state (c_v, c_a) is found."""

    branch: Branch
    nominal: HittingPosture
    start_posture: np.ndarray  # q_s (4,), rad
    nominal_end_velocity: np.ndarray  # c_v at the nominal posture (4,), rad/s
    nominal_end_acceleration: np.ndarray  # c_a there (4,), rad/s²
    config: PlannerConfig

    def end_velocity_acceleration(self, robot: Robot, posture: HittingPosture) -> tuple[np.ndarray, np.ndarray]:
        """(c_v, c_a) of a swing to `posture`: designed there from the bat speed, or the given vectors."""
        return end_state(robot, self.config, posture)


def end_state(robot: Robot, config: PlannerConfig, posture: HittingPosture) -> tuple[np.ndarray, np.ndarray]:
    """(c_v, c_a) in rad/s, rad/s² for a swing ending at `posture`: with end_state "bat_speed" designed from
    config.bat_speed (c_a = 0), with "joint" the config's end_velocity and end_acceleration."""
    if config.end_state == "joint":
        return np.asarray(config.end_velocity, float), np.asarray(config.end_acceleration, float)
    return bat_velocity_end(robot, posture.q, posture.q5, config.bat_speed), np.zeros(4)


def design_swing(robot: Robot, config: PlannerConfig) -> SwingDesign:
    """The SwingDesign of `config` on `robot`; InputError if the nominal hitting point has no posture within
    the limits or the derived start posture is beyond a stop."""
    nominal_point = np.asarray(config.nominal_hit_point, float)
    reference = (np.asarray(config.start_posture, float) if config.start_posture is not None else
                 (robot.q_min + robot.q_max) / 2)
    try:
        candidates = robot.postures(nominal_point, config.q2)
    except ReachError as exc:
        raise InputError("planner.nominal_hit_point", str(exc)) from None
    inside = [(b, p) for b, p in candidates if _inside(robot, p)]
    if not inside:
        raise InputError("planner.nominal_hit_point", f"{nominal_point.tolist()} m has no hitting posture within the "
                                                      f"joint and q5 ranges (q2 = {config.q2} rad)")
    branch, nominal = min(inside, key=lambda c: float(np.sum((c[1].q - reference) ** 2)))
    c_v, c_a = end_state(robot, config, nominal)
    if config.start_posture is not None:
        q_s = np.asarray(config.start_posture, float)
    else:
        q_s = nominal.q - c_v * config.hit_time / 2.0
        q_s[1] = config.q2
        beyond = np.flatnonzero((q_s < robot.q_min) | (q_s > robot.q_max))
        if beyond.size:
            j = int(beyond[0])
            raise InputError("planner.bat_speed", f"{config.bat_speed} m/s derives a start posture with q{j + 1} = "
                                                  f"{q_s[j]:.3f} rad, beyond its range [{robot.q_min[j]:.3f}, "
                                                  f"{robot.q_max[j]:.3f}]; lower bat_speed or give start_posture")
    return SwingDesign(branch, nominal, q_s, c_v, c_a, config)


def _inside(robot: Robot, posture: HittingPosture) -> bool:
    lim = robot.limits
    return bool(np.all(posture.q >= robot.q_min) and np.all(posture.q <= robot.q_max)
                and lim.q5_min <= posture.q5 <= lim.q5_max)
