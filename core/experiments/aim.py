"""Where a trial aims the bat (planner.aim): at the ball's centre at the contact instant, or at the crossing itself."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..config import ExperimentConfig
from ..planning.planner import HybridPlanner
from ..world.robot import Robot

Aim = Callable[[np.ndarray, "np.ndarray | None"], np.ndarray]  # (point m, velocity m/s or None) -> the point aimed at


def contact_aim(point: np.ndarray, velocity: np.ndarray | None, gap: float, bat_speed: float,
                bat_along: np.ndarray | None = None) -> np.ndarray:
    """Where to aim the bat (m, world, on the hitting plane) so that it meets the ball's centre at the contact instant.

    The bat reaches the plane at the planned impact moving toward the ball (+x) at about `bat_speed` (m/s); the ball
    meets it before, when the bat-ball gap of `gap` = r_ball + r_bat (m) has closed at bat_speed + |v_x|: a lead of
    gap / (bat_speed + |v_x|) s. Over it the ball's centre is back along its predicted velocity v at the crossing (a
    descending ball is higher then), and the bat is back along its own motion, which slides the contact point along
    the bat at `bat_along` (m/s, world, `bat_slide_velocity`: the swing design leaves the bat's velocity along its
    axis free, and the axis turns). The aim is the crossing moved by lead (-v_y, -v_z) + lead bat_along (its y, z):
    the bat's point there meets the ball's centre when they touch. `point` (m) is the predicted crossing, `velocity`
    (m/s) the ball's there: the crossing itself when no velocity is known."""
    v = velocity
    if v is None:
        return point
    lead = gap / (bat_speed + abs(float(v[0])))
    along = (0.0, 0.0) if bat_along is None else (float(bat_along[1]), float(bat_along[2]))
    return point + lead * np.array([0.0, along[0] - float(v[1]), along[1] - float(v[2])])


NOMINAL_BALL_SPEED = 6.0  # m/s along -x: the paper's throws' speed, for the lead of `bat_slide_velocity`


def bat_slide_velocity(robot: Robot, planner: HybridPlanner, gap: float, bat_speed: float) -> np.ndarray:
    """How fast the contact point slides along the bat as the bat closes the last `gap` m to the ball (m/s, world,
    along the bat's axis), at the nominal hitting posture: the bat moves back along its designed joint velocity c_v
    over the lead gap / (bat_speed + NOMINAL_BALL_SPEED), and the ball's centre, `gap` in front of the bat's axis,
    then projects elsewhere on it. Its translation along the axis and its rotation (the axis turning under the
    ball's centre, `gap` off it) both slide the contact; Pinocchio's kinematics of the two postures give both."""
    nominal = planner.design.nominal
    q, c_v = nominal.q, planner.design.nominal_end_velocity
    lead = gap / (bat_speed + NOMINAL_BALL_SPEED)
    centre = robot.bat_point(q, nominal.q5) + gap * np.array([1.0, 0.0, 0.0])
    slide = robot.q5_of_point(q - c_v * lead, centre) - robot.q5_of_point(q, centre)
    axis = robot.bat_jacobian(q, nominal.q5)[:, 4]
    return (slide / lead) * axis / np.linalg.norm(axis)


def aim_of(config: ExperimentConfig, robot: Robot, planner: HybridPlanner) -> Aim:
    """The planner config's aim as a function of a crossing and the ball's velocity there: `contact_aim`, or the
    crossing itself."""
    if config.planner.aim == "crossing":
        return lambda point, _velocity: point
    gap, speed = config.ball.radius + robot.bat_radius, config.planner.bat_speed
    along = bat_slide_velocity(robot, planner, gap, speed)
    return lambda point, velocity: contact_aim(point, velocity, gap, speed, along)
