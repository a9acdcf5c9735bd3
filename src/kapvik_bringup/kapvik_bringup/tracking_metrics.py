"""Tracking metrics of a closed-loop run: true error, torque, saturation (pure numpy).

Used by the live sim runner and by the bag regression checks, so both judge a run by the
same numbers. The *true* error is reference minus the plant's true position: what the
arm really does, not what the noisy encoder says.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class JointMetrics:
    name: str
    max_error_deg: float     # max |q_d - q_true| after the settling time
    rms_error_deg: float     # RMS of q_d - q_true after the settling time
    final_error_deg: float   # goal - q_true at the last tick
    max_torque: float        # N m, max |applied torque|
    saturations: int         # ticks at which this joint's command was clipped


@dataclass(frozen=True)
class RunMetrics:
    joints: tuple[JointMetrics, ...]
    ticks: int
    sim_duration: float       # s
    wall_duration: float      # s
    settle_time: float        # s, errors are counted after this

    @property
    def real_time_factor(self) -> float:
        return self.sim_duration / self.wall_duration if self.wall_duration > 0 else math.inf

    def as_dict(self) -> dict[str, object]:
        return {
            'joints': {joint.name: {
                'max_error_deg': joint.max_error_deg, 'rms_error_deg': joint.rms_error_deg,
                'final_error_deg': joint.final_error_deg, 'max_torque': joint.max_torque,
                'saturations': joint.saturations} for joint in self.joints},
            'ticks': self.ticks,
            'sim_duration': self.sim_duration,
            'wall_duration': self.wall_duration,
            'real_time_factor': self.real_time_factor,
        }


def tracking_metrics(joint_names: Sequence[str], times: FloatArray, reference: FloatArray,
                     true_positions: FloatArray, torques: FloatArray, saturated: FloatArray,
                     goal: Sequence[float], *, settle_time: float = 1.0,
                     wall_duration: float = 0.0) -> RunMetrics:
    """Metrics from per-tick arrays: times (T,), reference/true/torque/saturated (T, dof)."""
    times = np.asarray(times, dtype=float)
    if times.size == 0:
        raise ValueError('no ticks recorded')
    error = np.degrees(np.asarray(reference) - np.asarray(true_positions))
    settled = error[times - times[0] >= settle_time]
    if settled.size == 0:
        settled = error
    final_error = np.degrees(np.asarray(goal, dtype=float) - np.asarray(true_positions)[-1])
    torques = np.asarray(torques, dtype=float)
    saturated = np.asarray(saturated, dtype=bool)
    joints = tuple(JointMetrics(
        name=name,
        max_error_deg=float(np.max(np.abs(settled[:, index]))),
        rms_error_deg=float(np.sqrt(np.mean(settled[:, index] ** 2))),
        final_error_deg=float(final_error[index]),
        max_torque=float(np.max(np.abs(torques[:, index]))),
        saturations=int(np.count_nonzero(saturated[:, index])),
    ) for index, name in enumerate(joint_names))
    return RunMetrics(joints=joints, ticks=int(times.size),
                      sim_duration=float(times[-1] - times[0]), wall_duration=wall_duration,
                      settle_time=settle_time)
