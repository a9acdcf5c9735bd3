"""Motor power, work and current of the arm's joints (brief sec. 8).

Pure Python (no rclpy), SI units. Per joint:

- mechanical power at the joint output P = tau qd, W (not the second implementation's
  tau_m i, which is not a power);
- net work, the integral of P (what the drive put into the arm, less what it took back),
  and positive work, the integral of max(P, 0) (what the drive must deliver: this arm has
  no regeneration, so a braking joint's negative work is not recovered), J;
- motor current i = |tau| / (G k_t), A, with k_t = rated torque / rated current.

The plant holds each torque command for a whole period, so over a period the work of the
held torque tau is exactly tau (q_end - q_start): that is how the meter integrates, with no
quadrature error. Positive work takes max(., 0) of that per joint and period, which is the
integral of max(P, 0) unless a joint reverses within the period (a 10 ms period on this slow
arm: its velocity changes by at most ~0.01 rad/s within one).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_description.model import RobotDescription

FloatArray = npt.NDArray[np.float64]


def _array(value: Any, name: str, shape: tuple[int, ...]) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f'{name} must have shape {shape}, got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {array.tolist()}')
    return array


def _vector(value: Any, name: str, length: int) -> FloatArray:
    return _array(value, name, (length,))


def _torques(torque: Any) -> FloatArray:
    """One joint vector or rows of them (n, dof), finite."""
    tau = np.asarray(torque, dtype=np.float64)
    if tau.ndim not in (1, 2):
        raise ValueError(f'torque must be a joint vector or rows of them, got shape {tau.shape}')
    return _array(tau, 'torque', tau.shape)


def mechanical_power(torque: Any, velocity: Any) -> FloatArray:
    """P = tau qd per joint, W (positive while the drive does work on the arm); one joint
    vector or rows of them."""
    tau = _torques(torque)
    return tau * _array(velocity, 'velocity', tau.shape)


def motor_current(torque: Any, gear_ratios: Any, torque_constant: float) -> FloatArray:
    """i = |tau| / (G k_t) per joint, A: the current the motor draws to give joint torque tau
    (one joint vector or rows of them)."""
    tau = _torques(torque)
    ratios = _vector(gear_ratios, 'gear_ratios', tau.shape[-1])
    if not math.isfinite(torque_constant) or torque_constant <= 0.0 or np.any(ratios <= 0.0):
        raise ValueError(f'torque_constant and gear_ratios must be > 0, got {torque_constant!r} '
                         f'and {ratios.tolist()}')
    return np.abs(tau) / (ratios * torque_constant)


@dataclass(frozen=True)
class PowerSample:
    """The drives at one instant and their work so far, per joint."""

    power: FloatArray          # W, tau qd now
    current: FloatArray        # A, |tau| / (G k_t) now
    positive_work: FloatArray  # J, integral of max(P, 0) so far
    net_work: FloatArray       # J, integral of P so far


class EnergyMeter:
    """Accumulates each joint's work over periods of held torque; tracks peaks.

    add_period(torque, q_start, q_end, qd_end): the torque held from q_start to q_end; the
    sample returned is the power and current at the period's end.
    """

    def __init__(self, robot: RobotDescription) -> None:
        self.dof = robot.dof
        self.gear_ratios = np.array(robot.gear_ratios)
        self.torque_constant = robot.motor.torque_constant
        self.positive_work = np.zeros(self.dof)
        self.net_work = np.zeros(self.dof)
        self.peak_power = np.zeros(self.dof)     # W, largest |P| per joint
        self.peak_current = np.zeros(self.dof)   # A, largest i per joint

    def reset(self) -> None:
        for array in (self.positive_work, self.net_work, self.peak_power, self.peak_current):
            array[:] = 0.0

    def add_period(self, torque: Any, start_positions: Any, end_positions: Any,
                   end_velocities: Any) -> PowerSample:
        tau = _vector(torque, 'torque', self.dof)
        travel = _vector(end_positions, 'end_positions', self.dof) \
            - _vector(start_positions, 'start_positions', self.dof)
        work = tau * travel   # exact for a held torque: the integral of tau qd dt
        self.net_work += work
        self.positive_work += np.maximum(work, 0.0)
        power = mechanical_power(tau, end_velocities)
        current = motor_current(tau, self.gear_ratios, self.torque_constant)
        np.maximum(self.peak_power, np.abs(power), out=self.peak_power)
        np.maximum(self.peak_current, current, out=self.peak_current)
        return PowerSample(power=power, current=current,
                           positive_work=self.positive_work.copy(),
                           net_work=self.net_work.copy())

    def add_periods(self, torques: Any, start_positions: Any, end_positions: Any,
                    end_velocities: Any) -> None:
        """Rows (n, dof) of periods, as n calls of add_period one after another: a trajectory's
        torques (predicted, or recorded) integrated as the plant's meter integrates them."""
        tau = _torques(torques)
        shape = (len(tau), self.dof)
        tau = _array(tau, 'torques', shape)     # rows of this arm's joints
        travel = _array(end_positions, 'end_positions', shape) \
            - _array(start_positions, 'start_positions', shape)
        work = tau * travel
        self.net_work += work.sum(axis=0)
        self.positive_work += np.maximum(work, 0.0).sum(axis=0)
        if tau.shape[0] == 0:
            return
        power = mechanical_power(tau, end_velocities)
        current = motor_current(tau, self.gear_ratios, self.torque_constant)
        np.maximum(self.peak_power, np.abs(power).max(axis=0), out=self.peak_power)
        np.maximum(self.peak_current, current.max(axis=0), out=self.peak_current)
