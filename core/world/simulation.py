"""The PyBullet world of one trial: the WAM with its bat, the ball, and the 1 kHz PD servo.

- DIRECT mode, 1 ms steps (optionally split into substeps), no default damping (PyBullet adds
  0.04 linear/angular damping to every body unless told otherwise).
- The arm is torque-controlled by the paper's PD law on (q_d, qd_d), saturated at the limits
  profile's torques.
- Drag and Magnus act on the ball as an external force every substep, from the same force law as
  the throw generator (ball.ForceModel.accel), so the simulated flight matches the truth flight.
  A throw's late break (ball.LateBreak, given to `reset`) adds to that force the mass times its
  acceleration averaged over the substep (aerodynamics.late_break_acceleration, the term `fly` integrates):
  zero before the onset, the whole acceleration after it, and the share after the onset in the one
  substep that straddles it (the exact impulse). World time is time since `reset`, i.e. since release.
- Armature (rotor inertia): PyBullet's bodies carry only the link inertias, so the simulator applies
  each rotor's reaction torque -I_a qdd* itself, with qdd* the acceleration of the rotor-loaded arm
  from Pinocchio's ABA at the current state and torque. PyBullet's rigid arm then accelerates exactly
  as the armature-loaded arm would, but for the ball's contact force (next bullet). `plant_armature_scale`
  scales the plant's rotor inertia against the planner's model: 1 is the same arm; anything else is a
  deliberate model-mismatch experiment (the paper keeps torque margins for such errors), 0 removes the
  rotors from the plant.
- Rotors in the impact (`_rotor_correction`): Bullet resolves the bat-ball impulse P_b on the link-only arm,
  whose inverse mass at the contact point, W = J M^-1 J^T, is 1.4-1.6x the rotor-loaded arm's along the
  normal (the reflected rotor inertia: off a held bat, the ball's exit normal speed came out 1-3 % low). In each
  (sub)step the bat pushes, the impulse is replaced by P* = (K_ball + W_rotor)^-1 (K_ball + W_link) P_b,
  which keeps Bullet's change of the contact velocity (its restitution and friction result), and the arm's
  and ball's velocities take the difference (resetJointState, resetBaseVelocity); the contact record holds
  P*'s normal impulse and the corrected states. Approximated: J, M and the ball's lever arm are the step's
  start's, the step's positions are Bullet's (integrated with the uncorrected velocities, not
  re-integrated: ~1e-4 rad, ~0.05 mm), and a sliding P* may leave Bullet's friction cone by a few per cent.
  No rotors (scale 0): no correction, and none outside the contact steps.
- Contact that matches its config. Bullet combines two bodies' restitution and friction by
  multiplying them, so the bat link gets 1.0 for both and the ball the configured bat-ball values
  (ball.restitution, sim.ball_friction): the product is the coefficient meant. Two solver settings make
  the restitution the configured one whatever the phase of the contact within a step: contacts are
  processed only once the bodies penetrate (contactProcessingThreshold 0; Bullet's speculative contacts
  at a positive distance shrink the rebound by distance / dt), and penetration is not pushed out by an
  error-reduction velocity (contactERP 0; it added up to +0.06 to the coefficient). Measured head-on at
  5-15 m/s: the configured value to 1e-4 (a test), against 0.33-0.37 for 0.6 x 0.6 before.
- Every substep with a positive normal force between bat and ball belongs to a contact episode
  (`contacts`): its normal impulse (force x step, rotor-corrected), force-weighted normal, and the states just
  before and just after. Contact points at a positive distance (within the contact margin, zero force) are no contact.
- Tunnelling guard: the ball has continuous collision detection (a swept sphere of its radius), and
  every step the simulator measures the ball's distance to the bat's axis segment: a ball centre
  that came closer than the bat's radius without any contact point is an error (it passed through).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .aerodynamics import air_force, air_force_with_break
from .ball import GRAVITY, ForceModel, LateBreak
from .ball_config import BallConfig
from .quiet_pybullet import pybullet as p
from .robot import URDF_PATH, Robot
from .robot_urdf import BAT_LINK
from .servo_law import minus_rotor_share, pd_law
from .sim_config import SimConfig


@dataclass
class ContactEpisode:
    """Consecutive physics steps in which the bat pushes on the ball (normal force > 0). Times are s since
    the world's reset; vectors world frame; `normal` is the force-weighted unit normal from bat to ball. In
    `before` and `after`, the ball's position and velocity are PyBullet's 3-tuples."""

    t_start: float  # start of the first step with force (the trial time of the tick whose step pushed)
    impulse: float = 0.0  # N s
    steps: int = 0
    normal_sum: np.ndarray = field(default_factory=lambda: np.zeros(3))  # N s, sum of force x dt x normal
    point_sum: np.ndarray = field(default_factory=lambda: np.zeros(3))  # N s m, sum of force x dt x point on bat
    before: tuple = ()  # (q, qd, ball position, ball velocity) at the start of the first step
    after: tuple = ()  # (q, qd, ball position, ball velocity) at the end of the last step
    open: bool = True

    @property
    def normal(self) -> np.ndarray:
        return self.normal_sum / np.linalg.norm(self.normal_sum)

    @property
    def point(self) -> np.ndarray:
        """m, world: the impulse-weighted contact point on the bat's surface."""
        return self.point_sum / self.impulse


@dataclass(frozen=True)
class WorldState:
    """A `BatWorld.save_state`: Bullet's saved state (its id in the world's client) and the world's own record."""

    bullet_id: int
    time: float  # s since reset
    steps: int
    contact_seen: bool
    contacts: list
    tau: np.ndarray  # N m, the torque of the last tick


@dataclass
class ArmState:
    """Measured joint state after a tick: q (rad), qd (rad/s), the torque applied (N m)."""

    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray


class BatWorld:
    """One PyBullet client with the robot, its bat and one ball. Call `close` (or use `with`)."""

    def __init__(self, robot: Robot, sim: SimConfig, ball: BallConfig, dt: float = 0.001):
        self.robot = robot
        self.sim = sim
        self.ball_config = ball
        self.forces = ForceModel.of(ball)
        f = self.forces  # air_force's constants: the force law's, the mass (kg) and gravity (m/s^2)
        self._air = (f.k_drag, f.k_lift, f.radius, f.lift_slope, f.lift_max, ball.mass, GRAVITY)
        self.dt = dt
        self.client = p.connect(p.DIRECT)
        c = self.client
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
        p.setTimeStep(dt / sim.substeps, physicsClientId=c)
        p.setPhysicsEngineParameter(numSubSteps=0, physicsClientId=c)
        self.body = p.loadURDF(str(URDF_PATH), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                               physicsClientId=c)
        self.joints = list(range(4))
        self.bat_link = next(j for j in range(p.getNumJoints(self.body, physicsClientId=c))
                             if p.getJointInfo(self.body, j, physicsClientId=c)[12].decode() == BAT_LINK)
        for link in (-1, *range(p.getNumJoints(self.body, physicsClientId=c))):
            p.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        # Bullet multiplies the bodies' coefficients: the bat's are 1, so the ball's are the bat-ball ones.
        p.changeDynamics(self.body, self.bat_link, restitution=1.0, lateralFriction=1.0, contactProcessingThreshold=0.0,
                         physicsClientId=c)
        p.setPhysicsEngineParameter(contactERP=0.0, physicsClientId=c)
        # Torque control: switch off the default velocity motors.
        p.setJointMotorControlArray(self.body, self.joints, p.VELOCITY_CONTROL, forces=[0.0] * 4,
                                    physicsClientId=c)
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=ball.radius, physicsClientId=c)
        visual = p.createVisualShape(p.GEOM_SPHERE, radius=ball.radius, rgbaColor=[1, 1, 1, 1],
                                     physicsClientId=c)
        self.ball = p.createMultiBody(ball.mass, shape, visual, [3.0, 0.0, 0.0], physicsClientId=c)
        p.changeDynamics(self.ball, -1, linearDamping=0.0, angularDamping=0.0, restitution=ball.restitution,
                         lateralFriction=sim.ball_friction, ccdSweptSphereRadius=ball.radius * 0.9,
                         contactProcessingThreshold=0.0, physicsClientId=c)
        self._substeps, self._gravity_compensation = sim.substeps, sim.gravity_compensation  # (read every tick)
        self.kp = np.asarray(sim.kp, float)
        self.kd = np.asarray(sim.kd, float)
        self.tau_max = np.asarray(robot.limits.torque_max, float)
        self._tau_min = -self.tau_max
        self.armature = robot.model.armature * sim.plant_armature_scale
        self._model = robot.model.copy()  # the plant's rotor inertia, for the ABA of the reaction torque
        self._model.armature = self.armature.copy()
        self._data = self._model.createData()
        self._has_armature = bool(self.armature.any())
        self._no_gravity, self._applied = np.zeros(4), np.zeros(4)
        self._near_sq = (robot.reach + ball.radius + robot.bat_radius + 0.2) ** 2  # m², see ball_near_arm
        self.reset(np.zeros(4), [3.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def __enter__(self) -> BatWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- state ----------------------------------------------------------------------------------
    def reset(self, q: np.ndarray, ball_p: np.ndarray, ball_v: np.ndarray, spin: np.ndarray,
              late_break: LateBreak | None = None) -> None:
        """Arm at rest at q; ball at ball_p (m) with velocity ball_v (m/s) and spin (rad/s), released now (time 0),
        with the throw's `late_break` (None: the throw has none)."""
        c = self.client
        for j in self.joints:
            p.resetJointState(self.body, j, float(q[j]), 0.0, physicsClientId=c)
        p.resetBasePositionAndOrientation(self.ball, list(map(float, ball_p)), [0, 0, 0, 1], physicsClientId=c)
        p.resetBaseVelocity(self.ball, list(map(float, ball_v)), list(map(float, spin)), physicsClientId=c)
        self._spin = tuple(map(float, spin))  # rad/s, constant: Magnus needs it every substep
        self._break = None  # (onset s, bx, by, bz m/s²) of an active late break
        if late_break is not None and late_break.active:
            self._break = (float(late_break.onset), *map(float, late_break.accel))
        self.contact_seen = False  # any bat-ball contact point reported (for the tunnelling guard)
        self.contacts: list[ContactEpisode] = []
        self.time = 0.0  # s since reset, at the end of the last step
        self._steps = 0
        self.tau = np.zeros(4)
        self._read_state()

    def save_state(self) -> WorldState:
        """The whole world now (Bullet's bodies, contact cache included, and this object's clock and contact
        record), for `restore_state` in this world; free it with `drop_state`."""
        return WorldState(p.saveState(physicsClientId=self.client), self.time, self._steps, self.contact_seen,
                          copy.deepcopy(self.contacts), self.tau.copy())

    def restore_state(self, state: WorldState) -> None:
        """Back to a `save_state` of this world: the next ticks are the ones that followed it, bit for bit."""
        p.restoreState(state.bullet_id, physicsClientId=self.client)
        self.time, self._steps, self.contact_seen = state.time, state.steps, state.contact_seen
        self.contacts, self.tau = copy.deepcopy(state.contacts), state.tau.copy()
        self._read_state()

    def drop_state(self, state: WorldState) -> None:
        """Free a `save_state` (Bullet keeps it in memory until then)."""
        if self.client is not None and p.isConnected(self.client):
            p.removeState(state.bullet_id, physicsClientId=self.client)

    def _read_state(self) -> None:
        """Read the arm's and the ball's state from PyBullet once per (sub)step; the accessors return it."""
        c = self.client
        s1, s2, s3, s4 = p.getJointStates(self.body, self.joints, physicsClientId=c)  # (the WAM's four joints)
        self.q = np.array((s1[0], s2[0], s3[0], s4[0]))  # (unrolled: a comprehension per tick costs more)
        self.qd = np.array((s1[1], s2[1], s3[1], s4[1]))
        self._ball_pos, _ = p.getBasePositionAndOrientation(self.ball, physicsClientId=c)
        self._ball_vel, self._ball_angular = p.getBaseVelocity(self.ball, physicsClientId=c)
        self._ball = None  # (ball_state's arrays, built on request)

    def arm_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions (rad) and velocities (rad/s) now (copies)."""
        return self.q.copy(), self.qd.copy()

    def ball_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ball position (m), velocity (m/s), angular velocity (rad/s) now (not to be modified)."""
        if self._ball is None:
            self._ball = (np.array(self._ball_pos), np.array(self._ball_vel), np.array(self._ball_angular))
        return self._ball

    def ball_position(self) -> tuple[float, float, float]:
        """Ball position (m) now, as PyBullet gives it (plain floats: the 1 kHz loop's, without building arrays)."""
        return self._ball_pos

    def ball_near_arm(self) -> bool:
        """The ball is within the arm's reach (plus a margin far above one step's travel): only then can it
        touch the bat, so contacts and bat distances are looked for only then."""
        x, y, z = self._ball_pos
        return x * x + y * y + z * z < self._near_sq

    # ---- one control tick ---------------------------------------------------------------------
    def pd_torque(self, q, qd, q_d, qd_d) -> np.ndarray:
        """The paper's PD law, saturated at the torque limits (N m; a new array: the caller keeps it)."""
        gravity = (pin.computeGeneralizedGravity(self._model, self._data, q) if self._gravity_compensation
                   else self._no_gravity)
        tau = np.empty(4)
        pd_law(q, qd, q_d, qd_d, self.kp, self.kd, gravity, self._tau_min, self.tau_max, tau)
        return tau

    def servo(self, q_d: np.ndarray, qd_d: np.ndarray) -> np.ndarray:
        """The controller's part of a tick: the PD torque (N m) toward (q_d, qd_d) from the state measured
        at the end of the last tick. `advance` then applies it."""
        self._q_d, self._qd_d = q_d, qd_d
        self.tau = self.pd_torque(self.q, self.qd, q_d, qd_d)
        return self.tau

    def advance(self) -> ArmState:
        """The physics of one 1 ms tick under the torque `servo` set (with substeps, the PD law runs again
        at every substep); returns the state after it."""
        c = self.client
        for sub in range(self._substeps):
            if sub:
                self.tau = self.pd_torque(self.q, self.qd, self._q_d, self._qd_d)
            applied = self.tau
            if self._has_armature:  # less what the rotors absorb, I_a qdd*
                minus_rotor_share(self.tau, self.armature, pin.aba(self._model, self._data, self.q, self.qd, self.tau),
                                  self._applied)
                applied = self._applied
            p.setJointMotorControlArray(self.body, self.joints, p.TORQUE_CONTROL, forces=applied.tolist(),
                                        physicsClientId=c)
            self._apply_air_forces()
            near = self.ball_near_arm()
            before = (self.q, self.qd, self._ball_pos, self._ball_vel) if near else None
            step_start = self.time
            p.stepSimulation(physicsClientId=c)
            self._steps += 1
            self.time = self._steps * self.dt / self._substeps
            self._read_state()
            if near:
                self._record_contact(before, step_start)
        return ArmState(self.q, self.qd, self.tau)

    def _record_contact(self, before: tuple, step_start: float) -> None:
        """Add this step's bat-ball normal force to the open contact episode (or open one, or close it)."""
        points = p.getContactPoints(self.body, self.ball, self.bat_link, -1, physicsClientId=self.client)
        if not points and not self.contacts:  # (most steps near the arm: no contact yet, nothing to record)
            return
        self.contact_seen |= bool(points)
        dt = self.dt / self._substeps
        force = sum(pt[9] for pt in points)  # N, normal forces applied during the step
        episode = self.contacts[-1] if self.contacts and self.contacts[-1].open else None
        if force <= 0.0:
            if episode is not None:
                episode.open = False
            return
        if episode is None:
            episode = ContactEpisode(step_start, before=before)
            self.contacts.append(episode)
        scale = self._rotor_correction(points, before, force * dt) if self._has_armature else 1.0
        for pt in points:  # contactNormalOnB points from the ball (B) toward the bat (A); positionOnA is on the bat
            episode.normal_sum -= scale * pt[9] * dt * np.asarray(pt[7])
            episode.point_sum += scale * pt[9] * dt * np.asarray(pt[5])
        episode.impulse += scale * force * dt
        episode.steps += 1
        episode.after = (self.q, self.qd, self._ball_pos, self._ball_vel)

    def _rotor_correction(self, points: list, before: tuple, impulse: float) -> float:
        """The rotors' share of this step's contact impulse (module docstring): Bullet resolved it on the link-only arm;
        the impulse P* that gives the same change of the contact velocity on the rotor-loaded arm replaces Bullet's P_b
        in the arm's and the ball's velocities (positions stay Bullet's). `impulse` (N s) is Bullet's normal impulse;
        returns P*'s normal component over it, the factor on the step's contact record."""
        dt = self.dt / self._substeps
        p_b, on_bat, on_ball = np.zeros(3), np.zeros(3), np.zeros(3)
        for pt in points:  # the force on the bat (A): normal along contactNormalOnB, friction along its directions
            p_b += dt * (pt[9] * np.asarray(pt[7]) + pt[10] * np.asarray(pt[11]) + pt[12] * np.asarray(pt[13]))
            on_bat += pt[9] * dt * np.asarray(pt[5])
            on_ball += pt[9] * dt * np.asarray(pt[6])
        q0, normal = before[0], -sum(pt[9] * np.asarray(pt[7]) for pt in points)
        normal /= np.linalg.norm(normal)  # bat -> ball, force-weighted
        # the bat point's Jacobian (its velocity per unit joint rate) and the mass matrices, at the step's start
        jac = np.column_stack([self.robot.bat_point_velocity(q0, e, on_bat / impulse) for e in np.eye(4)])
        m_link = self.robot.mass_matrix(q0, armature=False)
        m_rotor = m_link + np.diag(self.armature)
        w_link, w_rotor = (jac @ np.linalg.solve(m, jac.T) for m in (m_link, m_rotor))
        mass, radius = self.ball_config.mass, self.ball_config.radius
        inertia = 0.4 * mass * radius * radius  # Bullet's solid sphere
        r = on_ball / impulse - np.asarray(before[2])  # ball centre -> contact point, ~ -radius n
        k_ball = np.eye(3) / mass + pin.skew(r).T @ pin.skew(r) / inertia
        p_star = np.linalg.solve(k_ball + w_rotor, (k_ball + w_link) @ p_b)
        extra = p_star - p_b
        dqd = np.linalg.solve(m_rotor, jac.T @ p_star) - np.linalg.solve(m_link, jac.T @ p_b)
        c = self.client
        for j in self.joints:
            p.resetJointState(self.body, j, float(self.q[j]), float(self.qd[j] + dqd[j]), physicsClientId=c)
        v = np.asarray(self._ball_vel) - extra / mass
        w = np.asarray(self._ball_angular) - np.cross(r, extra) / inertia
        p.resetBaseVelocity(self.ball, v.tolist(), w.tolist(), physicsClientId=c)
        self._read_state()
        return float(-p_star @ normal) / impulse

    def step(self, q_d: np.ndarray, qd_d: np.ndarray) -> ArmState:
        """Advance one 1 ms tick under PD control toward (q_d, qd_d): `servo`, then `advance`."""
        self.servo(q_d, qd_d)
        return self.advance()

    def _apply_air_forces(self) -> None:
        """Drag and Magnus, and a late break, on the ball (its state as read at the end of the last substep)."""
        # the force law's acceleration (ForceModel.accel, compiled) times the mass, less gravity, which PyBullet applies
        if self._break is None:
            force = air_force(*self._air, *self._ball_vel, *self._spin)
        else:  # with the late break's mean acceleration over this substep (it starts at self.time)
            t0 = self.time
            force = air_force_with_break(*self._air, *self._ball_vel, *self._spin, *self._break, t0,
                                         (self._steps + 1) * self.dt / self._substeps)
        p.applyExternalForce(self.ball, -1, force, self._ball_pos, p.WORLD_FRAME, physicsClientId=self.client)

    def bat_distance(self, ball_p: np.ndarray) -> tuple[float, float]:
        """Ball centre to the bat's axis segment (m) and the position along it (0 flange, 1 tip)."""
        return _distance_to_axis(ball_p, *self._bat_axis())

    def passed_through(self, ball_p: np.ndarray, distance: float | None = None) -> bool:
        """The ball's centre inside the bat with no contact ever registered: tunnelling, an error.
        `distance` (m, ball centre to the bat axis) saves recomputing it when the caller has it."""
        if distance is None:
            distance = self.bat_distance(ball_p)[0]
        return not self.contact_seen and distance < self.robot.bat_radius

    def render(self) -> np.ndarray:
        """The scene now as an RGB image (TinyRenderer, no display needed)."""
        return render_view(self.client)

    def bat_contact(self) -> list:
        """PyBullet's contact points between the bat link and the ball now."""
        return p.getContactPoints(self.body, self.ball, self.bat_link, -1, physicsClientId=self.client)

    def bat_segment(self) -> tuple[np.ndarray, np.ndarray]:
        """World end points of the bat's axis (m), from PyBullet's link frame."""
        origin, axis = self._bat_axis()
        return np.array(origin), np.array(origin) + np.array(axis)

    def _bat_axis(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The bat's axis as the link origin (m) and the vector to the tip (m) in plain floats (it runs
        every tick the ball is near): the bat length along the link's z axis, the third column of the
        rotation of its quaternion."""
        state = p.getLinkState(self.body, self.bat_link, computeForwardKinematics=True, physicsClientId=self.client)
        (x, y, z, w), length = state[5], self.robot.bat_length
        return state[4], (2.0 * (x * z + w * y) * length, 2.0 * (y * z - w * x) * length,
                          (1.0 - 2.0 * (x * x + y * y)) * length)


def render_view(client: int, width: int = 320, height: int = 240) -> np.ndarray:
    """An RGB picture (height, width, 3) of the scene from the pitcher's side and the robot's right,
    by TinyRenderer (no display needed)."""
    view = p.computeViewMatrix(cameraEyePosition=[1.9, -2.4, 0.7], cameraTargetPosition=[0.3, -0.7, -0.15],
                               cameraUpVector=[0, 0, 1], physicsClientId=client)
    proj = p.computeProjectionMatrixFOV(fov=45, aspect=width / height, nearVal=0.05, farVal=10.0,
                                        physicsClientId=client)
    _, _, rgba, _, _ = p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER,
                                        physicsClientId=client)
    return np.asarray(rgba, np.uint8).reshape(height, width, 4)[:, :, :3].copy()


def segment_distance(point, a, b) -> tuple[float, float]:
    """Distance (m) from point to segment ab (3-sequences, m), and the parameter s in [0, 1] of the nearest
    point."""
    return _distance_to_axis(point, a, (float(b[0]) - float(a[0]), float(b[1]) - float(a[1]),
                                        float(b[2]) - float(a[2])))


def _distance_to_axis(point, origin, axis) -> tuple[float, float]:
    """`segment_distance` to the segment origin + s axis, s in [0, 1], in plain floats (a numpy call per
    3-vector costs more than the arithmetic)."""
    (ox, oy, oz), (ux, uy, uz) = map(float, origin), axis
    px, py, pz = float(point[0]) - ox, float(point[1]) - oy, float(point[2]) - oz
    s = min(max((px * ux + py * uy + pz * uz) / (ux * ux + uy * uy + uz * uz), 0.0), 1.0)
    dx, dy, dz = px - s * ux, py - s * uy, pz - s * uz
    return math.sqrt(dx * dx + dy * dy + dz * dz), s
