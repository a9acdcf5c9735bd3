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

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_controller.estimator import JointMode, JointStateEstimator
from kapvik_controller.reference import Reference
from kapvik_description.arrays import all_finite, read_only_array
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
# plain ints: comparing with them is cheaper than with the enum members, per joint and tick
_MOVING, _HELD, _STUCK = int(JointMode.MOVING), int(JointMode.HELD), int(JointMode.STUCK)


@dataclass(frozen=True)
class ControlOutput:
    """One control tick. Arrays have shape (dof,) and are read-only (saturated and modes
    are shared by the ticks with the same pattern); angles in rad."""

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
        self._slack_table: tuple[list[float], list[float]] | None = None   # see _slacks
        self._gravity_age = 0
        self._hold_target: list[float] | None = None
        self._zeros = read_only_array([0.0] * dof)
        self._shape = (dof,)
        self._inverse_dynamics = self._kernel.inverse_dynamics
        # read-only output arrays of the few patterns of modes and saturation, shared
        self._mode_arrays: dict[tuple[int, ...], IntArray] = {}
        self._saturation_arrays: dict[int, BoolArray] = {}
        self.ticks = 0
        self.saturation_count = 0     # ticks with at least one joint clipped

    # -- configuration -------------------------------------------------------------------
    def set_dynamics(self, dynamics: ArmDynamics) -> None:
        """Use this model from the next tick on (the tool picked up or let go of a payload
        the controller is told about); the estimator's state is kept."""
        if dynamics.dof != self.dof:
            raise ValueError(f'the robot has {self.dof} joints, the dynamics {dynamics.dof}')
        self.dynamics = dynamics
        self._kernel = dynamics.kernel
        self._inverse_dynamics = self._kernel.inverse_dynamics
        self._positive = dynamics.friction_positive.tolist()
        self._negative = dynamics.friction_negative.tolist()
        self._slack_table = None   # its gravity loads change with the model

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
        self._slack_table = None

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
        q_hat, qd_hat, d_hat = self._estimate(measured_positions)
        if reference is None:
            reference = self._hold_reference(q_hat)
        q_d, qd_d, qdd_d = self._reference_lists(reference)
        position_error, velocity_error, tau_prime, direction = self._servo(
            q_d, qd_d, qdd_d, q_hat, qd_hat)
        if direction != self._direction:   # a joint starts, stops or reverses: rare
            d_hat = self._recall_disturbance(direction, d_hat)
        # the acceleration asked of the rigid-body model: tau' - d_hat
        commanded = tau_prime if not self.disturbance_compensation else [
            servo - disturbance for servo, disturbance in zip(tau_prime, d_hat, strict=True)]
        # M u + C qd + G in one Newton-Euler pass (the kernel: the inputs are valid here)
        estimator = self.estimator
        torque = self._inverse_dynamics(estimator.positions, estimator.velocities,
                                        np.array(commanded)).tolist()
        friction = self._friction(qd_d, direction, position_error)
        # torque keeps what the law wants, command what is sent (clipped at tau_m G)
        torque = [rigid + compensation
                  for rigid, compensation in zip(torque, friction, strict=True)]
        command, clipped = self._saturate(torque)
        if clipped:
            self.saturation_count += 1
        self._plan_next_period(qd_hat, d_hat, commanded, friction, command, torque, direction,
                               clipped != 0)
        self.ticks += 1
        # one block for the vectors of the record: a single array allocation per tick (from
        # one flat list: numpy converts that faster than a nested one)
        block = np.array(command + tau_prime + q_hat + qd_hat + position_error
                         + velocity_error, dtype=float).reshape(6, self.dof)
        block.setflags(write=False)
        return _control_output({
            'torque': block[0], 'tau_prime': block[1], 'q_hat': block[2], 'qd_hat': block[3],
            'position_error': block[4], 'velocity_error': block[5],
            'saturated': self._saturation_flags(clipped),
            'stale': estimator.stale, 'reference': reference,
            'modes': _shared(self._mode_arrays, self._modes)})

    def _estimate(self, measured_positions: npt.ArrayLike | None
                  ) -> tuple[list[float], list[float], list[float]]:
        """(q_hat, qd_hat, d_hat) after this tick's reading; the first one starts the
        estimator."""
        estimator = self.estimator
        if not estimator.initialized:
            if measured_positions is None:
                raise ValueError('no reading yet: the controller cannot start without one')
            self.reset(measured_positions)
        else:
            reading = None if measured_positions is None else self._reading(measured_positions)
            estimator.update(reading, self._expected, self._modes)
        return estimator.state_lists()

    def _reference_lists(self, reference: Reference) -> tuple[list[float], list[float],
                                                                list[float]]:
        """(q_d, qd_d, qdd_d) of a reference of the robot's joint count."""
        positions, velocities = reference.positions, reference.velocities
        accelerations = reference.accelerations
        shape = self._shape
        if positions.shape != shape or velocities.shape != shape \
                or accelerations.shape != shape:
            raise ValueError(f'reference must have {self.dof} joints, got positions of shape '
                             f'{positions.shape}')
        return positions.tolist(), velocities.tolist(), accelerations.tolist()

    def _servo(self, q_d: list[float], qd_d: list[float], qdd_d: list[float],
               q_hat: list[float], qd_hat: list[float]
               ) -> tuple[list[float], list[float], list[float], list[int]]:
        """Report eq. 21: (position error, velocity error, servo acceleration tau',
        direction). A joint moves while its reference does, the way qd_d (or, at the start
        of a segment, qdd_d) points."""
        position_error: list[float] = []
        velocity_error: list[float] = []
        tau_prime: list[float] = []
        direction: list[int] = []
        for goal, estimate, velocity, rate, acceleration, kp, kv in zip(
                q_d, q_hat, qd_d, qd_hat, qdd_d, self._kp, self._kv, strict=True):
            error, rate_error = goal - estimate, velocity - rate
            position_error.append(error)
            velocity_error.append(rate_error)
            tau_prime.append(acceleration + kv * rate_error + kp * error)
            direction.append((velocity > 0.0) - (velocity < 0.0) if velocity != 0.0
                             else (acceleration > 0.0) - (acceleration < 0.0))
        return position_error, velocity_error, tau_prime, direction

    def _saturate(self, torque: list[float]) -> tuple[list[float], int]:
        """(the command, clipped at the torque limits; a bit mask of the clipped joints).
        The command is torque itself while no joint is clipped."""
        command = torque
        clipped = 0          # bit j set: joint j clipped
        for j, limit in enumerate(self._limits):
            wanted = torque[j]
            if not -limit <= wanted <= limit:   # (NaN too: sent as is, reported saturated)
                if command is torque:
                    command = list(torque)
                command[j] = min(max(wanted, -limit), limit)
                clipped |= 1 << j
        return command, clipped

    # -- internals -----------------------------------------------------------------------
    def _reading(self, values: npt.ArrayLike) -> FloatArray:
        reading = np.asarray(values, dtype=float)
        if reading.shape != self._shape:
            raise ValueError(f'a reading must have {self.dof} positions, got shape '
                             f'{reading.shape}')
        if not all_finite(reading):
            raise ValueError(f'a reading must be finite, got {reading.tolist()}')
        return reading

    def _hold_reference(self, q_hat: list[float]) -> Reference:
        """Hold where the arm rests: follow the estimate of joints friction holds."""
        target = self._hold_target
        assert target is not None
        for joint, mode in enumerate(self._modes):
            if mode == _STUCK:
                target[joint] = q_hat[joint]
        return Reference(read_only_array(target), self._zeros, self._zeros, tracking=False)

    def _saturation_flags(self, clipped: int) -> BoolArray:
        """The saturation flags of a bit mask of clipped joints: one shared read-only array
        per mask (there are 2^dof, and the arm is rarely clipped)."""
        flags = self._saturation_arrays.get(clipped)
        if flags is None:
            flags = read_only_array([bool(clipped >> joint & 1) for joint in range(self.dof)],
                                    dtype=bool)
            self._saturation_arrays[clipped] = flags
        return flags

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
        friction = [0.0] * self.dof
        if not self.friction_compensation:
            return friction
        positive, negative = self._positive, self._negative
        smoothing, tanh = self.friction_smoothing_velocity, math.tanh
        fraction, deadband = self.hold_friction_fraction, self.hold_deadband
        sigma: list[float] | None = None
        for j, velocity in enumerate(qd_d):
            if velocity != 0.0:
                level = positive[j] if velocity >= 0.0 else -negative[j]
                friction[j] = level * tanh(velocity / smoothing)
            elif not direction[j] and fraction > 0.0:
                if sigma is None:
                    sigma = self.estimator.position_stddev_values()
                error = position_error[j]
                threshold = 2.0 * sigma[j]          # max(deadband, 2 sigma)
                if threshold < deadband:
                    threshold = deadband
                ramp = (abs(error) - threshold) / deadband
                if ramp > 0.0:
                    if ramp > 1.0:
                        ramp = 1.0
                    level = positive[j] if error > 0.0 else negative[j]
                    friction[j] += fraction * level * ramp * ramp * (3.0 - 2.0 * ramp)
        return friction

    def _slacks(self) -> tuple[list[float], list[float]]:
        """N m per joint, moving + and moving -: how far the plant's breakaway may lie from
        the model's in a direction the joint has not moved yet (friction and gravity load
        each off by their uncertainty). G(q_hat) is refreshed every GRAVITY_REFRESH_TICKS:
        it changes by well under 1 % in that time, and the slack is a 10 % bound; so the
        slacks are computed once per refresh, not per joint and tick."""
        if self._slack_table is None or self._gravity_age >= GRAVITY_REFRESH_TICKS:
            gravity = self._kernel.gravity_torque(self.estimator.positions).tolist()
            self._slack_table = (
                [FRICTION_UNCERTAINTY * level + MASS_UNCERTAINTY * abs(load)
                 for level, load in zip(self._positive, gravity, strict=True)],
                [FRICTION_UNCERTAINTY * -level + MASS_UNCERTAINTY * abs(load)
                 for level, load in zip(self._negative, gravity, strict=True)])
            self._gravity_age = 0
        return self._slack_table

    def _inertia(self) -> list[float]:
        """kg m^2, M(q_hat)'s diagonal: each joint's inertia for the acceleration the torque
        gives it. (G(q_hat), for the slacks, ages by one with each such tick.)"""
        self._gravity_age += 1
        matrix = self._kernel.mass_matrix(self.estimator.positions)
        inertia: list[float] = matrix.diagonal().tolist()
        return inertia

    def _plan_next_period(self, qd_hat: list[float], d_hat: list[float],
                          acceleration: list[float], friction: list[float],
                          command: list[float], torque: list[float],
                          direction: list[int], clipped: bool) -> None:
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
        if 0 not in direction:
            self._plan_all_moving(acceleration, command, torque, clipped)
            return
        expected = list(acceleration)
        inertia = self._inertia()
        slipping = self.estimator.slipping
        held_ticks, sliding = self._held_ticks, self._sliding
        new_modes = [_MOVING] * dof
        for j in range(dof):
            mass = inertia[j]
            expected[j] += (command[j] - torque[j]) / mass
            if direction[j]:
                held_ticks[j] = 0
                sliding[j] = True     # when its reference stops, it still has to stop
                continue
            new_modes[j], expected[j] = self._plan_resting_joint(
                j, mass, mass * expected[j] + friction[j], qd_hat[j], d_hat[j], slipping[j])
        self._expected = expected
        self._modes = new_modes

    def _plan_all_moving(self, acceleration: list[float], command: list[float],
                         torque: list[float], clipped: bool) -> None:
        """Every joint moves: by u, less what saturation took away (the list is not changed
        later, so u can be kept as it is)."""
        dof = self.dof
        if clipped:
            inertia = self._inertia()
            acceleration = [u + (sent - wanted) / mass for u, sent, wanted, mass in zip(
                acceleration, command, torque, inertia, strict=True)]
        self._expected = acceleration
        self._modes = [_MOVING] * dof
        self._held_ticks = [0] * dof
        self._sliding = [True] * dof

    def _plan_resting_joint(self, j: int, mass: float, base: float, rate_estimate: float,
                            disturbance: float, slipping: bool) -> tuple[int, float]:
        """(mode, expected acceleration) over the coming period of joint j, whose reference
        is at rest. base: N m, the torque beyond the model's G + C qd (M u + F);
        rate_estimate: qd_hat; disturbance: d_hat (the estimator adds it for a held joint).
        """
        positive, negative = self._positive[j], self._negative[j]
        drive_up, slack_up, drive_down, slack_down = self._drives(j, mass, base)
        mode = self._modes[j]
        sliding, held_ticks, dt = self._sliding, self._held_ticks, self.dt
        rate = rate_estimate if mode != _STUCK else 0.0
        slide: float | None = None   # the acceleration if held, found when needed
        if sliding[j] and rate != 0.0:
            # kinetic friction against the velocity, until the joint stops
            slide = (drive_up - positive if rate > 0.0 else drive_down - negative) / mass
            if rate * (rate + slide * dt) <= 0.0:
                sliding[j] = False
                slide = -rate / dt
        else:
            sliding[j] = False
        held_ticks[j] = held_ticks[j] + 1 if mode == _HELD else 0
        settled = mode == _STUCK or held_ticks[j] >= MIN_HELD_TICKS
        if not sliding[j] and settled and not slipping and \
                drive_up <= STICK_MARGIN * (positive - slack_up) and \
                drive_down >= STICK_MARGIN * (negative + slack_down):
            return _STUCK, 0.0
        if slide is None:
            # resting: what surely exceeds static friction accelerates it
            slide = (max(drive_up - positive - slack_up, 0.0)
                     + min(drive_down - negative + slack_down, 0.0)) / mass
        return _HELD, slide - disturbance

    def _drives(self, j: int, mass: float, base: float) -> tuple[float, float, float, float]:
        """(drive_up, slack_up, drive_down, slack_down), N m: joint j's drive in each
        direction and how uncertain its breakaway level is that way.

        The drive is the torque beyond the model's G + C qd (base), plus what the model
        misses when the joint moves that way (M d_s). With d_s learned moving that way,
        "drive_s beyond the friction level" is exactly the plant's breakaway condition,
        gravity and friction errors included. A direction not learned yet gets d = 0 and
        an uncertain level: friction and the gravity load may each be off by their
        uncertainty, so the joint is trusted to stick only well inside, and predicted to
        break away only well beyond.
        """
        learned_up, learned_down = self._learned
        memory_up, memory_down = self._memory
        if learned_up[j]:
            drive_up, slack_up = base + mass * memory_up[j], 0.0
        else:
            drive_up, slack_up = base, self._slacks()[0][j]
        if learned_down[j]:
            drive_down, slack_down = base + mass * memory_down[j], 0.0
        else:
            drive_down, slack_down = base, self._slacks()[1][j]
        return drive_up, slack_up, drive_down, slack_down


def _control_output(fields: dict[str, Any]) -> ControlOutput:
    """ControlOutput(**fields) without the frozen dataclass's __init__, which sets each
    field through object.__setattr__, slow for a per-tick record: the same frozen instance,
    its __dict__ set at once. fields must name every field (a test checks that every output
    has them all, each under its own name)."""
    output = object.__new__(ControlOutput)
    object.__setattr__(output, '__dict__', fields)
    return output


def _shared(cache: dict[tuple[int, ...], IntArray], values: list[int]) -> IntArray:
    """A read-only array of values, built once per pattern: the modes take only a few (at
    most 3^dof), and a dict look-up is cheaper than making an array."""
    key = tuple(values)
    array = cache.get(key)
    if array is None:
        array = cache[key] = read_only_array(values, dtype=None)
    return array
