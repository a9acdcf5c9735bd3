"""Joint state estimator: position, velocity and disturbance from noisy encoder readings.

Pure Python (no rclpy). The report's control law assumes the full state is known; the arm
only has load-side encoders with sigma = 0.025 deg of noise per reading. A finite
difference of that noise at 100 Hz is sqrt(2) sigma / dt = 3.5 deg/s of velocity noise,
far more than the trajectory's own speeds (at most 2.7 deg/s), so the velocity must be
estimated by a filter that knows what the controller commanded.

One Kalman filter per joint, over one control period dt (zero-order hold of the command):

    q[k+1]  = q[k] + dt qd[k] + dt^2/2 (u[k] + d[k])
    qd[k+1] = qd[k] + dt (u[k] + d[k])
    d[k+1]  = d[k]                     (a random walk)
    z[k]    = q[k] + v[k]              (the encoder reading, v ~ N(0, sigma^2))

u is the acceleration the model expects from the torque (the computed-torque law makes
it tau'). d is the acceleration the model gets wrong (friction, gravity and inertia off by
+-10 % in the robustness runs): estimating it removes the bias a plain (q, qd) filter
shows under a steady model error and lets the controller cancel it.

Coulomb friction makes the arm a hybrid system, and a filter blind to that goes wrong
exactly where precision matters: at rest and when a joint breaks away. So each joint is
in one of three modes, chosen per update by the caller (the control law knows the
reference and the friction model):

- MOVING: the model above.
- HELD: the reference is at rest but the joint may still slide: the model above, with d
  frozen (not learned: a breakaway is too poorly modelled to learn from).
- STUCK: static friction holds the joint: qd = 0 exactly, q a slow random walk, so the
  estimate becomes the running average of the readings (its noise falls as 1/sqrt(n)
  down to a floor set by rest_drift).

Each joint keeps its own covariance, carried across the modes, so a joint that starts to
move does so with the precise position it averaged at rest, and its disturbance variance
is set to breakaway_disturbance_stddev at that moment (friction is least known when the
joint breaks away), which lets the filter follow a friction mismatch within a few tenths
of a second instead of seconds. (Which d a joint starts from is the caller's choice:
set_disturbance; the control law keeps one per direction of motion.) Missed readings
(None) predict only and widen the covariance.

Typical use::

    estimator = JointStateEstimator(4, 0.01, robot.encoder_noise_stddev)
    estimator.reset(first_reading)
    q_hat, qd_hat = estimator.update(reading_or_none, expected_acceleration, modes)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import enum
import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int_]

# Tuned in closed loop against the true tracking error (docs/control.md).
DEFAULT_ACCELERATION_NOISE = 2e-3           # rad/s^2 per period
DEFAULT_DISTURBANCE_DRIFT = 6e-4            # rad/s^2 per sqrt(s)
DEFAULT_HELD_ACCELERATION_NOISE = 5e-3      # rad/s^2 per period: friction +-10 % / M
DEFAULT_BREAKAWAY_DISTURBANCE_STDDEV = 3e-3  # rad/s^2: tuned, see docs/control.md
DEFAULT_REST_DRIFT = 1e-5                   # rad per sqrt(s) while stuck
DEFAULT_INITIAL_VELOCITY_STDDEV = 0.2       # rad/s, about the fastest joint speed (0.204)
DEFAULT_INITIAL_DISTURBANCE_STDDEV = 1e-2   # rad/s^2
CONVERGED_RELATIVE = 1e-4    # a covariance this close to the steady state is the steady state
CONVERGENCE_CHECK_PERIOD = 10   # exact steps between convergence checks (a check costs 2 steps)
SLIP_SMOOTHING = 0.1         # weight of a new innovation in a stuck joint's running mean
SLIP_THRESHOLD = 4.0         # running mean of innovations beyond this many of its sigmas: slip


class JointMode(enum.IntEnum):
    """What the filter assumes of a joint over the coming period."""

    MOVING = 0
    HELD = 1
    STUCK = 2


@dataclass(frozen=True)
class FilterGains:
    """The steady-state Kalman filter of a MOVING joint."""

    position_gain: float          # correction of q per rad of innovation
    velocity_gain: float          # 1/s, correction of qd per rad of innovation
    disturbance_gain: float       # 1/s^2, correction of d per rad of innovation
    position_stddev: float        # rad, posterior standard deviation of q
    velocity_stddev: float        # rad/s, posterior standard deviation of qd
    disturbance_stddev: float     # rad/s^2, posterior standard deviation of d

    @classmethod
    def of_posterior(cls, posterior: FloatArray, measurement_variance: float) -> FilterGains:
        """The gains K = P+ H' / r and deviations of a steady posterior covariance P+."""
        return cls(
            position_gain=float(posterior[0, 0] / measurement_variance),
            velocity_gain=float(posterior[1, 0] / measurement_variance),
            disturbance_gain=float(posterior[2, 0] / measurement_variance),
            position_stddev=math.sqrt(posterior[0, 0]),
            velocity_stddev=math.sqrt(posterior[1, 1]),
            disturbance_stddev=math.sqrt(posterior[2, 2]))


def steady_state_covariance(transition: FloatArray, measurement: FloatArray,
                            process_noise: FloatArray, measurement_variance: float
                            ) -> FloatArray:
    """The prior covariance P of the filter's discrete Riccati equation.

    P = A P A' - A P H' (H P H' + r)^-1 H P A' + Q, solved with the structured doubling
    algorithm (quadratic convergence; no scipy needed).
    """
    size = transition.shape[0]
    identity = np.eye(size)
    a_k = transition.T.copy()
    g_k = np.outer(measurement, measurement) / measurement_variance
    h_k = process_noise.copy()
    for _ in range(100):
        w_inverse = np.linalg.inv(identity + g_k @ h_k)
        a_next = a_k @ w_inverse @ a_k
        g_next = g_k + a_k @ w_inverse @ g_k @ a_k.T
        h_next = h_k + a_k.T @ h_k @ w_inverse @ a_k
        converged = np.max(np.abs(h_next - h_k)) <= 1e-15 * max(1.0, np.max(np.abs(h_next)))
        a_k, g_k, h_k = a_next, g_next, h_next
        if converged:
            break
    covariance = 0.5 * (h_k + h_k.T)
    gain = covariance @ measurement / (measurement @ covariance @ measurement
                                       + measurement_variance)
    posterior = covariance - np.outer(gain, measurement @ covariance)
    residual = transition @ posterior @ transition.T + process_noise - covariance
    if not np.all(np.isfinite(covariance)) or np.max(np.abs(residual)) > 1e-9 * max(
            np.max(np.abs(covariance)), 1e-300):
        raise ValueError('the steady-state Kalman filter did not converge: check that the '
                         'noise levels are positive and finite')
    return covariance


class JointStateEstimator:
    """Per-joint Kalman filters of (q, qd, d) with the expected acceleration as input.

    dof: number of joints. dt: s, the period between readings.
    position_noise_stddev: rad, encoder noise sigma.
    acceleration_noise_stddev: rad/s^2, unmodelled acceleration per period (> 0).
    disturbance_drift: rad/s^2 per sqrt(s), random walk of the disturbance d in motion.
    breakaway_disturbance_stddev: rad/s^2, added to the uncertainty of d when a joint
        starts MOVING after HELD or STUCK.
    rest_drift: rad per sqrt(s), how much a STUCK joint may creep unseen by the model.

    Cost: once a joint's covariance has converged in its mode it stays at that mode's
    steady state, and an update of converged joints is one small matrix product per mode
    present; the exact covariance step runs only after a reset, a mode change or a
    missed reading, until the covariance has converged again.
    """

    def __init__(self, dof: int, dt: float, position_noise_stddev: float,
                 acceleration_noise_stddev: float = DEFAULT_ACCELERATION_NOISE, *,
                 disturbance_drift: float = DEFAULT_DISTURBANCE_DRIFT,
                 held_acceleration_noise_stddev: float = DEFAULT_HELD_ACCELERATION_NOISE,
                 breakaway_disturbance_stddev: float = DEFAULT_BREAKAWAY_DISTURBANCE_STDDEV,
                 rest_drift: float = DEFAULT_REST_DRIFT,
                 initial_velocity_stddev: float = DEFAULT_INITIAL_VELOCITY_STDDEV,
                 initial_disturbance_stddev: float = DEFAULT_INITIAL_DISTURBANCE_STDDEV
                 ) -> None:
        if isinstance(dof, bool) or not isinstance(dof, int) or dof < 1:
            raise ValueError(f'dof must be a positive integer, got {dof!r}')
        _check_settings((
            ('dt', dt, True), ('position_noise_stddev', position_noise_stddev, True),
            ('acceleration_noise_stddev', acceleration_noise_stddev, True),
            ('disturbance_drift', disturbance_drift, True),
            ('held_acceleration_noise_stddev', held_acceleration_noise_stddev, True),
            ('breakaway_disturbance_stddev', breakaway_disturbance_stddev, False),
            ('rest_drift', rest_drift, True),
            ('initial_velocity_stddev', initial_velocity_stddev, False),
            ('initial_disturbance_stddev', initial_disturbance_stddev, False)))
        self.dof = dof
        self.dt = float(dt)
        self.position_noise_stddev = float(position_noise_stddev)
        self.acceleration_noise_stddev = float(acceleration_noise_stddev)
        self.disturbance_drift = float(disturbance_drift)
        self.held_acceleration_noise_stddev = float(held_acceleration_noise_stddev)
        self.breakaway_variance = float(breakaway_disturbance_stddev) ** 2
        self.rest_drift = float(rest_drift)
        self._measurement_variance = self.position_noise_stddev ** 2
        self._initial_velocity_variance = float(initial_velocity_stddev) ** 2
        self._initial_disturbance_variance = float(initial_disturbance_stddev) ** 2
        self._mode_models = _mode_models(dt, acceleration_noise_stddev, disturbance_drift,
                                         held_acceleration_noise_stddev, rest_drift,
                                         self._measurement_variance)
        self.gains = FilterGains.of_posterior(
            self._mode_models.steady_posteriors[JointMode.MOVING], self._measurement_variance)

        # Two workspaces: the steady update writes the state into the spare one, which then
        # becomes the current one (no copy back).
        self._work, self._spare = _Workspace(dof), _Workspace(dof)
        self._buffers = _StepBuffers(dof)
        # each joint's covariance flattened, then a 1: the exact step's prediction is one
        # product with [A (x) A | vec Q] (the covariance is a (dof, 3, 3) view of it)
        self._covariance_rows = np.zeros((dof, 10))
        self._covariance_rows[:, 9] = 1.0
        self._covariance_columns = self._covariance_rows[:, :, None]
        self._covariance = self._covariance_rows[:, :9].reshape(dof, 3, 3)
        self._position_variance = self._covariance[:, 0, 0]
        self._modes = np.full(dof, JointMode.MOVING, dtype=np.int_)
        self._converged = np.zeros(dof, dtype=bool)
        self._all_converged = False
        self._exact_steps = 0
        self._models_by_modes: dict[tuple[int, ...], _Models] = {}
        self._slip_mean = [0.0] * dof             # running mean of a stuck joint's innovation
        self._slip_limit = SLIP_THRESHOLD * self.position_noise_stddev * math.sqrt(
            SLIP_SMOOTHING / (2.0 - SLIP_SMOOTHING))
        self._slipping = [False] * dof
        self._stddev_cache: list[float] | None = None
        self._select_models()
        self.missed_readings = 0                   # consecutive updates without a reading
        self.initialized = False

    # -- public ------------------------------------------------------------------------
    @property
    def positions(self) -> FloatArray:
        """rad, q_hat (a view into the estimator's workspace: copy it to keep it)."""
        return self._work.positions

    @property
    def velocities(self) -> FloatArray:
        """rad/s, qd_hat (a view into the estimator's workspace: copy it to keep it)."""
        return self._work.velocities

    @property
    def disturbance(self) -> FloatArray:
        """rad/s^2, d_hat: the acceleration the model misses in motion (a view)."""
        return self._work.disturbance

    @property
    def position_stddev(self) -> FloatArray:
        """rad, each joint's posterior standard deviation of q."""
        return np.array(self.position_stddev_values())

    def position_stddev_values(self) -> list[float]:
        """position_stddev as a list, cached while the covariance stays at steady state."""
        if self._stddev_cache is None:
            self._stddev_cache = np.sqrt(self._position_variance).tolist()
        return self._stddev_cache

    @property
    def velocity_stddev(self) -> FloatArray:
        """rad/s, each joint's posterior standard deviation of qd."""
        return np.sqrt(self._covariance[:, 1, 1])

    @property
    def modes(self) -> IntArray:
        """The JointMode of each joint in the last update (a copy)."""
        return self._modes.copy()

    @property
    def slipping(self) -> tuple[bool, ...]:
        """Per joint: STUCK, but its readings drift away from the estimate (the friction
        model said it sticks, the encoder says it moves)."""
        return tuple(self._slipping)

    def state_lists(self) -> tuple[list[float], list[float], list[float]]:
        """(q_hat, qd_hat, d_hat) as Python lists: cheaper than arrays for per-joint math."""
        q, qd, d = self._work.state_rows.tolist()
        return q, qd, d

    @property
    def stale(self) -> bool:
        """The last update had no reading: the estimate is a prediction only."""
        return self.missed_readings > 0

    def set_disturbance(self, joint: int, value: float) -> None:
        """Replace d_hat (rad/s^2) of one joint, e.g. with what it learned the last time it
        moved in the direction it is about to move."""
        if not math.isfinite(value):
            raise ValueError(f'disturbance must be finite, got {value}')
        self._work.disturbance[joint] = value

    def reset(self, positions: npt.ArrayLike, velocities: npt.ArrayLike | None = None) -> None:
        """Start from positions (rad, one reading's worth of trust), velocities (rad/s,
        default rest) and no disturbance, all joints MOVING."""
        q = self._checked(positions, 'reset positions')
        qd = None if velocities is None else self._checked(velocities, 'reset velocities')
        work = self._work
        work.rows[:] = 0.0
        work.positions[:] = q
        if qd is not None:
            work.velocities[:] = qd
        self._covariance[:] = np.diag([self._measurement_variance,
                                       self._initial_velocity_variance,
                                       self._initial_disturbance_variance])
        self._modes[:] = JointMode.MOVING
        self._slip_mean = [0.0] * self.dof
        self._select_models()
        self._converged[:] = False
        self._all_converged = False
        self.missed_readings = 0
        self.initialized = True

    def update(self, measured_positions: FloatArray | None,
               expected_acceleration: npt.ArrayLike,
               modes: Sequence[int] | IntArray | None = None) -> tuple[FloatArray, FloatArray]:
        """Advance one period with the acceleration the model expected over it; correct
        with the reading that ends it.

        measured_positions: rad, the reading, or None when it was lost (predict only;
            `stale` turns true). The first reading initialises the filter when reset() was
            not called.
        expected_acceleration: rad/s^2, what the model expects from the torque applied
            since the last update, without the disturbance (the filter adds d_hat itself
            for MOVING joints).
        modes: JointMode per joint over this period (default: unchanged; all MOVING after
            a reset).
        Returns (q_hat, qd_hat), views into the workspace (copy them to keep them).
        """
        if not self.initialized:
            if measured_positions is None:
                raise ValueError('the estimator needs a reading (or reset()) to start')
            self.reset(measured_positions)
            return self._work.positions, self._work.velocities
        if modes is not None:
            # as a list: a tuple or an array never equals the list of current modes
            modes = modes.tolist() if isinstance(modes, np.ndarray) else list(modes)
            if modes != self._mode_list:
                self._switch_modes(modes)
        work = self._work
        work.inputs[:] = expected_acceleration
        if measured_positions is None:
            self.missed_readings += 1
            self._exact_step(None)
        else:
            self.missed_readings = 0
            work.readings[:] = measured_positions
            if self._stuck_joints:
                self._watch_slip()
            if self._all_converged:
                self._steady_step()
            else:
                self._exact_step(work.readings)
        return self._work.positions, self._work.velocities

    # -- internals -----------------------------------------------------------------------
    def _checked(self, values: npt.ArrayLike, what: str) -> FloatArray:
        array = np.asarray(values, dtype=float)
        if array.shape != (self.dof,) or not np.all(np.isfinite(array)):
            raise ValueError(f'{what} must be {self.dof} finite values, got {array.tolist()}')
        return array

    def _watch_slip(self) -> None:
        """Running mean of each stuck joint's innovation; beyond its noise: slipping."""
        readings, estimates = self._work.readings.tolist(), self._work.positions.tolist()
        mean, slipping, limit = self._slip_mean, self._slipping, self._slip_limit
        for joint in self._stuck_joints:
            mean[joint] = average = mean[joint] + SLIP_SMOOTHING * (
                readings[joint] - estimates[joint] - mean[joint])
            slipping[joint] = abs(average) > limit

    def _steady_step(self) -> None:
        """Every joint at its mode's steady state: x_j = M_mode(j) @ (x_j, u_j, z_j)."""
        work, spare = self._work, self._spare
        np.matmul(self._models.joint_updates, work.columns, out=spare.state_columns)
        self._work, self._spare = spare, work

    def _exact_step(self, measured_positions: FloatArray | None) -> None:
        """The Kalman filter step with each joint's covariance."""
        self._stddev_cache = None
        work, models, buffers = self._work, self._models, self._buffers
        state, covariance = work.state_rows, self._covariance
        predicted, prior, scratch = buffers.predicted, buffers.prior, buffers.scratch
        # Predict: x = [A | B] (x, u), vec P = [A (x) A | vec Q] (vec P, 1): P = A P A' + Q.
        np.matmul(models.prediction, work.state_input_columns, out=buffers.predicted_columns)
        np.matmul(models.covariance_prediction, self._covariance_columns,
                  out=buffers.prior_flat_columns)
        if measured_positions is None:
            state[:] = predicted
            covariance[:] = prior
            self._converged[:] = False
            self._all_converged = False
            return
        # Correct with the reading: K = P H' / (H P H' + r), H = [1 0 0].
        gain = buffers.gain
        np.add(buffers.prior_variance, self._measurement_variance, out=buffers.denominator)
        np.divide(buffers.prior_columns, buffers.denominator, out=gain)
        np.subtract(measured_positions, predicted[0], out=buffers.innovation)
        np.multiply(gain, buffers.innovation, out=state)
        state += predicted
        np.multiply(buffers.gain_columns, buffers.prior_rows, out=scratch)
        np.subtract(prior, scratch, out=covariance)
        self._exact_steps += 1
        if self._exact_steps % CONVERGENCE_CHECK_PERIOD == 0:
            self._check_convergence()

    def _check_convergence(self) -> None:
        models = self._models
        steady = models.steady
        close = np.abs(self._covariance - steady) <= models.tolerance
        close |= models.frozen
        converged = close.reshape(self.dof, 9).all(axis=1)   # cheaper than axis=(1, 2)
        for joint in np.flatnonzero(converged & ~self._converged):
            # Snap to the steady state (keeping a frozen d variance) so that the steady
            # update is exactly this joint's filter from now on.
            mask = self._mode_models.converging[self._modes[joint]]
            self._covariance[joint][mask] = steady[joint][mask]
        self._converged[:] = converged
        self._all_converged = bool(converged.all())

    def _switch_modes(self, modes: Sequence[int]) -> None:
        """Make each joint's state and covariance fit its new mode."""
        if isinstance(modes, list) and len(modes) == self.dof and all(
                isinstance(mode, int) and 0 <= mode <= 2 for mode in modes):
            # the usual case, checked without numpy calls (a mode change is a worst case)
            changed = [joint for joint, (new, old)
                       in enumerate(zip(modes, self._mode_list, strict=True)) if new != old]
        else:
            array = np.asarray(modes)
            if array.shape != (self.dof,) or not np.all((array >= 0) & (array <= 2)):
                raise ValueError(f'modes must be {self.dof} JointMode values, got {array!r}')
            changed = np.flatnonzero(array != self._modes).tolist()
        for joint in changed:
            new, old = int(modes[joint]), self._mode_list[joint]
            covariance = self._covariance[joint]
            if new != JointMode.MOVING:
                # d neither acts nor is learned: no correlation may carry readings into it.
                covariance[2, :2] = covariance[:2, 2] = 0.0
            if new == JointMode.STUCK:
                self._work.velocities[joint] = 0.0   # at rest, exactly
                covariance[1, :] = covariance[:, 1] = 0.0
            if new == JointMode.MOVING and old != JointMode.MOVING:
                # Friction is least known at breakaway: d (kept, or set by the caller with
                # set_disturbance) starts over with the breakaway uncertainty.
                covariance[2, :] = covariance[:, 2] = 0.0
                covariance[2, 2] = self.breakaway_variance
            self._converged[joint] = False
        self._all_converged = False
        self._modes[:] = modes
        self._select_models()

    def _select_models(self) -> None:
        """Each joint's model for its mode, gathered once per set of modes (there are at
        most 3^dof, and the arm goes back and forth between a few of them)."""
        self._stddev_cache = None
        modes = self._modes
        self._mode_list = modes.tolist()
        key = tuple(self._mode_list)
        models = self._models_by_modes.get(key)
        if models is None:
            by_mode = self._mode_models
            covariance_transition = by_mode.covariance_transitions[modes]
            steady = by_mode.steady_posteriors[modes]
            models = _Models(
                prediction=np.concatenate((by_mode.transitions[modes],
                                           by_mode.inputs[modes][:, :, None]), axis=2),
                covariance_prediction=np.concatenate((
                    np.stack([np.kron(matrix, matrix) for matrix in covariance_transition]),
                    by_mode.process_noises[modes].reshape(self.dof, 9, 1)), axis=2),
                joint_updates=by_mode.steady_updates[modes],   # (dof, 3, 5)
                steady=steady, tolerance=CONVERGED_RELATIVE * np.abs(steady),
                frozen=~by_mode.converging[modes])
            self._models_by_modes[key] = models
        self._models = models
        self._stuck_joints = [joint for joint, mode in enumerate(self._mode_list)
                              if mode == JointMode.STUCK]
        for joint, mode in enumerate(self._mode_list):
            if mode != JointMode.STUCK:
                self._slip_mean[joint] = 0.0
                self._slipping[joint] = False


def _check_settings(settings: Sequence[tuple[str, float, bool]]) -> None:
    """(name, value, positive): each value finite and >= 0, or > 0 when positive."""
    for name, value, positive in settings:
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or value < 0.0 or (positive and value == 0.0):
            raise ValueError(f'{name} must be finite and {"> 0" if positive else ">= 0"}, '
                             f'got {value!r}')


@dataclass(frozen=True)
class _ModeModels:
    """The filter's model of each JointMode, stacked by mode so that one fancy index picks
    each joint's."""

    transitions: FloatArray               # (3, 3, 3) A of the state
    covariance_transitions: FloatArray    # A of the covariance (d frozen while held)
    inputs: FloatArray                    # (3, 3) B
    process_noises: FloatArray            # Q
    steady_posteriors: FloatArray         # the steady posterior covariance
    converging: npt.NDArray[np.bool_]     # the block of the covariance that converges
    steady_updates: FloatArray            # (3, 3, 5): (q, qd, d, u, z) -> (q, qd, d)


def _mode_models(dt: float, acceleration_noise_stddev: float, disturbance_drift: float,
                 held_acceleration_noise_stddev: float, rest_drift: float,
                 measurement_variance: float) -> _ModeModels:
    """The MOVING, HELD and STUCK models, their steady states and steady updates."""
    half_dt2 = 0.5 * dt * dt
    accel_input = np.array([half_dt2, dt, 0.0])
    acceleration_noise = acceleration_noise_stddev ** 2 * np.outer(accel_input, accel_input)
    moving_a = np.array([[1.0, dt, half_dt2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    held_a = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    stuck_a = np.diag([1.0, 0.0, 1.0])
    moving_q = acceleration_noise + np.diag([0.0, 0.0, disturbance_drift ** 2 * dt])
    held_q = held_acceleration_noise_stddev ** 2 * np.outer(accel_input, accel_input)
    stuck_q = np.diag([rest_drift ** 2 * dt, 0.0, 0.0])
    # The state moves with d in motion and while held (d is mostly the gravity error, a
    # force at rest too), the covariance of a held joint without it: d is not learned
    # while held, so no correlation may carry readings into it.
    transitions = np.stack([moving_a, moving_a, stuck_a])
    inputs = np.stack([accel_input, accel_input, np.zeros(3)])

    # Steady states: the full filter moving, the (q, qd) filter held, the q filter stuck
    # (d keeps whatever variance it had when not moving).
    variance = measurement_variance
    steady = np.zeros((3, 3, 3))
    steady[JointMode.MOVING] = _posterior(moving_a, moving_q, variance)
    steady[JointMode.HELD, :2, :2] = _posterior(held_a[:2, :2], held_q[:2, :2], variance)
    steady[JointMode.STUCK, :1, :1] = _posterior(stuck_a[:1, :1], stuck_q[:1, :1], variance)
    # The block of each mode's covariance that converges (d is frozen unless moving).
    converging = np.zeros((3, 3, 3), dtype=bool)
    converging[JointMode.MOVING] = True
    converging[JointMode.HELD, :2, :2] = True
    converging[JointMode.STUCK, 0, 0] = True
    return _ModeModels(
        transitions=transitions,
        covariance_transitions=np.stack([moving_a, held_a, stuck_a]),
        inputs=inputs,
        process_noises=np.stack([moving_q, held_q, stuck_q]),
        steady_posteriors=steady,
        converging=converging,
        # The posterior gain of a steady filter is K = P+ H' / r.
        steady_updates=np.stack([
            _update_matrix(transitions[mode], inputs[mode], steady[mode][:, 0] / variance)
            for mode in JointMode]))


class _Workspace:
    """Rows q, qd, d of every joint, then u, then z; and the views of them the steps use."""

    def __init__(self, dof: int) -> None:
        self.rows: FloatArray = np.zeros((5, dof))
        self.positions: FloatArray
        self.velocities: FloatArray
        self.disturbance: FloatArray
        self.positions, self.velocities, self.disturbance = self.rows[:3]
        self.inputs: FloatArray = self.rows[3]
        self.readings: FloatArray = self.rows[4]
        self.state_rows: FloatArray = self.rows[:3]
        # (dof, 3, 1): x of each joint; (dof, 5, 1): (x, u, z) per joint
        self.state_columns: FloatArray = self.rows[:3].T[:, :, None]
        self.state_input_columns: FloatArray = self.rows[:4].T[:, :, None]   # (x, u)
        self.columns: FloatArray = self.rows.T[:, :, None]


class _StepBuffers:
    """The buffers of the exact step, and the views of them it uses (built once: making a
    view costs about as much as a ufunc on 4 joints). Vectors are (3, dof) rows q, qd, d
    like the workspace: ufuncs on contiguous rows are the cheaper ones."""

    def __init__(self, dof: int) -> None:
        self.predicted: FloatArray = np.zeros((3, dof))
        self.predicted_columns: FloatArray = self.predicted.T[:, :, None]   # (dof, 3, 1)
        self.prior: FloatArray = np.zeros((dof, 3, 3))
        self.prior_flat_columns: FloatArray = self.prior.reshape(dof, 9, 1)   # a view
        self.prior_columns: FloatArray = self.prior[:, :, 0].T     # P H', (3, dof)
        self.prior_rows: FloatArray = self.prior[:, None, 0, :]    # H P, (dof, 1, 3)
        self.prior_variance: FloatArray = self.prior[:, 0, 0]      # H P H'
        self.denominator: FloatArray = np.zeros(dof)
        self.innovation: FloatArray = np.zeros(dof)
        self.scratch: FloatArray = np.zeros((dof, 3, 3))
        self.gain: FloatArray = np.zeros((3, dof))
        self.gain_columns: FloatArray = self.gain.T[:, :, None]    # (dof, 3, 1)


@dataclass(frozen=True)
class _Models:
    """Each joint's model for its mode, stacked (dof, ...), for one set of modes."""

    prediction: FloatArray               # (dof, 3, 4) [A | B] of the state
    covariance_prediction: FloatArray    # (dof, 9, 10) [A (x) A | vec Q], A of the
                                         # covariance (d frozen while held)
    joint_updates: FloatArray            # (dof, 3, 5) steady updates
    steady: FloatArray                   # steady posterior covariances
    tolerance: FloatArray                # converged within this of steady
    frozen: npt.NDArray[np.bool_]        # entries that do not converge (d unless moving)


def _posterior(transition: FloatArray, process_noise: FloatArray, variance: float
               ) -> FloatArray:
    """Steady-state posterior covariance of a filter measuring its first state."""
    measurement = np.eye(transition.shape[0])[0]
    prior = steady_state_covariance(transition, measurement, process_noise, variance)
    gain = prior[:, 0] / (prior[0, 0] + variance)
    return prior - np.outer(gain, prior[0])


def _update_matrix(transition: FloatArray, input_gain: FloatArray, gain: FloatArray
                   ) -> FloatArray:
    """[(I - K H) A | (I - K H) B | K]: maps (x, u, z) to the corrected x."""
    correction = np.eye(3) - np.outer(gain, np.eye(3)[0])
    return np.hstack([correction @ transition, (correction @ input_gain)[:, None],
                      gain[:, None]])
