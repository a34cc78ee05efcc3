"""Polynomial joint trajectories: the paper's quintic (eq. 11) and a septic.

numpy, and two compiled kernels on the 1 kHz path (core/planning/polynomial_tick.py: evaluation and the re-plan's
shift); nothing here knows about the robot. Every function works on n joints at once (joint_inputs).

Quintic (Senoo, Namiki, Ishikawa 2006, eq. 11): q(t) = sum_i k_i t^i with the six boundary values
q(0) = q0, qd(0) = v0, qdd(0) = a0, q(tb) = qb, qd(tb) = cv, qdd(tb) = ca.

Septic: the same with the jerk given at both ends too (eight boundary values, k_0..k_7), the "order 7 or
more" the paper names (section 4.1) so that the torque, not only the acceleration, is smooth at the ends.
Both are `Polynomial`s: linear in qb, so moving the end position is a rank-one update (`retarget`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ..errors import TrajectoryError
from .joint_inputs import check_duration, classify_times, joint_vectors
from .polynomial_tick import power_values, shifted_stack


def quintic_coefficients(
    q0: npt.ArrayLike,  # rad
    v0: npt.ArrayLike,  # rad/s
    a0: npt.ArrayLike,  # rad/s^2
    qb: npt.ArrayLike,  # rad
    cv: npt.ArrayLike,  # rad/s
    ca: npt.ArrayLike,  # rad/s^2
    tb: float,  # s
) -> np.ndarray:
    """Coefficients k_0..k_5 of the paper's quintic (eq. 11), shape (6, n); row i multiplies t^i.

    The quintic runs from (q0, v0, a0) at t = 0 to (qb, cv, ca) at t = tb. Inputs broadcast to (n,)
    (all scalars give n = 1). Raises TrajectoryError (a ValueError) unless tb is finite and > 0, or
    if an input is not finite or the shapes do not broadcast.
    """
    tb = check_duration("tb", tb, allow_zero=False)
    v = joint_vectors(q0=q0, v0=v0, a0=a0, qb=qb, cv=cv, ca=ca)
    q0, v0, a0, cv, ca = v["q0"], v["v0"], v["a0"], v["cv"], v["ca"]
    dq = v["qb"] - q0  # rad
    tb2 = tb * tb
    k = np.empty((6, dq.shape[0]))
    k[0] = q0
    k[1] = v0
    k[2] = a0 / 2.0
    k[3] = (20.0 * dq - tb * (8.0 * cv + 12.0 * v0) + tb2 * (ca - 3.0 * a0)) / (2.0 * tb**3)
    k[4] = (-30.0 * dq + tb * (14.0 * cv + 16.0 * v0) - tb2 * (2.0 * ca - 3.0 * a0)) / (2.0 * tb**4)
    k[5] = (12.0 * dq - 6.0 * tb * (cv + v0) + tb2 * (ca - a0)) / (2.0 * tb**5)
    return k


def septic_coefficients(
    q0: npt.ArrayLike,  # rad
    v0: npt.ArrayLike,  # rad/s
    a0: npt.ArrayLike,  # rad/s^2
    j0: npt.ArrayLike,  # rad/s^3
    qb: npt.ArrayLike,  # rad
    vb: npt.ArrayLike,  # rad/s
    ab: npt.ArrayLike,  # rad/s^2
    jb: npt.ArrayLike,  # rad/s^3
    tb: float,  # s
) -> np.ndarray:
    """Coefficients k_0..k_7 (8, n) of the 7th-order polynomial with position, velocity, acceleration and jerk
    given at t = 0 and t = tb: the paper's "order 7 or more" (section 4.1) that makes the torque smooth, since the
    jerk is continuous at both ends. k_0..k_3 come from the start; k_4..k_7 solve the end conditions (a 4x4
    system, constant once scaled by tb: `_END_SYSTEM`). Raises TrajectoryError as quintic_coefficients."""
    tb = check_duration("tb", tb, allow_zero=False)
    v = joint_vectors(q0=q0, v0=v0, a0=a0, j0=j0, qb=qb, vb=vb, ab=ab, jb=jb)
    start = np.stack([v["q0"], v["v0"], v["a0"] / 2.0, v["j0"] / 6.0])  # k_0..k_3
    end = np.stack([v["qb"], v["vb"], v["ab"], v["jb"]])
    k = np.empty((8, start.shape[1]))
    k[:4] = start
    # What k_0..k_3 leave of each end condition d (d-th derivative at tb), scaled by tb^d: the normalised system.
    residual = np.empty((4, start.shape[1]))
    for d in range(4):
        reached = sum(_FALLING[i, d] * k[i] * tb ** (i - d) for i in range(d, 4))
        residual[d] = (end[d] - reached) * tb**d
    k[4:] = (_END_SOLVE @ residual) / tb ** np.arange(4.0, 8.0)[:, None]
    return k


def _falling_factorials(m: int) -> np.ndarray:
    """F[i, d] = i! / (i - d)! (0 for d > i): the d-th derivative's factor of t^i."""
    f = np.zeros((m, m))
    for i in range(m):
        for d in range(i + 1):
            f[i, d] = math.perm(i, d)
    return f


_FALLING = _falling_factorials(8)
# The end conditions of k_4..k_7 at tb = 1: row d is the d-th derivative of t^4..t^7 at t = 1.
_END_SYSTEM = _FALLING[4:8, 0:4].T.copy()
_END_SOLVE = np.linalg.inv(_END_SYSTEM)


def _derivative(c: np.ndarray) -> np.ndarray:
    """Coefficients (m-1, n) of the time derivative of the polynomial with coefficients c (m, n)."""
    return c[1:] * np.arange(1.0, c.shape[0])[:, None]


def _stacked(coeffs: np.ndarray) -> np.ndarray:
    """(m, 4n) power-basis matrix whose product with [1, t, ..., t^(m-1)] gives q, qd, qdd and jerk."""
    m, n = coeffs.shape
    out = np.zeros((m, 4 * n))
    c = coeffs
    for d in range(4):
        out[: m - d, d * n : (d + 1) * n] = c
        c = _derivative(c)
    return out


# d k / d qb of each polynomial at tb = 1 (every other boundary value fixed): the smooth steps. Quintic (eq. 11):
# [0, 0, 0, 10, -15, 6]; septic: [0, 0, 0, 0, 35, -84, 70, -20]; scaled by tb^-i.
_END_BASIS = {6: np.array([0.0, 0.0, 0.0, 10.0, -15.0, 6.0]),
              8: np.array([0.0, 0.0, 0.0, 0.0, *_END_SOLVE[:, 0]])}


def shift_refusal(n: int, shift: np.ndarray) -> str:
    """Why a re-plan's end-position shift (rad) is refused: it is not n finite values."""
    return f"shift must be {n} finite values, got {shift!r}"


@dataclass(frozen=True, eq=False)
class Polynomial:
    """A polynomial joint trajectory q(t) = sum_i coeffs[i] t^i over [0, duration], of the orders with a
    closed-form boundary problem here: 5 (6 coefficients, the paper's quintic) and 7 (8, the septic).

    `coeffs` is (m, n) (stored read-only), `duration` the boundary time tb in s. `evaluate` and `jerk`
    evaluate the polynomial as it stands for any t, including outside [0, duration]: whether to extrapolate
    is the caller's decision. Compared by identity (eq=False), since it holds arrays. Evaluation is the
    powers of t times a precomputed (m, 4n) matrix, in one compiled call for the 1 kHz loop (t <= a few s, so the
    power basis loses nothing against Horner's scheme).
    """

    coeffs: np.ndarray
    duration: float  # s
    _stack: np.ndarray = field(init=False, repr=False)  # (m, 4n): q, qd, qdd, jerk blocks
    _end_stack: np.ndarray = field(init=False, repr=False)  # (m, 4): d _stack / d qb_j, one joint

    def __post_init__(self) -> None:
        coeffs = np.array(self.coeffs, dtype=float)
        if coeffs.ndim != 2 or coeffs.shape[0] not in _END_BASIS or coeffs.shape[1] < 1:
            raise TrajectoryError(f"coeffs must have shape (m, n) with m in {sorted(_END_BASIS)} and n >= 1, "
                                  f"got {coeffs.shape}")
        if not np.all(np.isfinite(coeffs)):
            raise TrajectoryError("coeffs must all be finite")
        duration = check_duration("duration", self.duration, allow_zero=False)
        m = coeffs.shape[0]
        coeffs.flags.writeable = False
        stack = _stacked(coeffs)
        stack.flags.writeable = False
        object.__setattr__(self, "coeffs", coeffs)
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "_stack", stack)
        object.__setattr__(self, "_end_stack", _stacked((_END_BASIS[m] / duration ** np.arange(float(m)))[:, None]))

    def retarget(self, shift: np.ndarray) -> Polynomial:
        """The same boundary problem with the end position moved by `shift` (rad, shape (n,)).

        The boundary problem is linear in qb, so the coefficients move by shift times the smooth step scaled by
        tb (quintic: k3..k5 by shift * (10/tb^3, -15/tb^4, 6/tb^5)): the paper's per-tick HT re-plan, without
        re-validating the unchanged inputs.
        """
        shift = np.asarray(shift, dtype=float)
        stack = np.empty_like(self._stack)
        if shift.shape != (self.n,) or not shifted_stack(self._stack, self._end_stack, shift, stack):
            raise TrajectoryError(shift_refusal(self.n, shift))
        return self.with_stack(stack)

    @property
    def stack(self) -> np.ndarray:
        """(m, 4n) read-only: the power-basis matrix of q, qd, qdd and jerk (see _stacked)."""
        return self._stack

    @property
    def end_stack(self) -> np.ndarray:
        """(m, 4) read-only: d stack / d qb_j of one joint, the smooth step `retarget` adds."""
        return self._end_stack

    def with_stack(self, stack: np.ndarray) -> Polynomial:
        """The same boundary problem with the end position moved, given the moved problem's stack (m, 4n), as
        `retarget` (or the compiled polynomial_tick) computed it from this one's; `stack` is taken over (made
        read-only, not copied)."""
        new = object.__new__(type(self))
        stack.flags.writeable = False
        coeffs = stack[:, : self.n]  # a read-only view: the q block of the stack
        object.__setattr__(new, "coeffs", coeffs)
        object.__setattr__(new, "duration", self.duration)
        object.__setattr__(new, "_stack", stack)
        object.__setattr__(new, "_end_stack", self._end_stack)
        return new

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.coeffs.shape[1]

    def _values(self, t: npt.ArrayLike) -> tuple[bool, np.ndarray]:
        """(whether t is a scalar, the q, qd, qdd and jerk blocks at t: (4n,) for a scalar, (len(t), 4n) else)."""
        scalar, tt = classify_times(t)
        times = np.array((tt,)) if scalar else tt
        out = np.empty((times.shape[0], self._stack.shape[1]))
        power_values(self._stack, times, out)  # compiled: it runs for every tick of a swing
        return scalar, out[0] if scalar else out

    def evaluate(self, t: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at time(s) t in s: shapes (n,) for a scalar t, (len(t), n) for a 1-D t."""
        n = self.n
        _, v = self._values(t)
        return v[..., :n], v[..., n : 2 * n], v[..., 2 * n : 3 * n]

    def jerk(self, t: npt.ArrayLike) -> np.ndarray:
        """Jerk (rad/s^3) at time(s) t in s: shape (n,) for a scalar t, (len(t), n) for a 1-D t."""
        n = self.n
        return self._values(t)[1][..., 3 * n :]


class Quintic(Polynomial):
    """The paper's quintic (eq. 11); coeffs (6, n)."""

    @classmethod
    def from_boundary(
        cls,
        q0: npt.ArrayLike,  # rad
        v0: npt.ArrayLike,  # rad/s
        a0: npt.ArrayLike,  # rad/s^2
        qb: npt.ArrayLike,  # rad
        cv: npt.ArrayLike,  # rad/s
        ca: npt.ArrayLike,  # rad/s^2
        tb: float,  # s
    ) -> Quintic:
        """The quintic from (q0, v0, a0) at t = 0 to (qb, cv, ca) at t = tb; see quintic_coefficients."""
        return cls(quintic_coefficients(q0, v0, a0, qb, cv, ca, tb), tb)


class Septic(Polynomial):
    """The 7th-order polynomial with jerk at both ends (septic_coefficients); coeffs (8, n)."""

    @classmethod
    def from_boundary(cls, q0, v0, a0, j0, qb, vb, ab, jb, tb: float) -> Septic:
        """From (q0, v0, a0, j0) at t = 0 to (qb, vb, ab, jb) at t = tb (rad, rad/s, rad/s^2, rad/s^3, s)."""
        return cls(septic_coefficients(q0, v0, a0, j0, qb, vb, ab, jb, tb), tb)
