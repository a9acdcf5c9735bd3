"""Computed-torque control of the Kapvik arm (report sec. 7), from noisy encoder readings.

Pure Python (no rclpy). One tick, at the control rate:

    q_hat, qd_hat = estimator(reading)                       (estimator.py)
    tau' = qdd_d + Kv (qd_d - qd_hat) + Kp (q_d - q_hat)     (report eq. 21)
    tau  = M(q_hat) (tau' - d_hat) + C(q_hat, qd_hat) qd_hat + G(q_hat) + F   (eq. 19-20)

with Kp = 100, Kv = 20 (critically damped), one Newton-Euler pass for M u + C qd + G
(ArmDynamics' kernel, Pinocchio's rnea with the rotor inertia G^2 Jm), saturation at
tau_m G, and:

- d_hat, the estimator's disturbance (the acceleration the model misses: friction, gravity
  and inertia errors), cancelled; one value is remembered per direction of motion, since
  the friction error depends on it;
- friction compensation F at the sign of the *reference* velocity qd_d, smoothed as
  ArmDynamics.friction_torque does (level * tanh(qd_d / v_s)): the reference is
  noise-free, so the compensation cannot chatter, and it is 0 when the reference rests;
- at rest the plant's static friction holds a joint while |tau - G| is below the Coulomb
  level, which is a brake: no friction compensation there, except the part an error the
  estimate is sure of needs to break away toward the goal (the hold assist). The
  controller tells the estimator which joints friction holds (STUCK: qd = 0, the readings
  averaged), which ones may slide (HELD) and which ones move (MOVING), so the estimate is
  precise at rest and never winds a disturbance up against stiction.

docs/control.md has the design, its tuning and the measured numbers.

Typical use::

    estimator = JointStateEstimator(robot.dof, 1 / robot.control.rate,
                                    robot.encoder_noise_stddev)
    controller = ComputedTorqueController(robot, ArmDynamics(robot), kp=100, kv=20,
                                          estimator=estimator)
    output = controller.step(reading, trajectory.sample(t))   # or reference=None: hold
    plant.set_command(output.torque)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from kapvik_controller.estimator import JointMode, JointStateEstimator
from kapvik_controller.reference import Reference
from kapvik_description.model import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int_]

# rad/s: friction compensation reaches 99 % of the Coulomb level at 2.65 v_s of reference
# speed, i.e. 22 ms after a joint starts at the scenarios' 3.6e-3 rad/s^2.
DEFAULT_FRICTION_SMOOTHING_VELOCITY = 3e-5
DEFAULT_HOLD_FRICTION_FRACTION = 1.0
DEFAULT_HOLD_DEADBAND = math.radians(0.003)
STICK_MARGIN = 0.8      # a joint counts as stuck while its drive is within 80 % of friction
MIN_HELD_TICKS = 10     # a joint held (possibly sliding) rests this long before it is stuck
FRICTION_UNCERTAINTY = 0.1   # the plant's friction is the model's within 10 %
MASS_UNCERTAINTY = 0.1       # and its gravity load within 10 % (the robustness runs)
GRAVITY_REFRESH_TICKS = 10


@dataclass(frozen=True)
class ControlOutput:
    """One control tick. Arrays have shape (dof,); angles in rad."""

    torque: FloatArray            # N m, the command (saturated at robot.torque_limits)
    tau_prime: FloatArray         # rad/s^2, servo acceleration qdd_d + Kv e_dot + Kp e
    q_hat: FloatArray             # rad, estimated position
    qd_hat: FloatArray            # rad/s, estimated velocity
    position_error: FloatArray    # rad, q_d - q_hat
    velocity_error: FloatArray    # rad/s, qd_d - qd_hat
    saturated: BoolArray          # the torque was clipped at the limit
    stale: bool                   # no reading this tick: the estimate is a prediction
    reference: Reference          # what was tracked (the hold point when none was given)
    modes: IntArray               # JointMode the estimator assumes over the next period


class ComputedTorqueController:
    """The control law of report sec. 7 with a model-based estimator.

    robot: the description (torque limits, joint count).
    dynamics: the controller's model of the arm (its mass_scale may differ from the
        plant's); friction levels come from it.
    kp, kv: gains, 1/s^2 and 1/s, scalars or one per joint.
    estimator: the JointStateEstimator; its dt is the control period.
    friction_compensation: add F(qd_d) (smoothed) to the torque of moving joints.
    disturbance_compensation: cancel the estimated disturbance d_hat.
    friction_smoothing_velocity: rad/s, v_s of the smoothed friction (> 0).
    hold_friction_fraction: at rest, the part of the friction level added toward the goal
        once the error is significant (0: no assist).
    hold_deadband: rad, errors at rest below this (or below 2 sigma of the estimate) get
        no assist; the assist is full one deadband further.

    The per-joint arithmetic runs on Python floats: with 4 joints that is several times
    cheaper than numpy calls on arrays of 4, and a tick has to fit in a few microseconds.
    """

    def __init__(self, robot: RobotDescription, dynamics: ArmDynamics, *,
                 kp: float | npt.ArrayLike, kv: float | npt.ArrayLike,
                 estimator: JointStateEstimator, friction_compensation: bool = True,
                 disturbance_compensation: bool = True,
                 friction_smoothing_velocity: float = DEFAULT_FRICTION_SMOOTHING_VELOCITY,
                 hold_friction_fraction: float = DEFAULT_HOLD_FRICTION_FRACTION,
                 hold_deadband: float = DEFAULT_HOLD_DEADBAND) -> None:
        dof = robot.dof
        if dynamics.dof != dof or estimator.dof != dof:
            raise ValueError(f'the robot has {dof} joints, the dynamics {dynamics.dof}, the '
                             f'estimator {estimator.dof}')
        for name, value, low, high in (
                ('friction_smoothing_velocity', friction_smoothing_velocity, 0.0, math.inf),
                ('hold_friction_fraction', hold_friction_fraction, 0.0, 1.0),
                ('hold_deadband', hold_deadband, 0.0, math.inf)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or not low <= value <= high \
                    or (name != 'hold_friction_fraction' and value <= 0.0):
                raise ValueError(f'{name} must be finite and in '
                                 f'{"(" if name != "hold_friction_fraction" else "["}{low}, '
                                 f'{high}], got {value!r}')
        self.robot = robot
        self.dynamics = dynamics
        self.estimator = estimator
        self.dof = dof
        self.dt = estimator.dt
        self.set_gains(kp, kv)
        self.friction_compensation = bool(friction_compensation)
        self.disturbance_compensation = bool(disturbance_compensation)
        self.friction_smoothing_velocity = float(friction_smoothing_velocity)
        self.hold_friction_fraction = float(hold_friction_fraction)
        self.hold_deadband = float(hold_deadband)
        self._kernel = dynamics.kernel
        self._limits = robot.torque_limits.tolist()
        self._positive = dynamics.friction_positive.tolist()   # N m, friction while qd > 0
        self._negative = dynamics.friction_negative.tolist()   # N m (< 0), while qd < 0
        # What the estimator assumes over the period after a tick, decided at the tick.
        self._expected = [0.0] * dof
        self._modes = [int(JointMode.STUCK)] * dof
        self._held_ticks = [0] * dof
        self._sliding = [False] * dof                # at rest in the reference, still sliding
        self._direction = [0] * dof                  # of the motion now (0: at rest)
        self._memory = ([0.0] * dof, [0.0] * dof)    # d learned moving +, moving -
        self._learned = ([False] * dof, [False] * dof)   # whether it was
        self._gravity: list[float] | None = None       # G(q_hat) for the slacks
        self._gravity_age = 0
        self._hold_target: list[float] | None = None
        self._zeros = np.zeros(dof)
        self._zeros.flags.writeable = False
        self.ticks = 0
        self.saturation_count = 0     # ticks with at least one joint clipped

    # -- configuration -------------------------------------------------------------------
    @property
    def kp(self) -> FloatArray:
        return np.array(self._kp)

    @property
    def kv(self) -> FloatArray:
        return np.array(self._kv)

    def set_gains(self, kp: float | npt.ArrayLike, kv: float | npt.ArrayLike) -> None:
        """Kp (1/s^2) and Kv (1/s): scalars or one per joint, finite and >= 0."""
        gains = []
        for name, value in (('kp', kp), ('kv', kv)):
            try:
                gain = np.broadcast_to(np.asarray(value, dtype=float), (self.dof,))
            except ValueError:
                raise ValueError(f'{name} must be a number or {self.dof} numbers, '
                                 f'got {value!r}') from None
            if not np.all(np.isfinite(gain)) or np.any(gain < 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {gain.tolist()}')
            gains.append(gain.tolist())
        self._kp, self._kv = gains

    @property
    def hold_target(self) -> FloatArray | None:
        """rad, where the arm holds when step() gets no reference (None before a reading)."""
        return None if self._hold_target is None else np.array(self._hold_target)

    def reset(self, measured_positions: npt.ArrayLike) -> None:
        """Start over from a reading (rad): estimator, hold target, modes, memories.

        The arm is assumed at rest: held by friction, its position is the average of the
        readings, and no single noisy reading kicks it.
        """
        reading = self._reading(measured_positions)
        self.estimator.reset(reading)
        self._hold_target = reading.tolist()
        self._expected = [0.0] * self.dof
        self._modes = [int(JointMode.STUCK)] * self.dof
        self._held_ticks = [0] * self.dof
        self._sliding = [False] * self.dof
        self._direction = [0] * self.dof
        self._memory = ([0.0] * self.dof, [0.0] * self.dof)
        self._learned = ([False] * self.dof, [False] * self.dof)
        self._gravity = None

    # -- the tick ------------------------------------------------------------------------
    def step(self, measured_positions: npt.ArrayLike | None, reference: Reference | None
             ) -> ControlOutput:
        """One tick: the torque for the coming period from this tick's reading.

        measured_positions: rad, the encoder reading, or None when it was lost (the
            estimate is predicted; output.stale is true).
        reference: the desired state now; None holds: the arm stays where it came to rest
            (the average of the readings while friction holds it, frozen while it moves).
        Raises ValueError for a malformed reading or reference.
        """
        estimator = self.estimator
        if not estimator.initialized:
            if measured_positions is None:
                raise ValueError('no reading yet: the controller cannot start without one')
            self.reset(measured_positions)
        else:
            reading = None if measured_positions is None else self._reading(measured_positions)
            estimator.update(reading, self._expected, self._modes)
        q_hat, qd_hat, d_hat = estimator.state_lists()
        if reference is None:
            reference = self._hold_reference(q_hat)
        dof = self.dof
        shape = (dof,)
        if reference.positions.shape != shape or reference.velocities.shape != shape \
                or reference.accelerations.shape != shape:
            raise ValueError(f'reference must have {dof} joints, got positions of shape '
                             f'{reference.positions.shape}')
        q_d = reference.positions.tolist()
        qd_d = reference.velocities.tolist()
        qdd_d = reference.accelerations.tolist()

        # report eq. 21: the servo acceleration; a joint moves while its reference does,
        # the way qd_d (or, at the start of a segment, qdd_d) points
        kp, kv = self._kp, self._kv
        position_error = [0.0] * dof
        velocity_error = [0.0] * dof
        tau_prime = [0.0] * dof
        direction = [0] * dof
        for j in range(dof):
            position_error[j] = error = q_d[j] - q_hat[j]
            velocity_error[j] = rate_error = qd_d[j] - qd_hat[j]
            tau_prime[j] = qdd_d[j] + kv[j] * rate_error + kp[j] * error
            velocity, acceleration = qd_d[j], qdd_d[j]
            direction[j] = (velocity > 0.0) - (velocity < 0.0) if velocity != 0.0 \
                else (acceleration > 0.0) - (acceleration < 0.0)
        if direction != self._direction:
            d_hat = self._recall_disturbance(direction, d_hat)
        if self.disturbance_compensation:
            commanded = [tau_prime[j] - d_hat[j] for j in range(dof)]
        else:
            commanded = tau_prime
        # M u + C qd + G in one Newton-Euler pass (the kernel: the inputs are valid here)
        torque = self._kernel.inverse_dynamics(estimator.positions, estimator.velocities,
                                               np.array(commanded)).tolist()
        friction = self._friction(qd_d, direction, position_error)
        command = [0.0] * dof
        saturated = [False] * dof
        limits = self._limits
        for j in range(dof):
            torque[j] = wanted = torque[j] + friction[j]
            command[j] = clipped = min(max(wanted, -limits[j]), limits[j])
            saturated[j] = clipped != wanted
        if True in saturated:
            self.saturation_count += 1
        self._plan_next_period(qd_hat, d_hat, commanded, friction, command, torque, direction)
        self.ticks += 1
        # one block for the vectors of the record: a single array allocation per tick
        block = np.array((command, tau_prime, q_hat, qd_hat, position_error, velocity_error))
        block.flags.writeable = False
        return ControlOutput(
            torque=block[0], tau_prime=block[1], q_hat=block[2], qd_hat=block[3],
            position_error=block[4], velocity_error=block[5], saturated=np.array(saturated),
            stale=estimator.stale, reference=reference, modes=np.array(self._modes))

    # -- internals -----------------------------------------------------------------------
    def _reading(self, values: npt.ArrayLike) -> FloatArray:
        reading = np.asarray(values, dtype=float)
        if reading.shape != (self.dof,):
            raise ValueError(f'a reading must have {self.dof} positions, got shape '
                             f'{reading.shape}')
        if not math.isfinite(sum(reading.tolist())) and not np.isfinite(reading).all():
            raise ValueError(f'a reading must be finite, got {reading.tolist()}')
        return reading

    def _hold_reference(self, q_hat: list[float]) -> Reference:
        """Hold where the arm rests: follow the estimate of joints friction holds."""
        target = self._hold_target
        assert target is not None
        for joint, mode in enumerate(self._modes):
            if mode == JointMode.STUCK:
                target[joint] = q_hat[joint]
        positions = np.array(target)
        positions.flags.writeable = False
        return Reference(positions, self._zeros, self._zeros, tracking=False)

    def _recall_disturbance(self, direction: list[int], d_hat: list[float]) -> list[float]:
        """One disturbance per direction of motion: Coulomb friction, and so the error of
        its model, depends on the direction. A joint that starts moving (or reverses)
        starts from what it learned the last time it moved that way; at rest it keeps the
        value of its last motion (its gravity error holds at rest too)."""
        d_hat = list(d_hat)
        for joint in range(self.dof):
            old, new = self._direction[joint], direction[joint]
            if old == new:
                continue
            if old != 0:
                self._memory[old < 0][joint] = d_hat[joint]
                self._learned[old < 0][joint] = True
            if new != 0:
                d_hat[joint] = self._memory[new < 0][joint]
                self.estimator.set_disturbance(joint, d_hat[joint])
        self._direction = direction
        return d_hat

    def _friction(self, qd_d: list[float], direction: list[int],
                  position_error: list[float]) -> list[float]:
        """Friction compensation per joint, N m.

        Moving: the level of the reference's direction times tanh(qd_d / v_s), the same
        smoothing as ArmDynamics.friction_torque (tests check they agree); 0 at rest.
        At rest: a part of the level toward the goal, only for an error the estimate is
        sure of (beyond max(deadband, 2 sigma)), ramped over one deadband: the static
        friction a resting joint needs to break away, and only the part the error needs.
        """
        dof = self.dof
        friction = [0.0] * dof
        if self.friction_compensation:
            smoothing = self.friction_smoothing_velocity
            for j in range(dof):
                if qd_d[j] != 0.0:
                    level = self._positive[j] if qd_d[j] >= 0.0 else -self._negative[j]
                    friction[j] = level * math.tanh(qd_d[j] / smoothing)
        if self.friction_compensation and self.hold_friction_fraction > 0.0 \
                and not all(direction):
            deadband = self.hold_deadband
            sigma = self.estimator.position_stddev_values()
            for j in range(dof):
                if direction[j]:
                    continue
                error = position_error[j]
                threshold = max(deadband, 2.0 * sigma[j])
                ramp = min(max((abs(error) - threshold) / deadband, 0.0), 1.0)
                if ramp > 0.0:
                    level = self._positive[j] if error > 0.0 else self._negative[j]
                    friction[j] += self.hold_friction_fraction * level * ramp * ramp * (
                        3.0 - 2.0 * ramp)
        return friction

    def _slack(self, joint: int, level: float) -> float:
        """N m: how far the plant's breakaway may lie from the model's in a direction the
        joint has not moved yet (friction and gravity load each off by their uncertainty).
        G(q_hat) is refreshed every GRAVITY_REFRESH_TICKS: it changes by well under 1 %
        in that time, and the slack is a 10 % bound."""
        if self._gravity is None or self._gravity_age >= GRAVITY_REFRESH_TICKS:
            self._gravity = self._kernel.gravity_torque(self.estimator.positions).tolist()
            self._gravity_age = 0
        return FRICTION_UNCERTAINTY * level + MASS_UNCERTAINTY * abs(self._gravity[joint])

    def _plan_next_period(self, qd_hat: list[float], d_hat: list[float],
                          acceleration: list[float], friction: list[float],
                          command: list[float], torque: list[float],
                          direction: list[int]) -> None:
        """What the model expects over the coming period, per joint, for the estimator.

        A moving joint accelerates by u (plus what saturation took away). A joint whose
        reference is at rest either slides (it has just been moving) against kinetic
        friction until its velocity would change sign, or rests: no acceleration. A resting
        joint is STUCK while its drive (the torque beyond the model's gravity and Coriolis
        terms, with the disturbance) stays within STICK_MARGIN of the friction band (the
        plant's friction may be lower than the model's), the estimator does not see it
        slip, and it has been stuck, or held for MIN_HELD_TICKS; else it is HELD, watched
        by the full filter.
        """
        dof = self.dof
        expected = list(acceleration)
        modes = self._modes
        sliding = self._sliding
        clipped = any(command[j] != torque[j] for j in range(dof))
        if all(direction) and not clipped:
            self._expected = expected
            self._modes = [int(JointMode.MOVING)] * dof
            self._held_ticks = [0] * dof
            self._sliding = [True] * dof
            return
        inertia = self._kernel.mass_matrix(self.estimator.positions).diagonal().tolist()
        self._gravity_age += 1
        slipping = self.estimator.slipping
        new_modes = [int(JointMode.MOVING)] * dof
        dt = self.dt
        for j in range(dof):
            expected[j] += (command[j] - torque[j]) / inertia[j]
            if direction[j]:
                self._held_ticks[j] = 0
                sliding[j] = True     # when its reference stops, it still has to stop
                continue
            positive, negative = self._positive[j], self._negative[j]
            # The drive in each direction: the torque beyond the model's G + C qd, plus
            # what the model misses when the joint moves that way (M d_s). With d_s learned
            # moving that way, "drive_s beyond the friction level" is exactly the plant's
            # breakaway condition, gravity and friction errors included. A direction not
            # learned yet gets d = 0 and an uncertain level: friction and the gravity load
            # may each be off by their uncertainty, so the joint is trusted to stick only
            # well inside, and predicted to break away only well beyond.
            base = inertia[j] * expected[j] + friction[j]
            if self._learned[0][j]:
                drive_up, slack_up = base + inertia[j] * self._memory[0][j], 0.0
            else:
                drive_up, slack_up = base, self._slack(j, positive)
            if self._learned[1][j]:
                drive_down, slack_down = base + inertia[j] * self._memory[1][j], 0.0
            else:
                drive_down, slack_down = base, self._slack(j, -negative)
            rate = qd_hat[j] if modes[j] != JointMode.STUCK else 0.0
            if sliding[j] and rate != 0.0:
                # kinetic friction against the velocity, until the joint stops
                slide = (drive_up - positive if rate > 0.0 else drive_down - negative) \
                    / inertia[j]
                if rate * (rate + slide * dt) <= 0.0:
                    sliding[j] = False
                    slide = -rate / dt
            else:
                # resting: what surely exceeds static friction accelerates it
                sliding[j] = False
                slide = (max(drive_up - positive - slack_up, 0.0)
                         + min(drive_down - negative + slack_down, 0.0)) / inertia[j]
            held = modes[j] == JointMode.HELD
            self._held_ticks[j] = self._held_ticks[j] + 1 if held else 0
            settled = modes[j] == JointMode.STUCK or self._held_ticks[j] >= MIN_HELD_TICKS
            if not sliding[j] and settled and not slipping[j] and \
                    drive_up <= STICK_MARGIN * (positive - slack_up) and \
                    drive_down >= STICK_MARGIN * (negative + slack_down):
                new_modes[j] = int(JointMode.STUCK)
                expected[j] = 0.0
                continue
            new_modes[j] = int(JointMode.HELD)
            expected[j] = slide - d_hat[j]   # the estimator adds d_hat for a held joint
        self._expected = expected
        self._modes = new_modes
