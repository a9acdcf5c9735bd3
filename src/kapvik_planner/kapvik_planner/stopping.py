"""Bringing a running reference to rest: what a cancelled goal follows.

Pure Python and numpy, SI units and radians. From the running reference's state (q0, qd0)
at its time t0, each joint decelerates at its available acceleration a (the plan's scaled
blend acceleration) until it is at rest: q(t) = q0 + qd0 t - sign(qd0) a t^2 / 2 for
t < T = |qd0| / a, then holds q0 + qd0 T / 2. Position and velocity are continuous at t0;
each joint's acceleration is constant between the knots 0, its T and the end, so the sparse
form (positions and velocities at the knots, cubic Hermite in between) is exact.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_description.arrays import read_only_array
from kapvik_planner.trajectory import Trajectory

FloatArray = npt.NDArray[np.float64]
Samples = tuple[FloatArray, FloatArray, FloatArray]


@dataclass(frozen=True, eq=False)
class StoppingTrajectory:
    """Decelerate from `reference` at its time `from_time` (s) to rest, at accelerations
    (dof,) rad/s^2 (> 0)."""

    reference: Trajectory
    from_time: float
    accelerations: FloatArray
    start_positions: FloatArray = field(init=False)
    start_velocities: FloatArray = field(init=False)
    stop_times: FloatArray = field(init=False)      # s per joint, T = |qd0| / a
    rest_positions: FloatArray = field(init=False)  # rad per joint

    def __post_init__(self) -> None:
        accelerations = np.asarray(self.accelerations, dtype=float)
        if accelerations.shape != (len(self.reference.joint_names),) \
                or not np.all(np.isfinite(accelerations)) or not np.all(accelerations > 0.0):
            raise ValueError(f'accelerations must be {len(self.reference.joint_names)} finite '
                             f'numbers > 0, got {accelerations.tolist()}')
        moment = min(max(float(self.from_time), 0.0), self.reference.duration)
        q0, qd0, _ = self.reference.sample(moment)
        stop_times = np.abs(qd0) / accelerations
        object.__setattr__(self, 'from_time', moment)
        object.__setattr__(self, 'accelerations', read_only_array(accelerations))
        object.__setattr__(self, 'start_positions', read_only_array(q0))
        object.__setattr__(self, 'start_velocities', read_only_array(qd0))
        object.__setattr__(self, 'stop_times', read_only_array(stop_times))
        object.__setattr__(self, 'rest_positions', read_only_array(q0 + qd0 * stop_times / 2))

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.reference.joint_names)

    @property
    def duration(self) -> float:
        return float(self.stop_times.max()) if self.stop_times.size else 0.0

    @property
    def segment_boundaries(self) -> FloatArray:
        return read_only_array(np.unique([0.0, self.duration]))

    @property
    def knot_times(self) -> FloatArray:
        return read_only_array(np.unique(np.concatenate(([0.0], self.stop_times,
                                                         [self.duration]))))

    def sample(self, t: Any) -> Samples:
        """(q, qd, qdd) at local time(s) t in s; before 0 the start state, after T rest."""
        times = np.maximum(np.asarray(t, dtype=float), 0.0)[..., None]
        if not np.all(np.isfinite(times)):
            raise ValueError('sample times must be finite')
        braking = times < self.stop_times
        deceleration = -np.sign(self.start_velocities) * self.accelerations
        moving = np.minimum(times, self.stop_times)
        q = self.start_positions + self.start_velocities * moving \
            + 0.5 * deceleration * moving ** 2
        qd = np.where(braking, self.start_velocities + deceleration * times, 0.0)
        qdd = np.where(braking, deceleration, 0.0)
        return q, qd, qdd
