"""The step-by-step polynomial re-plan, kept here as the oracle of the compiled polynomial swing tick
(core/planning/polynomial_tick.py, the polynomials' only path in batbot): the plan objects and numpy of
Polynomial.retarget, run by the planner's step-by-step methods (the path a generator without a compiled tick takes).
"""

from __future__ import annotations

import numpy as np

from batbot.core.planning.generators import HT, PolynomialGenerator, PolynomialPlan
from batbot.core.planning.planner import HybridPlanner


class SteppedPolynomialGenerator(PolynomialGenerator):
    """A polynomial generator without a compiled tick: its re-plans are plan objects, `retarget` and `retarget_all`
    (the rank-one update of Polynomial.retarget, in numpy)."""

    compiled_tick = None

    def retarget(self, plan: PolynomialPlan, s, q_b, new_ht, request) -> PolynomialPlan:
        """The same plan ending at q_b^HT = new_ht (2,) instead of q_b[2:4]."""
        shift = np.zeros(4)
        shift[HT] = new_ht - q_b[HT]
        return PolynomialPlan(plan.polynomial.retarget(shift), plan.duration)

    def retarget_all(self, plan: PolynomialPlan, s, q_b, new_q, request) -> PolynomialPlan:
        """The same plan ending at new_q (4,) instead of q_b[:4], q2 held (its shift is 0): the planner's mode "ht"."""
        shift = np.asarray(new_q, float) - q_b[:4]
        shift[1] = 0.0
        return PolynomialPlan(plan.polynomial.retarget(shift), plan.duration)


def step_by_step(planner: HybridPlanner) -> HybridPlanner:
    """The planner with its polynomial generator replaced by the stepped one (before its first swing): every swing
    tick on the step-by-step path."""
    gen = planner.generator
    assert isinstance(gen, PolynomialGenerator), "the oracle is the polynomials' (Ruckig has no compiled tick)"
    planner.generator = SteppedPolynomialGenerator(gen.name)
    planner._compiled_swing = False
    return planner
