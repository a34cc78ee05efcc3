"""The planner's swing ticks as one compiled call each (kernels.py), beside HybridPlanner's step-by-step path, which
is their oracle (tests/test_planner.py holds them to it bit for bit) and takes the ticks they leave to it: the modes
"hybrid" and "sw" run here; "ht" re-plans step by step (a polynomial swing's ticks without a re-plan still run here,
a Ruckig swing's none).

A compiled re-plan builds no plan object. It writes the new plan into the swing's live state, allocated once per
planner: a polynomial's stack (two buffers, the plan in force's and the next re-plan's) or the Ruckig HT trajectory
(the HT planner's pooled trajectory in force). The planner's `plan` is built from that state on its first read after a
re-plan, with the numbers the re-plan wrote, so it is the plan the step-by-step path would have built, bit for bit. A
swing tick reads none: building one a tick cost 7-9 us, more than the rest of the tick's Python.

Why "ht" is not compiled: its re-plans solve the full inverse kinematics (q1 too), and a Ruckig swing's SW segment,
once re-planned, starts after swing time 0, which the compiled Ruckig tick does not know. A clamp is always step by
step (the compiled tick hands a point without a posture to it).
"""

from __future__ import annotations

import numpy as np

from ..world.kernels import WITHIN_LIMITS
from .generators import TICK, JerkLimitedGenerator, PolynomialGenerator, PolynomialPlan, SwingPlan, replan_window
from .kernels import REPLAN_LATE, REPLANNED, SAME_TARGET, jerk_limited_replan_tick, jerk_limited_tick, polynomial_tick


class CompiledSwingTicks:
    """HybridPlanner's compiled swing ticks and its `plan` (a mixin: they read and write the planner's state, and fall
    back on its step-by-step methods)."""

    def _init_compiled_ticks(self) -> None:
        """The compiled ticks' scratch and live state, allocated once per planner (after its config, generator and
        checker)."""
        config, robot = self.config, self.robot
        # A polynomial swing's tick is one compiled call (_polynomial_tick); its scratch: the hand posture (5,), the
        # re-plan's shift (4,), the plan's q, qd, qdd and jerk blocks at the check's times, a point for no re-plan.
        self._compiled_swing = isinstance(self.generator, PolynomialGenerator)
        self._hand, self._shift, self._no_point = np.empty(5), np.zeros(4), np.zeros(3)
        self._values = np.empty((config.check_samples_per_tick + 1, 16))
        # A Ruckig swing's command and check are one compiled call too (_command_and_check); its scratch: the plan's
        # q, qd, qdd at the check's times. Not in mode "ht": its re-planned SW segment starts after swing time 0, which
        # the compiled Ruckig tick does not know (the step-by-step path takes its every tick).
        self._compiled_ruckig = isinstance(self.generator, JerkLimitedGenerator) and config.mode != "ht"
        self._states = np.empty((config.check_samples_per_tick + 1, 12))
        # and with a confident estimate its re-plan too (_jerk_limited_tick); its scratch: the targets (2,), and the
        # new segment's duration and independent durations (3,)
        self._target, self._durations = np.empty(2), np.empty(3)
        self.checker.reserve(config.check_samples_per_tick + 1)  # the compiled tick checks into its scratch
        self._hand_constants = robot.hand_solution_constants
        # The plan in force: `_plan`, the object, or (None) the live state a compiled re-plan left, on `_base`, the
        # last plan object set, whose swing they share (a polynomial's end stack and duration; Ruckig's SW segment,
        # bound scale and planners).
        self._plan: SwingPlan | None = None
        self._base: SwingPlan | None = None
        self._stacks: tuple[np.ndarray, np.ndarray] | None = None  # polynomial: the two stacks, `_live` in force
        self._live = 0
        self._end_stack: np.ndarray | None = None
        self._ht_planner = None  # Ruckig: the HT planner, whose pooled trajectory in force a compiled re-plan took
        self._sw_address = self._ht_address = 0  # the SW and HT trajectories in force (kernels.jerk_limited_tick)
        self._ht_start, self._ht_min_duration = 0.0, 0.0  # s: the HT segment's start in swing time, its duration asked

    # ---- the plan in force ----------------------------------------------------------------------------------------
    @property
    def plan(self) -> SwingPlan | None:
        """The current plan; after a compiled re-plan, built from the live state on first read (then kept)."""
        if self._plan is None and self._base is not None:
            self._plan = self._plan_from_live_state()
        return self._plan

    @plan.setter
    def plan(self, plan: SwingPlan | None) -> None:
        """A plan object in force (the swing's first, a step-by-step re-plan's, or None): the live state is its own."""
        if self._ht_planner is not None:
            self._ht_planner.release()  # (the plan's HT segment holds its own trajectory)
            self._ht_planner = None
        self._plan = self._base = plan
        if plan is None:
            return
        if self._compiled_swing:
            stack = plan.polynomial.stack
            if self._stacks is None or self._stacks[0].shape != stack.shape:
                self._stacks = (np.empty_like(stack), np.empty_like(stack))
            self._live = 0
            self._stacks[0][:] = stack
            self._end_stack = plan.polynomial.end_stack
        elif self._compiled_ruckig:
            self._ht_planner = plan.planners["ht"]
            self._ht_planner.prepare_replans()  # (at swing start: its first re-plans then allocate nothing)
            self._sw_address, self._ht_address, self._ht_start = plan.sw.address, plan.ht.address, plan.ht_start

    def _plan_from_live_state(self) -> SwingPlan:
        """The plan object of what the last compiled re-plan left: the live stack as a polynomial of the base's
        boundary problem, or the HT planner's trajectory in force as the HT segment with the base's SW one."""
        base = self._base
        if self._compiled_swing:
            return PolynomialPlan(base.polynomial.with_stack(self._stacks[self._live].copy()), base.duration)
        return self.generator.plan_in_force(base, self._ht_start, self._ht_min_duration)

    # ---- the ticks ------------------------------------------------------------------------------------------------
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
        refuse that). A re-plan taken is the HT planner's pooled trajectory in force. False, with nothing changed, when
        the point has no hand posture, or the re-plan's inputs are not the common case, or Ruckig did not plan: the
        step-by-step path then takes the tick, and records why."""
        stride = self._check_stride(s)
        q_b, c, checker, request, ht_planner = self.q_b, self.command, self.checker, self._request, self._ht_planner
        calculator, ruckig_input = ht_planner.replan_addresses
        upper_arm, a, lo5, hi5 = self._hand_constants
        tau, rows, margin = checker.scratch
        outcome, k, fine, lateness = jerk_limited_replan_tick(
            point, upper_arm, a, float(self.branch.elbow), lo5, hi5, self._hand, q_b, calculator, ruckig_input,
            self._sw_address, self._ht_address, self._ht_start, ht_planner.spare_address(), self._base.duration,
            request.c_v, request.c_a, self._target, self._durations, s, self.duration + 1e-12, TICK,
            self._grid_offset % stride, stride, self._samples, self._times, self._states, checker.check_address,
            self._q_prev, c.q, c.qd, c.qdd, tau, rows, margin)
        if outcome != REPLANNED and outcome != SAME_TARGET and outcome != REPLAN_LATE:
            return False
        self._record_replan(s, point)
        if outcome != SAME_TARGET:  # (a re-plan was planned, taken or not)
            self.generator.replanned(lateness)
        if outcome == REPLAN_LATE:
            self._replan_late(s, lateness)
        else:  # (the kernel moved q_b's HT joints and q5 to the hand posture's)
            if outcome == REPLANNED:
                self._ht_address = ht_planner.take_spare()
                self._ht_start, self._ht_min_duration = replan_window(self._base, s)
                self._plan = None
            c.q5 = float(q_b[4])
        self._grid_offset += 1
        self._compiled_check_end(fine, k, self._states)
        return True

    def _jerk_limited_check(self, s: float, offset: int, stride: int) -> None:
        """`_command_and_check` of a Ruckig swing at swing time s in one compiled call (kernels.jerk_limited_tick), on
        the trajectories in force."""
        checker, c = self.checker, self.command
        tau, rows, margin = checker.scratch
        k, fine = jerk_limited_tick(self._sw_address, self._ht_address, self._ht_start, s, self.duration + 1e-12, TICK,
                                    offset, stride, self._samples, self._times, self._states, checker.check_address,
                                    self._q_prev, c.q, c.qd, c.qdd, tau, rows, margin)
        self._compiled_check_end(fine, k, self._states)

    def _polynomial_tick(self, s: float, point: np.ndarray | None) -> bool:
        """`_replan_ht` (with a confident estimate's `point`, m) then `_command_and_check` of a polynomial swing at
        swing time s, in one compiled call (kernels.polynomial_tick: the same kernels in the same order, and the
        same C++ check, so the same plan, command and checks bit for bit), from the live stack in force; a re-plan
        writes the other one, which is then in force. False, with nothing changed, when the point has no re-plan (no
        hand posture within the limits, or a non-finite shift): the step-by-step path then takes the tick, and records
        why."""
        stride = self._check_stride(s)
        q_b, c, checker = self.q_b, self.command, self.checker
        replan = point is not None
        live = self._live
        upper_arm, a, lo5, hi5 = self._hand_constants
        tau, rows, margin = checker.scratch
        status, k, fine = polynomial_tick(replan, self._no_point if point is None else point, float(q_b[0]),
                                          float(q_b[1]), upper_arm, a, float(self.branch.elbow), lo5, hi5, self._hand,
                                          q_b, self._stacks[live], self._end_stack, self._shift, self._stacks[1 - live],
                                          s, self.duration + 1e-12, TICK, self._grid_offset % stride, stride,
                                          self._samples, self._times, self._values, checker.check_address,
                                          self._q_prev, c.q, c.qd, c.qdd, tau, rows, margin)
        if status != WITHIN_LIMITS:
            return False
        if replan:  # (the kernel moved q_b's HT joints and q5 to the hand posture's)
            self._record_replan(s, point)
            self._live, self._plan = 1 - live, None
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
