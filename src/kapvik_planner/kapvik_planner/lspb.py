"""Linear segment with parabolic blends (LSPB, trapezoidal velocity), report section 6.

One joint moves from q0 to qf in tf seconds, starting and ending at rest, with a fixed
acceleration magnitude a (the report parametrises the profile by the acceleration, not by
the cruise speed). The blend time is

    tc = tf/2 - sqrt((tf^2 a - 4 |qf - q0|) / a) / 2,

written with absolute values so that one formula serves both directions; the sign of the
acceleration follows the direction of motion. Such a profile exists only when

    a >= 4 |qf - q0| / tf^2                                           (eq. 18)

(at equality tc = tf/2: a triangle, no linear part). A joint that does not move holds
(tc = 0, zero velocity and acceleration throughout).

Piecewise in the local time t of the segment (s = sign(qf - q0)):

    0 <= t < tc          q = q0 + s a t^2 / 2             qd = s a t         qdd = s a
    tc <= t <= tf - tc   q = q0 + s a tc (t - tc/2)       qd = s a tc        qdd = 0
    tf - tc < t <= tf    q = qf - s a (tf - t)^2 / 2      qd = s a (tf - t)  qdd = -s a

Pure Python and numpy; SI units and radians.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
ArrayLike = float | npt.ArrayLike

# Relative slack on eq. 18 so that a segment planned exactly at the limit (a triangle)
# is not refused for the last bit of floating-point rounding.
FEASIBILITY_RTOL = 1e-9


class InfeasibleSegment(ValueError):
    """Eq. 18 fails: the acceleration cannot cover the distance in the segment time."""

    def __init__(self, needed: float, available: float, distance: float, duration: float):
        self.needed = needed          # rad/s^2, 4 |qf - q0| / tf^2
        self.available = available    # rad/s^2, the acceleration given
        self.distance = distance      # rad, |qf - q0|
        self.duration = duration      # s, tf
        super().__init__(
            f'eq. 18 fails: moving {distance:.6g} rad in {duration:.6g} s needs an acceleration '
            f'of at least {needed:.6g} rad/s^2, only {available:.6g} rad/s^2 is available')


def minimum_acceleration(distance: float, duration: float) -> float:
    """The least acceleration magnitude (rad/s^2) that covers |distance| in duration (eq. 18)."""
    _require_positive(duration, 'segment duration')
    return 4.0 * abs(_require_finite(distance, 'distance')) / duration ** 2


def minimum_duration(distance: float, acceleration: float) -> float:
    """The shortest segment time (s) for |distance| at the acceleration (eq. 18 solved for tf)."""
    _require_positive(acceleration, 'acceleration')
    return 2.0 * math.sqrt(abs(_require_finite(distance, 'distance')) / acceleration)


def duration_for_peak_velocity(distance: float, acceleration: float, velocity: float) -> float:
    """The shortest segment time (s) whose cruise speed does not exceed velocity (rad/s).

    The trapezoid with cruise speed v takes |d|/v + v/a; when even the triangle of eq. 18
    stays below v (peak sqrt(a |d|)), the speed does not constrain the time.
    """
    _require_positive(acceleration, 'acceleration')
    _require_positive(velocity, 'velocity limit')
    magnitude = abs(_require_finite(distance, 'distance'))
    if math.sqrt(acceleration * magnitude) <= velocity:
        return minimum_duration(magnitude, acceleration)
    return magnitude / velocity + velocity / acceleration


def blend_time(distance: float, duration: float, acceleration: float) -> float:
    """tc (s) of the report's formula with absolute values; 0 for a joint that holds.

    Raises InfeasibleSegment when eq. 18 fails.
    """
    magnitude = abs(_require_finite(distance, 'distance'))
    _require_positive(duration, 'segment duration')
    _require_positive(acceleration, 'acceleration')
    if magnitude == 0.0:
        return 0.0
    needed = minimum_acceleration(magnitude, duration)
    if acceleration < needed * (1.0 - FEASIBILITY_RTOL):
        raise InfeasibleSegment(needed, acceleration, magnitude, duration)
    # max(): at the limit the discriminant may come out a rounding error below zero
    discriminant = max((duration ** 2 * acceleration - 4.0 * magnitude) / acceleration, 0.0)
    return duration / 2.0 - math.sqrt(discriminant) / 2.0


def sample_profile(t: ArrayLike, start: ArrayLike, goal: ArrayLike, duration: ArrayLike,
                   blend: ArrayLike, signed_acceleration: ArrayLike
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Position, velocity, acceleration of LSPB profiles at local times t (broadcasting).

    Every argument broadcasts against the others, so one call samples many joints and
    segments at many times. t outside [0, duration] is clamped: at rest at the ends.
    """
    tf = np.asarray(duration, dtype=float)
    local = np.clip(np.asarray(t, dtype=float), 0.0, tf)
    q0 = np.asarray(start, dtype=float)
    qf = np.asarray(goal, dtype=float)
    tc = np.asarray(blend, dtype=float)
    acc = np.asarray(signed_acceleration, dtype=float)
    remaining = tf - local
    accelerating = local < tc
    # right-continuous: at the start of the deceleration its acceleration holds already, as
    # for every knot of the published trajectory
    decelerating = ~accelerating & (local >= tf - tc)
    cruise_velocity = acc * tc
    q = np.where(accelerating, q0 + 0.5 * acc * local ** 2,
                 np.where(decelerating, qf - 0.5 * acc * remaining ** 2,
                          q0 + cruise_velocity * (local - 0.5 * tc)))
    qd = np.where(accelerating, acc * local,
                  np.where(decelerating, acc * remaining, cruise_velocity))
    qdd = np.where(accelerating, acc, np.where(decelerating, -acc, 0.0))
    # the decelerating branch is exact at tf; the clamp makes "after the end" rest there
    at_end = local >= tf
    q = np.where(at_end, qf, q)
    qd = np.where(at_end, 0.0, qd)
    qdd = np.where(at_end, 0.0, qdd)
    return q, qd, qdd


@dataclass(frozen=True)
class LspbSegment:
    """One joint from start to goal (rad) in duration (s) at acceleration magnitude (rad/s^2).

    Construction validates the numbers and eq. 18 (raising InfeasibleSegment).
    """

    start: float          # rad
    goal: float           # rad
    duration: float       # s, tf
    acceleration: float   # rad/s^2, magnitude; the sign follows the direction of motion

    def __post_init__(self) -> None:
        _require_finite(self.start, 'start')
        _require_finite(self.goal, 'goal')
        blend_time(self.goal - self.start, self.duration, self.acceleration)

    @property
    def distance(self) -> float:
        """qf - q0, rad (signed)."""
        return self.goal - self.start

    @property
    def moves(self) -> bool:
        return self.goal != self.start

    @property
    def blend_time(self) -> float:
        """tc, s: length of each parabolic blend (0 when the joint holds)."""
        return blend_time(self.distance, self.duration, self.acceleration)

    @property
    def signed_acceleration(self) -> float:
        """Acceleration of the first blend, rad/s^2 (0 when the joint holds)."""
        return math.copysign(self.acceleration, self.distance) if self.moves else 0.0

    @property
    def peak_velocity(self) -> float:
        """Cruise speed |a| tc, rad/s."""
        return self.acceleration * self.blend_time if self.moves else 0.0

    def sample(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q, qd, qdd) at local time(s) t in s; clamped to the ends outside [0, tf]."""
        return sample_profile(t, self.start, self.goal, self.duration, self.blend_time,
                              self.signed_acceleration)


def _require_finite(value: float, name: str) -> float:
    if not math.isfinite(value):
        raise ValueError(f'{name} must be finite, got {value}')
    return value


def _require_positive(value: float, name: str) -> float:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive finite number, got {value}')
    return value
