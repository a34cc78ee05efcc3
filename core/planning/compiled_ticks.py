"""The planner's swing ticks as one compiled call each (kernels.py), beside HybridPlanner's step-by-step path, which
is their oracle (tests/test_planner.py holds them to it bit for bit) and takes the ticks they leave to it."""

from __future__ import annotations

import numpy as np

from ..world.kernels import WITHIN_LIMITS
from .generators import TICK, JerkLimitedGenerator, PolynomialGenerator, PolynomialPlan
from .kernels import REPLAN_LATE, REPLANNED, SAME_TARGET, jerk_limited_replan_tick, polynomial_tick


class CompiledSwingTicks:
    """HybridPlanner's compiled swing ticks (a mixin: they read and write the planner's state, and fall back on its
    step-by-step methods)."""

    def _init_compiled_ticks(self) -> None:
        """The compiled ticks' scratch, allocated once per planner (after its config, generator and checker)."""
        config, robot = self.config, self.robot
        # A polynomial swing's tick is one compiled call (_polynomial_tick); its scratch: the hand posture (5,), the
        # re-plan's shift (4,), the plan's q, qd, qdd and jerk blocks at the check's times, a point for no re-plan.
        self._compiled_swing = isinstance(self.generator, PolynomialGenerator)
        self._hand, self._shift, self._no_point = np.empty(5), np.zeros(4), np.zeros(3)
        self._spare_stack: np.ndarray | None = None  # polynomial_tick's new stack on a tick without a re-plan
        self._values = np.empty((config.check_samples_per_tick + 1, 16))
        # A Ruckig swing's command and check are one compiled call too (_command_and_check); its scratch: the plan's
        # q, qd, qdd at the check's times.
        self._compiled_ruckig = isinstance(self.generator, JerkLimitedGenerator)
        self._states = np.empty((config.check_samples_per_tick + 1, 12))
        # and with a confident estimate its re-plan too (_jerk_limited_tick); its scratch: the targets (2,), and the
        # new segment's duration and independent durations (3,)
        self._target, self._durations = np.empty(2), np.empty(3)
        self.checker.reserve(config.check_samples_per_tick + 1)  # the compiled tick checks into its scratch
        self._hand_constants = robot.hand_solution_constants

    def _compiled_tick(self, s: float, point: np.ndarray | None) -> bool:
        """A swing tick before impact at swing time s as one compiled call, where there is one: a polynomial swing's,
        and a Ruckig swing's with a confident estimate's `point` (m). False, with nothing changed, where the
        step-by-step path takes the tick."""
        if self._compiled_swing:
            return self._polynomial_tick(s, point)
        return point is not None and self._compiled_ruckig and self._jerk_limited_tick(s, point)

    def _jerk_limited_tick(self, s: float, point: np.ndarray) -> bool:
        """`_replan_ht` with a confident estimate's `point` (m) then `_command_and_check` of a Ruckig swing at swing
        time s, in one compiled call (kernels.jerk_limited_replan_tick: the hand posture, retarget's re-plan by
        Ruckig's calculate in C++, the command and the check, in the step-by-step path's order: the same plan,
        command and checks bit for bit; the plan in force is never more than a tick late, as start and the re-plans
        refuse that). False, with nothing changed, when the point has no hand posture, or the re-plan's inputs are
        not the common case, or Ruckig did not plan: the step-by-step path then takes the tick, and records why."""
        n = self.config.check_samples_per_tick
        stride = self._check_stride(s)
        plan, q_b, c, checker, request = self.plan, self.q_b, self.command, self.checker, self._request
        ht_planner = plan.planners["ht"]
        calculator, ruckig_input = ht_planner.replan_addresses
        upper_arm, a, lo5, hi5 = self._hand_constants
        tau, rows, margin = checker.scratch
        outcome, k, fine, lateness = jerk_limited_replan_tick(
            point, upper_arm, a, float(self.branch.elbow), lo5, hi5, self._hand, q_b, calculator, ruckig_input,
            plan.sw.address, plan.ht.address, plan.ht_start, ht_planner.spare_address(), plan.duration, request.c_v,
            request.c_a, self._target, self._durations, s, self.duration + 1e-12, TICK, self._grid_offset % stride,
            stride, n, self._times, self._states, checker.check_address, self._q_prev, c.q, c.qd, c.qdd, tau, rows,
            margin)
        if outcome != REPLANNED and outcome != SAME_TARGET and outcome != REPLAN_LATE:
            return False
        self._record_replan(s, point)
        if outcome == REPLAN_LATE:
            self.generator.replanned(plan, s, lateness, taken=False)
            self._replan_late(s, lateness)
        else:  # (the kernel moved q_b's HT joints and q5 to the hand posture's)
            if outcome == REPLANNED:
                self.plan = self.generator.replanned(plan, s, lateness, taken=True)
            c.q5 = float(q_b[4])
        self._grid_offset += 1
        self._compiled_check_end(fine, k, self._states)
        return True

    def _polynomial_tick(self, s: float, point: np.ndarray | None) -> bool:
        """`_replan_ht` (with a confident estimate's `point`, m) then `_command_and_check` of a polynomial swing at
        swing time s, in one compiled call (kernels.polynomial_tick: the same kernels in the same order, and the
        same C++ check, so the same plan, command and checks bit for bit). False, with nothing changed, when the
        point has no re-plan (no hand posture within the limits, or a non-finite shift): the step-by-step path then
        takes the tick, and records why."""
        n = self.config.check_samples_per_tick
        stride = self._check_stride(s)
        plan, q_b, c, checker = self.plan, self.q_b, self.command, self.checker
        poly = plan.polynomial
        replan = point is not None
        if replan:
            stack = np.empty_like(poly.stack)  # the re-plan's, kept by its new plan
        else:  # the kernel leaves its new stack alone: a scratch allocated once per swing shape
            if self._spare_stack is None or self._spare_stack.shape != poly.stack.shape:
                self._spare_stack = np.empty_like(poly.stack)
            stack = self._spare_stack
        upper_arm, a, lo5, hi5 = self._hand_constants
        tau, rows, margin = checker.scratch
        status, k, fine = polynomial_tick(replan, self._no_point if point is None else point, float(q_b[0]),
                                          float(q_b[1]), upper_arm, a, float(self.branch.elbow), lo5, hi5, self._hand,
                                          q_b, poly.stack, poly.end_stack, self._shift, stack, s,
                                          self.duration + 1e-12, TICK, self._grid_offset % stride, stride, n,
                                          self._times, self._values, checker.check_address, self._q_prev, c.q, c.qd,
                                          c.qdd, tau, rows, margin)
        if status != WITHIN_LIMITS:
            return False
        if replan:  # (the kernel moved q_b's HT joints and q5 to the hand posture's)
            self._record_replan(s, point)
            self.plan = PolynomialPlan(poly.with_stack(stack), plan.duration)
            c.q5 = float(q_b[4])
        self._grid_offset += 1
        self._compiled_check_end(fine, k, self._values)
        return True

    def _compiled_check_end(self, fine: bool, k: int, values: np.ndarray) -> None:
        """The checker's end after a swing tick's compiled check of k samples, values' first k rows (q, qd in
        columns 0-3, 4-7): only counted when nothing broke a limit, else the violations found and recorded."""
        if fine:
            self.checker.counted(k)
            return
        values = values[:k]
        self.checker.checked(self._times[:k], values[:, :4], values[:, 4:8], fine, q_prev=self._q_prev, dt=TICK,
                             time_offset=self.swing_start)
