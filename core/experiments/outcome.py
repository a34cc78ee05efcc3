"""What a trial's bat-ball contact was: a batted ball, a touch, a miss; typed, with the thresholds as config.

A hit is a batted ball (DESIGN.md): contact during the swing near the planned impact, with a positive
normal impulse, from a bat that is swinging, and the ball leaving back toward the pitcher's side (+x) into a
fair wedge. Everything else that touches the ball is recorded with its kind, but it is not a success:

    ERROR       the trial could not be decided (non-finite state, a ball through the bat, a joint through its stop)
    NO_SWING    the planner never swung (its typed Refusal says why), whatever touched the ball
    MISS        a swing without any contact that pushed on the ball (a fly-by within PyBullet's contact
                margin reports contact points with zero force: that is no contact)
    GRAZE       contact whose normal impulse is below `min_normal_impulse`
    OFF_WINDOW  contact outside [planned impact - window_before, planned impact + window_after], e.g. the
                slowing bat in the follow-through, or the ball meeting the bat before the swing is under way
    OFF_BAT     contact off the bat's usable length (q5 outside the robot's [q5_min, q5_max]: the flange, the
                upper arm, the bat's end), however hard
    UNREACHABLE a swing that did not bat a ball whose point it could not reach: the newest estimate's hitting
                point had no plan within the limits at the swing's end (the planner clamped its target), whatever
                touched the ball
    PARKED_BAT  contact from a bat moving toward the ball slower than `min_bat_speed` along the normal
    FOUL        batted, but the ball leaves outside the fair wedge (azimuth, elevation)
    BATTED      the success

The first contact decides (a ball touched twice is judged by the first touch). The contact's figures
(speeds, impulse, exit direction, the effective coefficient of restitution) come from the simulation's
states just before and just after the contact steps, not from the config.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from .outcome_config import OutcomeConfig


class Outcome(StrEnum):
    BATTED = "batted"
    FOUL = "foul"
    GRAZE = "graze"
    PARKED_BAT = "parked_bat"
    OFF_WINDOW = "off_window"
    OFF_BAT = "off_bat"
    UNREACHABLE = "unreachable"
    MISS = "miss"
    NO_SWING = "no_swing"
    ERROR = "error"

    @property
    def is_touch(self) -> bool:
        """Contact that is not a batted ball: a graze, a foul, a near-parked bat, or off the swing window."""
        return self in (Outcome.FOUL, Outcome.GRAZE, Outcome.PARKED_BAT, Outcome.OFF_WINDOW, Outcome.OFF_BAT)


class ErrorKind(StrEnum):
    """Why an error row has no outcome, which decides whether the next run of a sweep keeps it."""

    PHYSICS = "physics"  # the simulated physics failed (a TrialError): a function of the trial, the same every run
    TRANSIENT = "transient"  # a lost worker, or any other failure of the run rather than the trial: recomputed


@dataclass(frozen=True)
class Contact:
    """The first bat-ball contact of a trial, from the simulation's states around the contact steps.
    Vectors are world frame (m/s); `normal` is the unit contact normal from the bat toward the ball."""

    t: float  # s, trial time of the first step with a positive normal force
    q5: float  # m, where along the bat (the virtual joint's coordinate)
    normal: np.ndarray
    impulse: float  # N s, the normal impulse over the contact steps
    steps: int  # physics steps with a positive normal force
    bat_velocity: np.ndarray  # of the bat's surface point at the contact, just before
    bat_velocity_after: np.ndarray  # the same point just after
    ball_velocity_in: np.ndarray  # just before
    ball_velocity_out: np.ndarray  # just after: the exit velocity
    point: np.ndarray | None = None  # m, world: where on the bat's surface (impulse-weighted)
    q: np.ndarray | None = None  # rad, the arm's posture just before the contact

    @property
    def bat_speed(self) -> float:
        """m/s, |bat velocity| at the contact point before the contact."""
        return float(np.linalg.norm(self.bat_velocity))

    @property
    def bat_normal_speed(self) -> float:
        """m/s, the bat's velocity toward the ball along the normal (> 0: swinging into it)."""
        return float(self.bat_velocity @ self.normal)

    @property
    def exit_speed(self) -> float:
        return float(np.linalg.norm(self.ball_velocity_out))

    @property
    def exit_azimuth(self) -> float:
        """deg, atan2(vy, vx) of the exit velocity: 0 straight back toward the pitcher."""
        vx, vy, _ = self.ball_velocity_out
        return math.degrees(math.atan2(vy, vx))

    @property
    def exit_elevation(self) -> float:
        """deg above the horizontal of the exit velocity."""
        vx, vy, vz = self.ball_velocity_out
        return math.degrees(math.atan2(vz, math.hypot(vx, vy)))

    @property
    def restitution(self) -> float:
        """The effective coefficient of restitution along the normal, Newton's (and Bullet's): -(separating speed) /
        (approach speed), bat and ball velocities both taken at the contact point, before and after."""
        return self._restitution(self.bat_velocity_after)

    @property
    def restitution_bat_before(self) -> float:
        """The same with the bat's velocity before the contact in the separating speed too: -(v_ball_out -
        v_bat_in) . n / ((v_ball_in - v_bat_in) . n). Lower than `restitution` by the bat's own loss of speed along
        the normal over the approach speed (the arm's recoil): the figure a bat-ball test on a fixed swing reports."""
        return self._restitution(self.bat_velocity)

    def _restitution(self, bat_after: np.ndarray) -> float:
        """-(separating speed) / (approach speed) along the normal, the bat's velocity `bat_after` in the former."""
        approach = float((self.ball_velocity_in - self.bat_velocity) @ self.normal)
        separation = float((self.ball_velocity_out - bat_after) @ self.normal)
        return -separation / approach if approach < -1e-9 else math.nan


def classify(contact: Contact | None, swung: bool, planned_impact: float, config: OutcomeConfig,
             usable_q5: tuple[float, float] | None = None, target_unreachable: bool = False) -> Outcome:
    """The outcome of a decided trial (errors are classified by whoever caught them). `usable_q5` (m): the bat's
    usable length, [q5_min, q5_max] (None: any contact point counts); `target_unreachable`: the swing ended toward a
    clamped target (the planner's), which makes any outcome but a batted ball UNREACHABLE."""
    if not swung:
        return Outcome.NO_SWING
    outcome = _contact_outcome(contact, planned_impact, config, usable_q5)
    return Outcome.UNREACHABLE if target_unreachable and outcome is not Outcome.BATTED else outcome


def classify_unplanned(contact: Contact | None, config: OutcomeConfig,
                       usable_q5: tuple[float, float] | None = None) -> Outcome:
    """The outcome of a trial whose arm something other than the planner drove (a policy's joint targets,
    core/experiments/stepping.py): its first contact judged as a swing's is, but for the swing window, which only a
    planned impact has (OFF_WINDOW never happens); no contact is a MISS (the arm was driven: it counts as a swing)."""
    return _contact_outcome(contact, None, config, usable_q5)


def _contact_outcome(contact: Contact | None, planned_impact: float | None, config: OutcomeConfig,
                     usable_q5: tuple[float, float] | None) -> Outcome:
    """The outcome of a swing's first contact (None: no contact); `planned_impact` (s) None: no window to be in."""
    if contact is None:
        return Outcome.MISS
    if contact.impulse < config.min_normal_impulse:
        return Outcome.GRAZE
    if planned_impact is not None and not -config.window_before <= contact.t - planned_impact <= config.window_after:
        return Outcome.OFF_WINDOW
    if usable_q5 is not None and not usable_q5[0] <= contact.q5 <= usable_q5[1]:
        return Outcome.OFF_BAT
    if contact.bat_normal_speed < config.min_bat_speed:
        return Outcome.PARKED_BAT
    fair = (abs(contact.exit_azimuth) <= config.fair_azimuth
            and config.min_elevation <= contact.exit_elevation <= config.max_elevation)
    return Outcome.BATTED if fair else Outcome.FOUL
