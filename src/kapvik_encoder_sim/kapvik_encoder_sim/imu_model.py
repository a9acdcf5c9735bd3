"""The rover's IMU at rest on a slope: what its accelerometer and gyroscope read.

Pure Python (no rclpy), SI and radians. A rover standing still on a slope does not move:
its gyroscope reads no rotation, its accelerometer the specific force f = a - g with a = 0,
that is -g_arm (kapvik_description.attitude): (0, 0, +g) on a level deck, pointing up. The
IMU sits at the rover's base frame, whose axes are the arm base's (the description's `imu`
record), so both read in the arm base's axes.

Each reading adds, per axis, white noise of standard deviation density x sqrt(rate / 2)
(the noise density integrated up to the output rate's Nyquist frequency) and a constant bias
drawn once per run (standard deviation: the record's bias). The orientation is what an
accelerometer alone gives: the attitude that levels the noisy specific force of the same
reading (kapvik_description.attitude.attitude_from_specific_force), yaw 0 (unobserved:
reported with the variance of an angle uniform over the circle, pi^2 / 3).

Reproducible: one numpy Generator of the seed draws the biases, then every reading's noise.

Typical use::

    imu = ImuModel(robot.imu, rate=100.0, seed=1)
    reading = imu.measure(specific_force_at_rest(robot.gravity_vector))
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_description.attitude import Attitude
from kapvik_description.model import ImuSpec

FloatArray = npt.NDArray[np.float64]

UNKNOWN_YAW_VARIANCE = math.pi ** 2 / 3.0   # rad^2: an angle uniform over the circle


def specific_force_at_rest(gravity_vector: Any) -> FloatArray:
    """What an accelerometer at rest reads under gravity g (3,) m/s^2: f = -g (pointing up)."""
    gravity = np.asarray(gravity_vector, dtype=np.float64)
    if gravity.shape != (3,) or not np.all(np.isfinite(gravity)):
        raise ValueError(f'gravity_vector must be 3 finite numbers, got {gravity.tolist()}')
    force: FloatArray = -gravity + 0.0   # + 0.0: no negative zeros
    return force


@dataclass(frozen=True)
class ImuReading:
    """One reading: the specific force, the rate of turn and the accelerometer's attitude."""

    specific_force: FloatArray      # (3,) m/s^2
    angular_velocity: FloatArray    # (3,) rad/s
    attitude: Attitude              # levelled from specific_force, yaw 0


class ImuModel:
    """Noisy, biased readings of the rover's IMU, seeded (see the module docstring).

    spec: the description's `imu` record. rate: Hz, the output rate the white noise is
    integrated to. seed: seeds the stream (None: fresh entropy, not reproducible).
    """

    def __init__(self, spec: ImuSpec, rate: float, *, seed: int | None) -> None:
        if not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f'rate must be a positive number of Hz, got {rate}')
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise ValueError(f'seed must be a non-negative integer or None, got {seed!r}')
        self.spec = spec
        self.rate = float(rate)
        bandwidth = math.sqrt(0.5 * self.rate)
        self.accelerometer_stddev = spec.accelerometer_noise_density * bandwidth   # m/s^2
        self.gyro_stddev = spec.gyro_noise_density * bandwidth                    # rad/s
        self._generator = np.random.default_rng(seed)
        self.accelerometer_bias = self._generator.normal(0.0, spec.accelerometer_bias, 3)
        self.gyro_bias = self._generator.normal(0.0, spec.gyro_bias, 3)
        self._accelerometer_bias = self.accelerometer_bias.tolist()
        self._gyro_bias = self.gyro_bias.tolist()

    def measure(self, specific_force: Any, angular_velocity: Any = (0.0, 0.0, 0.0)
                ) -> ImuReading:
        """One reading of the true specific force (m/s^2) and rate of turn (rad/s), (3,) each."""
        force = [float(value) for value in specific_force]
        rate = [float(value) for value in angular_velocity]
        if len(force) != 3 or len(rate) != 3 or not all(map(math.isfinite, force + rate)):
            raise ValueError('specific_force and angular_velocity must be 3 finite numbers each')
        # plain floats: per reading (every control tick) numpy's small-array calls cost more
        noise = self._generator.normal(0.0, 1.0, 6).tolist()
        accelerometer, gyro = self.accelerometer_stddev, self.gyro_stddev
        fx, fy, fz = (truth + bias + accelerometer * draw for truth, bias, draw
                      in zip(force, self._accelerometer_bias, noise[:3], strict=True))
        measured_rate = [truth + bias + gyro * draw for truth, bias, draw
                         in zip(rate, self._gyro_bias, noise[3:], strict=True)]
        # attitude_from_specific_force's levelling, inline
        attitude = Attitude(math.atan2(fy, fz), math.atan2(-fx, math.hypot(fy, fz)))
        return ImuReading(specific_force=np.array((fx, fy, fz)),
                          angular_velocity=np.array(measured_rate), attitude=attitude)

    def orientation_variances(self, gravity: float) -> tuple[float, float, float]:
        """rad^2 of roll, pitch and yaw of one reading's orientation under gravity (m/s^2):
        the accelerometer noise across the vertical over g, squared; yaw unobserved."""
        tilt = (self.accelerometer_stddev / gravity) ** 2 if gravity > 0.0 else math.inf
        return tilt, tilt, UNKNOWN_YAW_VARIANCE

    @property
    def accelerometer_variance(self) -> float:
        """(m/s^2)^2 of one reading's white noise, per axis."""
        return self.accelerometer_stddev ** 2

    @property
    def gyro_variance(self) -> float:
        """(rad/s)^2 of one reading's white noise, per axis."""
        return self.gyro_stddev ** 2
