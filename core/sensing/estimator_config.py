"""The hitting-point estimators' settings (config only: loading a config imports no compiled kernel)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..validation import Frozen

CHI2_3DOF_999 = 16.27  # the 99.9 % quantile of chi-square with 3 degrees of freedom


class EstimatorConfig(Frozen):
    """Settings of the hitting-point estimators (SI units)."""


    kind: Literal["rls", "kalman"] = "rls"
    zone_x: float = 0.33  # m: the strike-zone plane the pre-swing hitting point lies on
    min_samples: int = Field(20, ge=3, le=1000)  # measurements before an estimate counts as confident
    max_sigma: float = Field(0.05, gt=0.0, le=10.0)  # m: predicted-point 1-sigma above which not confident
    measurement_sigma: float = Field(0.003, gt=0.0, le=1.0)  # m, per axis, the filter's R
    process_accel_sigma: float = Field(2.0, ge=0.0, le=100.0)  # m/s² white acceleration (Kalman Q)
    gate_sigma: float = Field(6.0, gt=1.0, le=100.0)  # RLS: residual gate in units of the fit's sigma
    gate_chi2: float = Field(CHI2_3DOF_999, gt=1.0, le=1e6)  # Kalman: innovation gate
    reacquire_after: int = Field(5, ge=2, le=1000)  # this many gated out in a row: start again from them
    gate_after: int = Field(5, ge=3, le=1000)  # measurements before the outlier gate is armed (an
    # outlier let in early would inflate the fit's noise estimate and the estimator's doubt for long)
    predict_step: float = Field(0.08, gt=0.0, le=0.2)  # s, longest RK4 step of the Kalman crossing prediction
    # (80 ms: within 0.05 mm and 10 us of a 0.1 ms reference for 4-9 m/s throws, far below the vision's mm)
    forgetting: float = Field(1.0, gt=0.9, le=1.0)  # RLS forgetting factor per sample (1: the paper's plain RLS)
    bias_accel_sigma: float = Field(0.5, ge=0.0, le=100.0)  # m/s² per sqrt(s): random walk of the Kalman's
    # unknown-acceleration states (Magnus from unobserved spin, drag-model error)
    model_error: float = Field(0.0, ge=-0.5, le=0.5)  # relative error of the Kalman's ball model (`model_ball`):
    # drag and lift coefficients x (1 + e), mass x (1 - e); 0: the simulated ball's own coefficients
    arrival_delay: float = Field(0.0, ge=-0.2, le=0.2)  # s: the ball crosses the plane this much later than every
    # estimate tells the planner (eq. 20's Δt: a timing error of the estimate, unknown to the planner); 0: none
