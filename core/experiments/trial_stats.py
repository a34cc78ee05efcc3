"""A trial's running figures (torques, jerk, tracking, distances, the torque-rate jumps), kept by the compiled
`tick_statistics` (tick_statistics.py) on arrays allocated once per trial."""

from __future__ import annotations

import math

import numpy as np

from ..planning.generators import TICK
from ..planning.planner import HybridPlanner, Phase
from ..world.robot import Robot
from .tick_statistics import (
    ACCUMULATORS,
    BAT_SPEED_AT_IMPACT,
    COMMANDS,
    JERK_SQ,
    MIN_GAP,
    PEAK_BAT_SPEED,
    PEAK_TAU_RATE,
    SWING_TICKS,
    TRACK_SQ,
    new_accumulators,
    tick_statistics,
)


class TrialStats:
    """Running figures of a trial (torques, jerk, tracking, distances), kept by the compiled `tick_statistics` on
    arrays allocated once per trial (tick_statistics.py)."""

    def __init__(self, robot: Robot):
        self.tau_max = np.asarray(robot.limits.torque_max, float)
        self._acc = np.zeros(ACCUMULATORS)
        new_accumulators(self._acc)
        self._peak_tau_ratio, self._prev_tau, self._prev_qdd = np.zeros(4), np.zeros(4), np.zeros(4)
        self._ring, self._ring_t = np.zeros((3, 3, 4)), np.zeros(3)  # (t, q_d, qd_d, qdd_d) of the last three ticks
        self.torque_rate_jump = {"start": math.nan, "impact": math.nan}  # N m/s, see _torque_rate_jump

    @property
    def peak_tau_ratio(self) -> np.ndarray:
        """(4,) peak |tau| / tau_max per joint."""
        return self._peak_tau_ratio.copy()

    min_gap = property(lambda self: float(self._acc[MIN_GAP]), doc="m, the smallest bat-ball gap while near")
    peak_tau_rate = property(lambda self: float(self._acc[PEAK_TAU_RATE]),
                             doc="N m/s, max over joints of |d tau / dt| of the applied torque before contact")
    jerk_sq = property(lambda self: float(self._acc[JERK_SQ]), doc="sum of squared command jerks over the swing")
    track_sq = property(lambda self: float(self._acc[TRACK_SQ]), doc="sum of squared tracking errors over the swing")
    swing_ticks = property(lambda self: int(self._acc[SWING_TICKS]), doc="ticks of the swing")
    peak_bat_speed = property(lambda self: float(self._acc[PEAK_BAT_SPEED]), doc="m/s during the swing")
    bat_speed_at_impact = property(lambda self: float(self._acc[BAT_SPEED_AT_IMPACT]),
                                   doc="m/s of the planned contact point at the planned impact")

    def update(self, t, cmd, state, gap, planner: HybridPlanner, robot: Robot, touched: bool = False) -> None:
        """One tick's figures; `touched`: the ball has hit the bat (its knock is not the controller's torque
        rate, which is taken until then)."""
        phase = planner.phase
        keep = phase in (Phase.WAITING, Phase.SWING) or t <= planner.planned_impact + 1.5 * TICK
        at_impact = phase is Phase.FOLLOW_THROUGH and math.isnan(self._acc[BAT_SPEED_AT_IMPACT])
        swing = phase is Phase.SWING
        speed = math.nan
        if swing or at_impact:  # speed of the planned contact point on the bat, measured state
            speed = robot.bat_point_speed(state.q, state.qd, cmd.q5)
        tick_statistics(self._acc, self._peak_tau_ratio, self._prev_tau, self._prev_qdd, self.tau_max, self._ring,
                        self._ring_t, t, TICK, gap, cmd.q, cmd.qd, cmd.qdd, state.q, state.tau, keep, touched, swing,
                        at_impact, speed)
        jump = jump_due(t, planner)
        if jump is not None and self._acc[COMMANDS] == 3:
            self.torque_rate_jump[jump] = torque_rate_jump(robot, self._commands())

    def _commands(self) -> list[tuple]:
        """The ring's three commands, oldest first: (t, q_d, qd_d, qdd_d)."""
        return [(float(self._ring_t[k]), *(self._ring[k, i].copy() for i in range(3))) for k in range(3)]


def jump_due(t: float, planner: HybridPlanner) -> str | None:
    """Which torque-rate jump the three commands up to tick t (s) straddle: "start" on the tick after swing start,
    "impact" on the tick after the planned impact, else None."""
    if planner.swing_start is None:
        return None
    for name, at in (("start", planner.swing_start), ("impact", planner.planned_impact)):
        if abs(t - at - TICK) < TICK / 2:
            return name
    return None


def torque_rate_jump(robot: Robot, commands) -> float:
    """max over joints of |tau(t+1) - 2 tau(t) + tau(t-1)| / dt (N m/s): the step in the rate of the torque the
    command asks for (eq. 17 on q_d, qd_d, qdd_d, rotor inertia included) across the middle tick of three. A
    trajectory whose jerk jumps there (the quintic at swing start, a switch of trajectories at impact) has a
    step of M(q) times the jerk step; one with continuous jerk (the septic) only the step's curvature, O(dt)."""
    (_, *first), (_, *middle), (_, *last) = commands
    tau = [robot.inverse_dynamics(*c) for c in (first, middle, last)]
    return float(np.max(np.abs(tau[2] - 2.0 * tau[1] + tau[0]))) / TICK
