"""The planner's compiled swing tick (polynomial_tick.py), for the generators that own one: every tick of a
polynomial swing (its re-plan toward the newest point, in every mode; the command; the dynamics check) is one
compiled call, which is the polynomial swing's only path. Python decides only what the kernel cannot: a point
without a posture is clamped toward the last target (or the target kept) before the kernel re-plans toward it, and
a refused re-plan's records. A generator without a compiled tick (Ruckig's) runs the planner's step-by-step methods.

A generator says which it has (`compiled_tick`: "polynomial", or None for none); the planner refuses a generator
that does not say. A compiled re-plan builds no plan object: it writes the new stack into the other of two buffers,
allocated once per planner. The planner's `plan` is built from them on its first read after a re-plan, with the
numbers the re-plan wrote.
"""

from __future__ import annotations

import numpy as np

from ..world.arm_kinematics import WITHIN_LIMITS
from ..world.robot import ReachError
from .generators import TICK, PolynomialPlan, SwingPlan
from .planner_types import EventKind
from .polynomial_tick import SHIFT_NOT_FINITE, TICK_STATE, polynomial_tick
from .polynomials import shift_refusal
from .refusal import Refusal, RefusalKind

COMPILED_TICKS = ("polynomial", None)  # the values a generator's `compiled_tick` may have


class CompiledSwingTicks:
    """HybridPlanner's compiled swing tick and its `plan` (a mixin: they read and write the planner's state)."""

    def _init_compiled_ticks(self) -> None:
        """The compiled tick's state, allocated once per planner (after its config, generator and checker): the
        record the command, q_b and the previous command are views of, the two stacks, and the check's times' values
        (q, qd, qdd and jerk blocks)."""
        config, robot = self.config, self.robot
        kind = getattr(self.generator, "compiled_tick", "undeclared")
        if kind not in COMPILED_TICKS:
            raise TypeError(f"the trajectory generator {type(self.generator).__name__} must declare its compiled "
                            f"tick as `compiled_tick`: 'polynomial', or None for the step-by-step path; got {kind!r}")
        self._compiled_swing = kind == "polynomial"
        self._state = np.zeros(1, TICK_STATE)
        state = self._state[0]
        state["upper_arm"], state["elbow_offset"], state["lo5"], state["hi5"] = robot.hand_solution_constants
        state["sign"], state["shoulder"] = float(self.branch.elbow), float(self.branch.shoulder)
        state["q2"], state["replan_all"] = float(config.q2), int(config.mode == "ht")
        state["tick"], state["samples"] = TICK, config.check_samples_per_tick
        # the planner's command, q_b and previous command live in the record (the compiled tick writes them)
        c = self.command
        c.q, c.qd, c.qdd = self._state["command_q"][0], self._state["command_qd"][0], self._state["command_qdd"][0]
        self._q_prev = self._state["q_prev"][0]
        self._q_b = self._state["q_b"][0]
        self._no_point = np.zeros(3)
        self._values = np.empty((config.check_samples_per_tick + 1, 16))
        self.checker.reserve(config.check_samples_per_tick + 1)  # the compiled tick checks into its scratch
        # The plan in force: `_plan`, the object, or (None) the live stack a compiled re-plan left, on `_base`, the
        # last plan object set, whose swing it shares (its end stack and duration).
        self._plan: SwingPlan | None = None
        self._base: SwingPlan | None = None
        self._stacks: np.ndarray | None = None  # (2, m, 16): the stack in force (the record's `live`) and the next
        self._end_stack: np.ndarray | None = None

    # ---- the plan in force ----------------------------------------------------------------------------------------
    @property
    def plan(self) -> SwingPlan | None:
        """The current plan; after a compiled re-plan, built from the live stack on first read (then kept)."""
        if self._plan is None and self._base is not None:
            base, live = self._base, int(self._state[0]["live"])
            self._plan = PolynomialPlan(base.polynomial.with_stack(self._stacks[live].copy()), base.duration)
        return self._plan

    @plan.setter
    def plan(self, plan: SwingPlan | None) -> None:
        """A plan object in force (the swing's first, a step-by-step re-plan's, or None): the live stack is its own."""
        self._plan = self._base = plan
        if plan is None or not self._compiled_swing:
            return
        stack = plan.polynomial.stack
        if self._stacks is None or self._stacks.shape[1:] != stack.shape:
            self._stacks = np.empty((2, *stack.shape))
        self._state[0]["live"] = 0
        self._state[0]["end"] = self.duration + 1e-12  # s, the swing's end (a check time may reach it)
        self._stacks[0] = stack
        self._end_stack = plan.polynomial.end_stack

    def _hitting_posture_in_state(self, q_b: np.ndarray) -> np.ndarray:
        """q_b (5,) copied into the compiled tick's record, and the record's view of it (the planner's q_b)."""
        self._q_b[:] = q_b
        return self._q_b

    # ---- the tick -------------------------------------------------------------------------------------------------
    def _compiled_swing_tick(self, s: float, point: np.ndarray | None, before_impact: bool) -> None:
        """A polynomial swing's tick at swing time s: the re-plan toward `point` (m; None: none this tick), and before
        the impact the command and the check, by the compiled tick. A point with no posture is clamped (or the
        target kept: `_target_clamped`) first; a re-plan whose shift is not finite is refused and kept."""
        stride = self._check_stride(s) if before_impact else 1
        status, k, fine = self._run_tick(s, point, before_impact, stride)
        if point is not None and status == WITHIN_LIMITS:
            self._record_replan(s, point)
        elif point is not None:
            point, (status, k, fine) = self._refused_replan(s, point, status, before_impact, stride)
        if point is not None:  # (the kernel moved q_b's re-planned joints and q5 to the new posture's)
            self._plan = None
            self.command.q5 = float(self._q_b[4])
        if before_impact:
            self._grid_offset += 1
            self._compiled_check_end(fine, k, self._values)

    def _refused_replan(self, s: float, point: np.ndarray, status: int, before_impact: bool,
                        stride: int) -> tuple[np.ndarray | None, tuple]:
        """The tick after the kernel refused to re-plan toward `point` with `status`: a point with no posture clamped
        toward the last target and re-planned toward (`_target_clamped`, which records it), or the target kept; a
        shift that is not finite refused. (The point re-planned toward, or None; the kernel's last result.)"""
        if status != SHIFT_NOT_FINITE:
            found = self._target_clamped(s, point, self._reach_error(point), self._solve_posture)
            if found is None:
                return None, self._run_tick(s, None, before_impact, stride)
            point = found[0]
            status, k, fine = self._run_tick(s, point, before_impact, stride)
            if status == WITHIN_LIMITS:
                return point, (status, k, fine)
            if status != SHIFT_NOT_FINITE:
                raise RuntimeError(f"the compiled tick found no posture for the clamped point {point.tolist()}")
        else:
            self._record_replan(s, point)  # (a posture was found: the re-plan is recorded, then refused)
        self._shift_refused(s)
        return None, self._run_tick(s, None, before_impact, stride)

    def _run_tick(self, s: float, point: np.ndarray | None, before_impact: bool, stride: int) -> tuple:
        """polynomial_tick at swing time s, re-planning toward `point` unless None, commanding and checking before
        the impact: its (status, samples checked, nothing broken)."""
        checker = self.checker
        return polynomial_tick(self._state, self._no_point if point is None else point, point is not None,
                               before_impact, s, self._grid_offset % stride, stride, self._stacks, self._end_stack,
                               self._times, self._values, checker.joints, checker.limits, checker.scratch,
                               checker.work)

    def _solve_posture(self, point: np.ndarray):
        """The posture a re-plan toward `point` (m) takes, as the robot solves it (ReachError when there is none):
        the full l^-1 with q2 held in mode "ht", l_HT^-1 with the swing's shoulder otherwise; on the swing's branch."""
        if self.mode == "ht":
            return self.robot.hitting_posture(point, self.config.q2, self.branch)
        return self.robot.hand_posture(point, self._q_b[0], self._q_b[1], self.branch.elbow)

    def _reach_error(self, point: np.ndarray) -> ReachError:
        """Why `point` (m) has no posture, as the robot says it (the kernel's status names no joint in words)."""
        try:
            self._solve_posture(point)
        except ReachError as exc:
            return exc
        raise RuntimeError(f"the compiled tick found no posture for {point.tolist()}, the robot's l^-1 found one")

    def _shift_refused(self, s: float) -> None:
        """A re-plan whose end-position shift is not finite: refused, the plan kept (in Polynomial.retarget's words)."""
        t = self.swing_start + s
        detail = shift_refusal(4, self._state[0]["shift"].copy())
        self._keep(Refusal(RefusalKind.NO_TRAJECTORY, t, detail=detail))
        self._event(t, EventKind.HT_PLAN_KEPT, detail)

    def _compiled_check_end(self, fine: bool, k: int, values: np.ndarray) -> None:
        """The checker's end after a swing tick's compiled check of k samples, values' first k rows (q, qd in
        columns 0-3, 4-7): only counted when nothing broke a limit, else the violations found and recorded."""
        if fine:
            self.checker.counted(k)
            return
        values = values[:k]
        self.checker.checked(self._times[:k], values[:, :4], values[:, 4:8], fine, q_prev=self._q_prev, dt=TICK,
                             time_offset=self.swing_start)
